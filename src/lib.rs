//! wisp: target-driven smoke on the GPU, after Madill & Mould, "Target Particle
//! Control of Smoke Simulation" (GI 2013). Every stage is a WGSL compute kernel
//! with a CPU twin that the tests hold it to.
//!
//! The library takes the caller's `wgpu::Device`/`Queue` ([`GpuContext::from_device`]),
//! records into the caller's encoder, and exposes the buffers it owns:
//!
//! - [`scene::Scene`]: load a scene file (or build one in code) and check it;
//! - [`Simulation`]: run it on the caller's device ([`Simulation::gpu`]) or
//!   on the CPU ([`Simulation::cpu`]), one frame per [`Simulation::record_step`];
//! - [`SmokeRenderer`]: draw its markers into the caller's render pass, lit,
//!   sorted and depth-tested against the caller's geometry;
//! - [`sim::GpuView`]: the simulation's buffers, to bind in the caller's own
//!   pipelines; [`readback`]: reading results without stalling;
//! - [`prims`]: the GPU primitives (sort, scan, splat, blur) and their plans.
//!
//! `docs/embedding.md` walks through an app that does all of this.
#![warn(missing_docs)]
// Without `internals`, items that only the tests and benches use (twins' entry
// points, test kernels) are unreachable; with it, as before, they are public.
#![cfg_attr(not(feature = "internals"), allow(dead_code, unused_imports))]

/// Modules the library's own tests, benches and CLI reach into (stage hosts,
/// twins, the runner): crate-private, and public only with the `internals`
/// feature, which the crate's tests turn on for themselves (a dev-dependency
/// on itself) so they can hold every kernel to its twin.
macro_rules! internal {
    ($($(#[$m:meta])* mod $name:ident;)*) => {$(
        $(#[$m])* #[cfg(feature = "internals")] #[doc(hidden)] pub mod $name;
        $(#[$m])* #[cfg(not(feature = "internals"))] pub(crate) mod $name;
    )*};
}
pub(crate) use internal;

pub mod cli;
pub mod error;
pub mod gpu;
pub mod grid;
pub mod image;
pub mod prims;
pub mod readback;
pub mod renderer;
pub mod scene;
pub mod sim;
pub mod split;

internal! {
    mod accuracy;
    mod backend;
    mod bench;
    mod checkpoint;
    mod export;
    mod farm;
    mod host;
    mod info;
    mod kernel;
    mod mesh;
    mod rng;
    mod runner;
    mod shaders;
    mod timing;
    mod twin;
    mod vdb;
    #[cfg(feature = "view")]
    mod view;
    mod volume;
}
mod failpoint;

pub use error::{Result, WispError};
pub use gpu::GpuContext;
pub use grid::Grid;
pub use prims::Primitives;
pub use renderer::{ClipDepth, Handedness, SmokeCamera, SmokeRenderer, SmokeTarget};
pub use sim::Simulation;
pub use split::{Layout, SplitBuffer};

// The README's library snippet, compiled as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
