//! One module per stage of the frame, in the frame's order (see
//! [`super::plan::Stage`]); each holds the stage's parameters, its CPU twin(s)
//! written loop-for-loop like the kernels, and its GPU host (pipelines, the
//! kernels' binding structs, recording). Each module's kernels are in the
//! `wgsl/` folder of the same name.
//!
//! | stage | module | kernels |
//! |---|---|---|
//! | emit | [`emit`] | `wgsl/emit/` |
//! | color (coloured scenes) | [`color`] | `wgsl/color/` |
//! | marker density, control density | [`density`] | `wgsl/prims/` (splat, blur) |
//! | place | [`place`] | `wgsl/place/` |
//! | target sampling, target pose | [`targets`] (+ [`mesh_targets`]) | `wgsl/targets/`, `wgsl/mesh_targets/` |
//! | target switch | [`target_switch`] | `wgsl/target_switch/` |
//! | correspondence | [`correspondence`] | `wgsl/correspondence/` |
//! | forces | [`forces`] | `wgsl/forces/` |
//! | attraction | [`attraction`] | `wgsl/attraction/` |
//! | control velocity | [`control_velocity`] | `wgsl/control_velocity/` |
//! | vortices | [`vortices`] | `wgsl/vortices/` |
//! | curl noise | [`forces`] | `wgsl/forces/` |
//! | advect | [`advect`] | `wgsl/advect/` |
//! | vortex removal | [`vortex_removal`] | `wgsl/vortex_removal/` |
//! | redistribute | [`redistribute`] | `wgsl/redistribute/` |
//! | shadow map, occlusion, depth sort, composite | [`render`] | `wgsl/render/` |
//! | (stats, on request) | [`stats`] | `wgsl/stats/` |

pub mod advect;
pub mod attraction;
pub mod colliders;
pub mod color;
pub mod control_velocity;
pub mod correspondence;
pub mod density;
pub mod emit;
pub mod forces;
pub mod mesh_targets;
pub mod place;
pub mod redistribute;
pub mod render;
pub mod stats;
pub mod target_switch;
pub mod targets;
pub mod vortex_removal;
pub mod vortices;

use crate::kernel::Kernel;

/// Every stage kernel (compute), for the shader tests.
pub fn kernels() -> Vec<Kernel> {
    [
        emit::KERNELS,
        color::KERNELS,
        place::KERNELS,
        targets::KERNELS,
        mesh_targets::KERNELS,
        target_switch::KERNELS,
        correspondence::KERNELS,
        forces::KERNELS,
        colliders::KERNELS,
        attraction::KERNELS,
        control_velocity::KERNELS,
        vortices::KERNELS,
        advect::KERNELS,
        vortex_removal::KERNELS,
        redistribute::KERNELS,
        stats::KERNELS,
        render::shadow_map::KERNELS,
        render::occlusion::KERNELS,
        render::depth_sort::KERNELS,
        render::composite::KERNELS,
        render::composite::COLOR_KERNELS,
    ]
    .concat()
}
