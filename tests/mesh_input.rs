//! Bad mesh input in a scene: every case a clear message naming the file and
//! the key, and exit status 2 from `wisp run`. No GPU needed.

use std::path::{Path, PathBuf};
use std::process::Command;

const MESHES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/meshes");

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wisp-mesh-input-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A scene in `d` whose one target is a mesh with the given extra lines.
fn scene(d: &Path, target: &str) -> PathBuf {
    let text = format!(
        r#"frames = 20
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 32
[[emitter]]
shape = "box"
center = [0.0, 0.0, 0.0]
size = [0.5, 0.5, 0.5]
markers = 1000
[control]
count = 100
[[target]]
shape = "mesh"
{target}
"#
    );
    let p = d.join("scene.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn error(d: &Path, target: &str) -> String {
    let p = scene(d, target);
    let e = wisp::scene::Scene::load(&p)
        .expect_err("the scene should be refused")
        .to_string();
    assert!(e.contains("scene.toml"), "names the scene file: {e}");
    // The CLI says the same and exits with status 2 (the user's to fix).
    let out = Command::new(env!("CARGO_BIN_EXE_wisp"))
        .args(["run", "--backend", "cpu", "--frames", "1", "--out"])
        .arg(d.join("out"))
        .arg(&p)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(
        said.contains("target[0]") && said.contains(&e),
        "the library says {e:?}, the CLI {said:?}"
    );
    e
}

#[test]
fn a_missing_mesh_file() {
    let d = dir("missing");
    let e = error(&d, r#"mesh = "nowhere.obj""#);
    assert!(e.contains("target[0].mesh") && e.contains("nowhere.obj"), "{e}");
    let e = error(&d, "");
    assert!(e.contains("target[0].mesh") && e.contains("needs mesh"), "{e}");
}

#[test]
fn a_file_that_is_not_obj() {
    let d = dir("notobj");
    std::fs::write(d.join("scene.obj"), "[domain]\nmin = [0, 0, 0]\n").unwrap();
    let e = error(&d, r#"mesh = "scene.obj""#);
    assert!(e.contains("not an OBJ file"), "{e}");
    std::fs::write(d.join("image.obj"), [0x89u8, b'P', b'N', b'G', 0, 0xff, 0xfe]).unwrap();
    let e = error(&d, r#"mesh = "image.obj""#);
    assert!(e.contains("not an OBJ file") && e.contains("image.obj"), "{e}");
}

#[test]
fn an_obj_with_no_faces_or_only_degenerate_ones() {
    let d = dir("nofaces");
    std::fs::write(d.join("points.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\n").unwrap();
    let e = error(&d, r#"mesh = "points.obj""#);
    assert!(e.contains("no faces") && e.contains("points.obj"), "{e}");
    std::fs::write(d.join("flat.obj"), "v 0 0 0\nv 0.1 0 0\nv 0.2 0 0\nf 1 2 3\nf 1 1 2\n").unwrap();
    let e = error(&d, r#"mesh = "flat.obj""#);
    assert!(e.contains("degenerate"), "{e}");
    std::fs::write(d.join("nan.obj"), "v 0 0 0\nv NaN 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let e = error(&d, r#"mesh = "nan.obj""#);
    assert!(e.contains("finite"), "{e}");
}

#[test]
fn a_keyframe_sequence_whose_topology_changes() {
    let d = dir("topology");
    let e = error(
        &d,
        &format!(
            "mesh = \"{MESHES}/creature.obj\"\n[[target.mesh_keyframe]]\nframe = 0\nfile = \"{MESHES}/creature_00.obj\"\n\
             [[target.mesh_keyframe]]\nframe = 10\nfile = \"{MESHES}/psi.obj\"\n"
        ),
    );
    assert!(e.contains("target[0].mesh_keyframe[1].file"), "{e}");
    assert!(e.contains("psi.obj") && e.contains("topology"), "{e}");
    let e = error(
        &d,
        &format!(
            "mesh = \"{MESHES}/creature.obj\"\n[[target.mesh_keyframe]]\nframe = 10\nfile = \"{MESHES}/creature_00.obj\"\n\
             [[target.mesh_keyframe]]\nframe = 5\nfile = \"{MESHES}/creature_01.obj\"\n"
        ),
    );
    assert!(e.contains("increasing frame order"), "{e}");
}

#[test]
fn a_keyframe_with_one_vertex_more_than_the_rest_mesh() {
    // The extra vertex is used by no face, so the faces alone would match.
    let d = dir("extra-vertex");
    let rest = std::fs::read_to_string(format!("{MESHES}/creature.obj")).unwrap();
    let key = std::fs::read_to_string(format!("{MESHES}/creature_00.obj")).unwrap();
    std::fs::write(d.join("rest.obj"), &rest).unwrap();
    std::fs::write(d.join("key.obj"), format!("{key}\nv 0.1 0.2 0.3\n")).unwrap();
    let e = error(
        &d,
        "mesh = \"rest.obj\"\n[[target.mesh_keyframe]]\nframe = 0\nfile = \"rest.obj\"\n\
         [[target.mesh_keyframe]]\nframe = 10\nfile = \"key.obj\"\n",
    );
    assert!(e.contains("target[0].mesh_keyframe[1].file"), "{e}");
    assert!(
        e.contains("key.obj") && e.contains("v lines") && e.contains("topology"),
        "{e}"
    );
}

#[test]
fn a_mesh_outside_the_domain() {
    let d = dir("outside");
    let e = error(
        &d,
        &format!("mesh = \"{MESHES}/psi.obj\"\n[[target.keyframe]]\nframe = 0\nposition = [0.8, 0.0, 0.0]\n"),
    );
    assert!(e.contains("outside the domain"), "{e}");
    // The teapot at its own size (32 units wide) does not fit a 2-unit domain.
    let e = error(&d, &format!("mesh = \"{MESHES}/teapot.obj\"\n"));
    assert!(e.contains("outside the domain"), "{e}");
}

#[test]
fn an_analytic_key_on_a_mesh_target() {
    let d = dir("keys");
    let e = error(&d, &format!("mesh = \"{MESHES}/psi.obj\"\nradius = 0.3\n"));
    assert!(e.contains("a mesh target has no radius"), "{e}");
}
