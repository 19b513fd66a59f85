//! A compute kernel as the Rust side knows it: its file under `wgsl/`, the
//! workgroup size it is dispatched with, and its bindings in binding order,
//! declared once with `kernel!`. The declaration makes a struct of named
//! buffers (and texture views) whose `bind` is the only binding code for that kernel: the stage
//! hosts and the twin tests both bind through it, and a test checks its field
//! names against the kernel's `@binding` variables (so a twin's argument order,
//! the kernel's bindings and the host's binding list cannot drift apart).

use crate::error::Result;
use crate::gpu::{dispatch, GpuContext};

/// One compute kernel (entry point `main`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Kernel {
    /// Path under `wgsl/`, e.g. `correspondence/swap.wgsl`.
    pub file: &'static str,
    /// The compute pass label, e.g. `wisp.swap`.
    pub label: &'static str,
    /// Threads per workgroup (checked against the shader's `@workgroup_size`).
    pub workgroup: u32,
    /// The `@binding(i)` variable names, i = 0, 1, ...
    pub bindings: &'static [&'static str],
}

impl Kernel {
    /// Compile the kernel (under an error scope; errors are returned).
    pub fn pipeline(&self, ctx: &GpuContext) -> Result<wgpu::ComputePipeline> {
        ctx.compute_pipeline(self.file, &[])
    }

    /// Record one labelled pass over `items` threads (rounded up to workgroups;
    /// nothing when `items` is 0).
    pub fn dispatch(
        &self,
        enc: &mut wgpu::CommandEncoder,
        pipeline: &wgpu::ComputePipeline,
        bind_group: &wgpu::BindGroup,
        items: usize,
    ) {
        dispatch(
            enc,
            self.label,
            pipeline,
            bind_group,
            crate::gpu::groups(items, self.workgroup),
            None,
        );
    }
}

/// Declare a kernel's bindings:
///
/// ```ignore
/// kernel! {
///     /// wgsl/correspondence/swap.wgsl: one thread per proposed pair.
///     pub struct SwapBinds("correspondence/swap.wgsl", "wisp.swap", WORKGROUP) {
///         sim, frame, sp, counters, ctrl_pos, targets, assign
///     }
/// }
/// ```
///
/// makes `SwapBinds<'a>` with one `wgpu::BufferBinding` field per binding, in
/// binding order, `SwapBinds::KERNEL`, `SwapBinds::bind(ctx, pipeline)` and
/// `SwapBinds::run(ctx, pipeline, items)`. A field written `name: view` is a
/// texture binding instead (sampled or storage), a `&wgpu::TextureView`.
macro_rules! kernel {
    ($(#[$m:meta])* $vis:vis struct $name:ident($file:literal, $label:literal, $wg:expr) {
        $($(#[$fm:meta])* $field:ident $(: $kind:ident)?),+ $(,)?
    }) => {
        $(#[$m])*
        #[derive(Clone, Debug)]
        $vis struct $name<'a> {
            $(
                $(#[$fm])*
                #[doc = concat!("The kernel's `", stringify!($field), "` binding (bound in field order).")]
                pub $field: $crate::kernel::binding_ty!('a $($kind)?),
            )+
        }
        impl $name<'_> {
            /// The kernel: its file, pass label, workgroup size and binding names.
            pub const KERNEL: $crate::kernel::Kernel = $crate::kernel::Kernel {
                file: $file,
                label: $label,
                workgroup: $wg,
                bindings: &[$(stringify!($field)),+],
            };
            /// Bind group 0 of `pipeline`, the fields in binding order.
            pub fn bind(&self, ctx: &$crate::gpu::GpuContext, pipeline: &wgpu::ComputePipeline) -> wgpu::BindGroup {
                use $crate::kernel::Resource as _;
                ctx.bind_resources($label, pipeline, vec![$(self.$field.resource()),+])
            }
            /// Bind, dispatch over `items` threads, submit and wait, under an
            /// error scope (twin tests and tools; stages record through their hosts).
            pub fn run(
                &self,
                ctx: &$crate::gpu::GpuContext,
                pipeline: &wgpu::ComputePipeline,
                items: usize,
            ) -> $crate::error::Result<()> {
                ctx.scoped($label, || {
                    let bg = self.bind(ctx, pipeline);
                    let mut enc = ctx.encoder($label);
                    Self::KERNEL.dispatch(&mut enc, pipeline, &bg, items);
                    ctx.submit_and_wait(enc)
                })
            }
        }
    };
}
pub(crate) use kernel;

/// A `kernel!` field's type: a buffer binding, or (`view`) a texture view.
macro_rules! binding_ty {
    ($l:lifetime) => {
        wgpu::BufferBinding<$l>
    };
    ($l:lifetime view) => {
        &$l wgpu::TextureView
    };
}
pub(crate) use binding_ty;

/// What a `kernel!` field binds.
pub trait Resource {
    fn resource(&self) -> wgpu::BindingResource<'_>;
}

impl Resource for wgpu::BufferBinding<'_> {
    fn resource(&self) -> wgpu::BindingResource<'_> {
        wgpu::BindingResource::Buffer(self.clone())
    }
}

impl Resource for &wgpu::TextureView {
    fn resource(&self) -> wgpu::BindingResource<'_> {
        wgpu::BindingResource::TextureView(self)
    }
}
