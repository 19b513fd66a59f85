//! The examples and the README's Rust snippet are what an app outside the crate
//! would write, but they build with the crate's dev-dependencies, which turn
//! the `internals` feature on. So the compiler cannot tell if they reach into
//! a crate-private module. This test reads them and refuses any path into a
//! module that `internal!` declares (in src/lib.rs, src/sim/mod.rs and
//! src/prims/mod.rs).

use std::path::Path;

fn read(p: &str) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(p)).unwrap_or_else(|e| panic!("{p}: {e}"))
}

/// The modules of `file`'s `internal! { mod a; mod b; }` blocks, as paths under `prefix`.
fn internal_modules(file: &str, prefix: &str) -> Vec<String> {
    let text = read(file);
    let start = text
        .find("internal! {")
        .unwrap_or_else(|| panic!("{file}: no internal! block"));
    let block = &text[start..start + text[start..].find('}').unwrap()];
    block
        .lines()
        .filter_map(|l| {
            l.trim()
                .strip_prefix("mod ")?
                .strip_suffix(';')
                .map(|m| format!("{prefix}{m}"))
        })
        .collect()
}

#[test]
fn examples_and_readme_use_only_the_public_api() {
    let mut internal = internal_modules("src/lib.rs", "wisp::");
    internal.extend(internal_modules("src/sim/mod.rs", "wisp::sim::"));
    internal.extend(internal_modules("src/prims/mod.rs", "wisp::prims::"));
    assert!(internal.len() > 20, "found the internal modules: {internal:?}");
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut sources: Vec<(String, String)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "rs"))
        .map(|p| (p.display().to_string(), std::fs::read_to_string(&p).unwrap()))
        .collect();
    // The README's Rust blocks (its prose may name internals for contributors).
    let readme = read("README.md");
    let blocks: Vec<&str> = readme
        .split("```rust")
        .skip(1)
        .map(|b| b.split("```").next().unwrap())
        .collect();
    assert!(!blocks.is_empty(), "the README has a Rust snippet");
    sources.push(("README.md".into(), blocks.concat()));
    for (name, text) in &sources {
        // The example tools for the crate's own maintenance are not apps.
        if name.ends_with("make_meshes.rs") || name.ends_with("mesh_info.rs") || name.ends_with("depth_key_bits.rs") {
            continue;
        }
        for m in &internal {
            for (i, _) in text.match_indices(m.as_str()) {
                let next = text[i + m.len()..].chars().next();
                // `wisp::mesh` but not `wisp::mesh_x`.
                if next.is_none_or(|c| !(c.is_alphanumeric() || c == '_')) {
                    panic!("{name} uses the crate-private {m}");
                }
            }
        }
    }
}
