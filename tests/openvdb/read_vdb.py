"""Read a .vdb file with OpenVDB's own Python bindings (pyopenvdb, or openvdb
in newer releases) and describe it as JSON on stdout, for wisp's tests.

usage: read_vdb.py FILE.vdb OUTDIR [dense|voxels]

Per grid: name, class, value type, background, transform (voxel size, type,
index-to-world of two points), active voxel count, leaf count, active bounding
box, metadata, and the active values written to OUTDIR/<name>.bin:
  dense:  the values over the active bounding box, x slowest, z fastest
          (copyToArray), f32 little-endian (3 per voxel for vec3 grids);
  voxels: every active value from iterOnValues as i32 i, j, k then the value(s);
          active tiles (count > 1) are counted in "tiles", not written.
"""
import json
import os
import sys

try:
    import pyopenvdb as vdb
except ImportError:
    import openvdb as vdb
import numpy as np


def plain(v):
    if isinstance(v, (tuple, list)):
        return [plain(x) for x in v]
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    return str(v)


def main():
    path, out = sys.argv[1], sys.argv[2]
    mode = sys.argv[3] if len(sys.argv) > 3 else "dense"
    grids, file_meta = vdb.readAll(path)
    desc = {
        "library": plain(vdb.LIBRARY_VERSION),
        "file_format": vdb.FILE_FORMAT_VERSION,
        "file_meta": {k: plain(v) for k, v in file_meta.items()},
        "grids": [],
    }
    for g in grids:
        lo, hi = g.evalActiveVoxelBoundingBox()
        vec = g.valueTypeName.startswith("vec3")
        d = {
            "name": g.name,
            "class": str(g.gridClass),
            "value_type": g.valueTypeName,
            "background": plain(g.background),
            "voxel_size": plain(g.transform.voxelSize()),
            "transform_type": g.transform.typeName,
            "world_000": plain(g.transform.indexToWorld((0, 0, 0))),
            "world_123": plain(g.transform.indexToWorld((1, 2, 3))),
            "active_voxel_count": g.activeVoxelCount(),
            "active_leaf_voxel_count": g.activeLeafVoxelCount(),
            "leaf_count": g.leafCount(),
            "bbox": [plain(lo), plain(hi)],
            "meta": {k: plain(v) for k, v in g.metadata.items()},
        }
        file = os.path.join(out, g.name + ".bin")
        if mode == "dense":
            if g.activeVoxelCount() > 0:
                shape = tuple(h - l + 1 for l, h in zip(lo, hi))
                arr = np.zeros(shape + ((3,) if vec else ()), dtype=np.float32)
                g.copyToArray(arr, ijk=lo)
                arr.astype("<f4").tofile(file)
            else:
                open(file, "wb").close()
        else:
            tiles = 0
            rows = []
            for it in g.iterOnValues():
                if it["count"] != 1:
                    tiles += 1
                    continue
                v = it["value"]
                rows.append(tuple(it["min"]) + (tuple(v) if vec else (v,)))
            d["tiles"] = tiles
            m = 3 if vec else 1
            a = np.zeros(len(rows), dtype=[("i", "<i4", (3,)), ("v", "<f4", (m,))])
            if rows:
                a["i"] = np.array([r[:3] for r in rows], dtype=np.int32)
                a["v"] = np.array([r[3:] for r in rows], dtype=np.float32)
            a.tofile(file)
        d["file"] = file
        desc["grids"].append(d)
    json.dump(desc, sys.stdout)


if __name__ == "__main__":
    main()
