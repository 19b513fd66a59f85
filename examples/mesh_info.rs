//! Print what loading a mesh finds: `cargo run --example mesh_info -- file.obj`.
fn main() {
    for a in std::env::args().skip(1) {
        match wisp::mesh::TriMesh::load(std::path::Path::new(&a)) {
            Ok(m) => println!("{a}: {}", m.report),
            Err(e) => println!("{a}: error: {e}"),
        }
    }
}
