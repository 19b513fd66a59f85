#!/usr/bin/env bash
# One prepared script for a machine with a real GPU: the twin tests on it, the
# `wisp bench` ladders (GPU, parallel CPU and twin in one run each, so ratios
# hold), and each stage's time beside its memory-traffic floor. Everything goes
# to $OUT (default out/gpu-check): the logs, the bench JSON, and summary.md to
# paste into docs/performance.md with the date.
#
#   scripts/gpu-check.sh            # tests, then benches (about 10 minutes on an H100)
#   QUICK=1 scripts/gpu-check.sh    # benches only, the 1e6 rung
#
# Needs a release build (cargo build --release --all-targets, done here when
# cargo is present; otherwise target/release must have been carried over).
set -u
OUT=${OUT:-out/gpu-check}
mkdir -p "$OUT"
export WISP_REQUIRE_GPU=1 XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$(mktemp -d)}
wisp=target/release/wisp
if command -v cargo >/dev/null; then
  cargo build --release --all-targets --offline 2>&1 | tail -3
fi
"$wisp" info | tee "$OUT/info.txt"
nvidia-smi --query-gpu=name,memory.total,clocks.max.memory --format=csv > "$OUT/nvidia-smi.csv" 2>/dev/null || true

if [ -z "${QUICK:-}" ]; then
  # The GPU-vs-twin tests at real sizes (test binaries from the release build).
  for t in twin_scan_sort twin_splat_blur twin_stages twin_render twin_vortex twin_mesh twin_volume scale; do
    bin=$(ls -t target/release/deps/$t-* 2>/dev/null | grep -v '\.d$' | head -1)
    [ -n "$bin" ] || { echo "no test binary for $t" | tee -a "$OUT/tests.log"; continue; }
    echo "== $t" >> "$OUT/tests.log"
    timeout 300 "$bin" --test-threads 1 >> "$OUT/tests.log" 2>&1; echo "$t rc=$?" | tee -a "$OUT/tests.log"
  done
fi

ladder=${LADDER:-1e5,1e6,4e6,1.6e7}
[ -n "${QUICK:-}" ] && ladder=1e6
# The twin is single-threaded: past 4e6 it would take most of the time.
timeout 600 "$wisp" bench scenes/sphere-turbulent.toml --markers "$ladder" --backend gpu,cpu \
  --json "$OUT/sphere-turbulent.json" > "$OUT/sphere-turbulent.txt" 2>&1
timeout 300 "$wisp" bench scenes/sphere-turbulent.toml --markers 1e6 --backend gpu,cpu,twin \
  --json "$OUT/sphere-turbulent-twin.json" > "$OUT/sphere-turbulent-twin.txt" 2>&1
timeout 300 "$wisp" bench scenes/morph.toml --markers 2e6 --backend gpu,cpu \
  --json "$OUT/morph.json" > "$OUT/morph.txt" 2>&1

# Memory-traffic floor: the bytes a stage must move at least (each marker-sized
# buffer it reads or writes, once; grids once), divided by the card's bandwidth.
python3 - "$OUT" <<'PY'
import json, sys, os, csv
out = sys.argv[1]
bw = {"H100": 3.35e12, "H200": 4.8e12, "A100": 2.0e12, "L4": 0.3e12, "4090": 1.0e12}
name = open(os.path.join(out, "info.txt")).read()
gbps = next((v for k, v in bw.items() if k in name), None)
# Bytes per marker each stage touches at least (reads + writes), from the
# stage modules' bindings; grid-sized stages are not marker-bound and are left out.
per_marker = {"advect": 64, "marker density": 16, "depth sort": 4 * 8 + 16, "shadow map": 16,
              "occlusion": 16 + 8, "composite": 16 + 4 + 4, "redistribute": 16, "emit": 32}
lines = ["| scene | markers | stage | GPU ms | floor ms | × floor |", "|---|---:|---|---:|---:|---:|"]
for f in ("sphere-turbulent.json", "morph.json"):
    p = os.path.join(out, f)
    if not os.path.exists(p):
        continue
    rep = json.load(open(p))
    for r in rep["rows"]:
        if r["backend"] != "gpu" or r["stage"] not in per_marker or gbps is None:
            continue
        floor = r["markers"] * per_marker[r["stage"]] / gbps * 1e3
        lines.append(f"| {f[:-5]} | {r['markers']} | {r['stage']} | {r['ms']:.3f} | {floor:.4f} | {r['ms'] / floor:.0f} |")
open(os.path.join(out, "summary.md"), "w").write(
    f"Adapter: see info.txt; bandwidth assumed {gbps} B/s\n\n" + "\n".join(lines) + "\n")
print("\n".join(lines))
PY
echo "gpu-check: results in $OUT"
