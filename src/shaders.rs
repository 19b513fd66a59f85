//! WGSL sources, embedded in the binary, and the one include mechanism.
//!
//! `wgsl/` mirrors the code: `shared/` (included by kernels), `prims/` (the
//! primitives of `src/prims/`), and one folder per stage module of
//! `src/sim/stages/` (`wgsl/correspondence/swap.wgsl` beside
//! `src/sim/stages/correspondence.rs`).
//!
//! A kernel file may contain lines of the form `#include "shared/rng.wgsl"`.
//! [`assemble`] replaces each with the named file's text, each file at most once
//! (later includes of the same file are dropped), recursively. Everything else
//! is plain WGSL: specialisation goes through `override` constants, never text
//! substitution.

use crate::error::{Result, WispError};

macro_rules! sources {
    ($($name:literal),* $(,)?) => {
        /// Every `.wgsl` file under `wgsl/`, by its path relative to that folder.
        pub const SOURCES: &[(&str, &str)] = &[
            $(($name, include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/wgsl/", $name))),)*
        ];
    };
}

sources!(
    "shared/collider.wgsl",
    "shared/color.wgsl",
    "shared/common.wgsl",
    "shared/forces.wgsl",
    "shared/float_key.wgsl",
    "shared/grid.wgsl",
    "shared/mesh.wgsl",
    "shared/mesh_tree.wgsl",
    "shared/radix.wgsl",
    "shared/render.wgsl",
    "shared/rng.wgsl",
    "shared/sim.wgsl",
    "shared/solid.wgsl",
    "shared/vortex.wgsl",
    "prims/bin_keys.wgsl",
    "prims/bin_ranges.wgsl",
    "prims/count_add.wgsl",
    "prims/float_keys.wgsl",
    "prims/grid_sample.wgsl",
    "prims/radix_histogram.wgsl",
    "prims/radix_scatter.wgsl",
    "prims/radix_scatter_subgroup.wgsl",
    "prims/radix_scatter_serial.wgsl",
    "prims/rng_fill.wgsl",
    "prims/scan_down.wgsl",
    "prims/scan_reduce.wgsl",
    "prims/splat.wgsl",
    "prims/tent_blur.wgsl",
    "advect/velocity_texture.wgsl",
    "emit/emit.wgsl",
    "emit/emit_mesh.wgsl",
    "emit/emit_velocity.wgsl",
    "color/emit_color.wgsl",
    "forces/control_forces.wgsl",
    "forces/noise_field.wgsl",
    "colliders/collider_flow.wgsl",
    "colliders/collide.wgsl",
    "colliders/collider_targets.wgsl",
    "colliders/collider_mesh_pose.wgsl",
    "colliders/collider_mesh_faces.wgsl",
    "colliders/collider_mesh_sdf.wgsl",
    "place/place_commit.wgsl",
    "place/place_darts.wgsl",
    "place/place_potential.wgsl",
    "targets/target_pick.wgsl",
    "targets/target_pose.wgsl",
    "targets/target_sdf.wgsl",
    "mesh_targets/mesh_pose.wgsl",
    "mesh_targets/mesh_refit.wgsl",
    "mesh_targets/mesh_sdf.wgsl",
    "mesh_targets/target_embed.wgsl",
    "mesh_targets/target_paint.wgsl",
    "mesh_targets/target_pose_mesh.wgsl",
    "target_switch/switch_assign.wgsl",
    "target_switch/switch_keys.wgsl",
    "correspondence/near_keys.wgsl",
    "correspondence/swap.wgsl",
    "attraction/attract.wgsl",
    "control_velocity/bin_gather.wgsl",
    "control_velocity/shepard.wgsl",
    "vortices/combine.wgsl",
    "vortices/vortex_commit.wgsl",
    "vortices/vortex_pse.wgsl",
    "vortices/vortex_spawn.wgsl",
    "vortices/vortex_spin.wgsl",
    "vortices/vortex_splat.wgsl",
    "advect/advect.wgsl",
    "vortex_removal/vortex_compact.wgsl",
    "vortex_removal/vortex_keep.wgsl",
    "redistribute/control_bounds.wgsl",
    "redistribute/redistribute.wgsl",
    "stats/control_stats.wgsl",
    "stats/marker_stats.wgsl",
    "render/composite.wgsl",
    "render/smoke_draw.wgsl",
    "render/composite_gather.wgsl",
    "render/composite_gather_color.wgsl",
    "render/depth_keys.wgsl",
    "render/occlusion.wgsl",
    "render/shadow_map.wgsl",
    "view/blit.wgsl",
    "volume/blocks.wgsl",
    "volume/color_splat.wgsl",
    "volume/gather.wgsl",
);

/// Files with vertex and fragment entry points (render pipelines), not compute kernels.
pub const RENDER_SHADERS: &[&str] = &["render/composite.wgsl", "render/smoke_draw.wgsl", "view/blit.wgsl"];

/// The raw text of one embedded file.
pub fn source(name: &str) -> Option<&'static str> {
    SOURCES.iter().find(|(n, _)| *n == name).map(|(_, s)| *s)
}

/// Resolve `#include` lines, producing a self-contained WGSL module.
pub fn assemble(name: &str) -> Result<String> {
    assemble_with(name, &source)
}

/// [`assemble`] over any lookup (tests use a fake file table).
pub fn assemble_with<'a>(name: &str, lookup: &dyn Fn(&str) -> Option<&'a str>) -> Result<String> {
    let mut out = String::new();
    let mut seen = Vec::new();
    let mut stack = Vec::new();
    expand(name, lookup, &mut out, &mut seen, &mut stack)?;
    Ok(out)
}

fn expand<'a>(
    name: &str,
    lookup: &dyn Fn(&str) -> Option<&'a str>,
    out: &mut String,
    seen: &mut Vec<String>,
    stack: &mut Vec<String>,
) -> Result<()> {
    if stack.iter().any(|s| s == name) {
        return Err(WispError::Shader {
            file: stack.first().cloned().unwrap_or_default(),
            message: format!("include cycle: {} -> {name}", stack.join(" -> ")),
        });
    }
    if seen.iter().any(|s| s == name) {
        return Ok(());
    }
    let text = lookup(name).ok_or_else(|| WispError::Shader {
        file: stack.last().cloned().unwrap_or_else(|| name.to_string()),
        message: format!("no such WGSL file: {name}"),
    })?;
    seen.push(name.to_string());
    stack.push(name.to_string());
    for (lineno, line) in text.lines().enumerate() {
        let t = line.trim();
        if let Some(rest) = t.strip_prefix("#include") {
            let inc = rest.trim();
            let inc = inc
                .strip_prefix('"')
                .and_then(|s| s.strip_suffix('"'))
                .ok_or_else(|| WispError::Shader {
                    file: name.to_string(),
                    message: format!("line {}: expected #include \"file.wgsl\"", lineno + 1),
                })?;
            expand(inc, lookup, out, seen, stack)?;
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    stack.pop();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fake(name: &str) -> Option<&'static str> {
        match name {
            "a.wgsl" => Some("#include \"b.wgsl\"\n#include \"c.wgsl\"\nfn a() {}\n"),
            "b.wgsl" => Some("#include \"c.wgsl\"\nfn b() {}\n"),
            "c.wgsl" => Some("fn c() {}\n"),
            "loop1.wgsl" => Some("#include \"loop2.wgsl\"\n"),
            "loop2.wgsl" => Some("#include \"loop1.wgsl\"\n"),
            "bad.wgsl" => Some("#include c.wgsl\n"),
            "missing.wgsl" => Some("#include \"nope.wgsl\"\n"),
            _ => None,
        }
    }

    #[test]
    fn includes_each_file_once_in_dependency_order() {
        let s = assemble_with("a.wgsl", &fake).unwrap();
        assert_eq!(s, "fn c() {}\nfn b() {}\nfn a() {}\n");
    }

    #[test]
    fn include_errors_are_reported() {
        let e = assemble_with("loop1.wgsl", &fake).unwrap_err().to_string();
        assert!(e.contains("cycle"), "{e}");
        let e = assemble_with("bad.wgsl", &fake).unwrap_err().to_string();
        assert!(e.contains("line 1"), "{e}");
        let e = assemble_with("missing.wgsl", &fake).unwrap_err().to_string();
        assert!(e.contains("nope.wgsl"), "{e}");
    }

    #[test]
    fn every_embedded_file_assembles() {
        for (name, _) in SOURCES {
            assemble(name).unwrap();
        }
    }
}
