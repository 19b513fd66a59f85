// A mesh collider's lattice and vertex blends, as its kernels read them
// (colliders/collider_mesh_pose, collider_mesh_faces, collider_mesh_sdf). Mirrors
// sim::stages::colliders::SolidParams.

struct SolidParams {
    // The lattice's local origin and node spacing.
    lattice: vec4<f32>,
    // (nodes along x, y, z, the lattice's first node in csdf).
    dims: vec4<u32>,
    // (vertices, deforming 0 / 1, triangles, 0).
    counts: vec4<u32>,
    // This frame's blend (weight, slot a, slot b, band: distances clamp there).
    now: vec4<f32>,
    // The frame before's blend (weight, slot a, slot b, how far off a face
    // its sides are tested for being buried).
    before: vec4<f32>,
}
