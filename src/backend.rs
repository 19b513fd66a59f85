//! Which backend a run uses, and why: the choice `--backend auto` makes and
//! `wisp run` and `wisp info` report.

use crate::error::Result;
use crate::gpu::GpuContext;
use crate::sim::BackendKind;

/// A backend the user may ask for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preference {
    /// A hardware GPU when there is one; otherwise the parallel CPU path.
    Auto,
    Gpu,
    Cpu,
    Twin,
}

/// The backend chosen, the device when it is the GPU, and why.
#[derive(Debug)]
pub struct Choice {
    pub kind: BackendKind,
    pub ctx: Option<GpuContext>,
    pub reason: String,
}

/// (Defined beside the context, below the primitives that also ask it.)
pub use crate::gpu::is_software;

/// Choose. `auto` takes a hardware GPU adapter when wgpu finds one; where the
/// only adapter is a software one, it takes the parallel CPU path, which the
/// figures in docs/performance.md show is faster than a software Vulkan
/// driver on the same cores (a software adapter runs the same kernels on the
/// same CPU, with barriers and atomics emulated). A named backend is taken as
/// named (`gpu` fails when there is no adapter).
pub fn choose(pref: Preference) -> Result<Choice> {
    let threads = rayon::current_num_threads();
    let cpu = |reason: String| Choice {
        kind: BackendKind::Cpu,
        ctx: None,
        reason,
    };
    match pref {
        Preference::Cpu => Ok(cpu(format!("asked for (--backend cpu), {threads} threads"))),
        Preference::Twin => Ok(Choice {
            kind: BackendKind::Twin,
            ctx: None,
            reason: "asked for (--backend twin): the single-threaded reference".into(),
        }),
        Preference::Gpu => {
            let ctx = GpuContext::headless()?;
            let reason = format!("asked for (--backend gpu): GPU adapter {}", describe(&ctx.info));
            Ok(Choice {
                kind: BackendKind::Gpu,
                ctx: Some(ctx),
                reason,
            })
        }
        Preference::Auto => match GpuContext::headless() {
            Ok(ctx) if !is_software(&ctx.info) => {
                let reason = format!("a hardware GPU adapter: {}", describe(&ctx.info));
                Ok(Choice {
                    kind: BackendKind::Gpu,
                    ctx: Some(ctx),
                    reason,
                })
            }
            Ok(ctx) => Ok(cpu(format!(
                "the only adapter is a software one ({}), which runs the kernels on these same CPU cores; \
                 the parallel CPU path ({threads} threads) is faster there (docs/performance.md); \
                 --backend gpu runs it on the adapter anyway",
                ctx.info.name
            ))),
            Err(e) => Ok(cpu(format!("{e}; {threads} threads"))),
        },
    }
}

/// "name (backend, device type)".
pub fn describe(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
}
