//! wisp: target-driven smoke on the GPU, after Madill & Mould, "Target Particle
//! Control of Smoke Simulation" (GI 2013). Every stage is a WGSL compute kernel
//! with a CPU twin that the tests hold it to.
//!
//! The library takes the caller's `wgpu::Device`/`Queue` ([`GpuContext::from_device`]),
//! records into the caller's encoder, and exposes the buffers it owns.

pub mod accuracy;
pub mod backend;
pub mod bench;
pub mod checkpoint;
pub mod error;
pub mod export;
mod failpoint;
pub mod gpu;
pub mod grid;
pub mod host;
pub mod image;
pub mod info;
pub mod kernel;
pub mod mesh;
pub mod prims;
pub mod readback;
pub mod rng;
pub mod runner;
pub mod scene;
pub mod shaders;
pub mod sim;
pub mod split;
pub mod timing;
pub mod twin;
pub mod vdb;
#[cfg(feature = "view")]
pub mod view;
pub mod volume;

pub use error::{Result, WispError};
pub use gpu::GpuContext;
pub use grid::Grid;
pub use prims::Primitives;
pub use split::{Layout, SplitBuffer};
