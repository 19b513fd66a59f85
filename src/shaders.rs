//! WGSL sources, embedded in the binary, and the one include mechanism.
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
    "shared/common.wgsl",
    "shared/rng.wgsl",
    "shared/grid.wgsl",
    "shared/float_key.wgsl",
    "rng_fill.wgsl",
    "grid_sample.wgsl",
    "splat.wgsl",
    "fixed_to_f32.wgsl",
    "tent_blur.wgsl",
    "scan_reduce.wgsl",
    "scan_down.wgsl",
    "radix_histogram.wgsl",
    "radix_scatter.wgsl",
    "float_keys.wgsl",
    "bin_keys.wgsl",
    "bin_ranges.wgsl",
    "shared/sim.wgsl",
    "emit.wgsl",
    "place_potential.wgsl",
    "place_darts.wgsl",
    "place_commit.wgsl",
    "count_add.wgsl",
    "target_sdf.wgsl",
    "target_pick.wgsl",
    "target_pose.wgsl",
    "swap.wgsl",
    "attract.wgsl",
    "shepard.wgsl",
    "advect.wgsl",
    "control_bounds.wgsl",
    "redistribute.wgsl",
    "marker_stats.wgsl",
    "control_stats.wgsl",
    "switch_keys.wgsl",
    "switch_assign.wgsl",
    "shared/mesh.wgsl",
    "mesh_pose.wgsl",
    "mesh_refit.wgsl",
    "mesh_sdf.wgsl",
    "target_embed.wgsl",
    "target_pose_mesh.wgsl",
    "shared/vortex.wgsl",
    "vortex_spawn.wgsl",
    "vortex_commit.wgsl",
    "vortex_splat.wgsl",
    "combine.wgsl",
    "vortex_pse.wgsl",
    "vortex_spin.wgsl",
    "vortex_keep.wgsl",
    "vortex_compact.wgsl",
    "shared/render.wgsl",
    "shadow_map.wgsl",
    "occlusion.wgsl",
    "depth_keys.wgsl",
    "composite.wgsl",
    "volume_blocks.wgsl",
    "volume_gather.wgsl",
);

/// Files with vertex and fragment entry points (render pipelines), not compute kernels.
pub const RENDER_SHADERS: &[&str] = &["composite.wgsl"];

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
