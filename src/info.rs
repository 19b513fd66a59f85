//! What `wisp info` reports: the adapters wgpu finds and what matters to wisp.

use crate::gpu;
use std::fmt::Write as _;

/// A text report of every adapter, the one wisp would use, and its limits.
pub fn report() -> String {
    pollster::block_on(report_async())
}

async fn report_async() -> String {
    let instance = gpu::new_instance();
    let adapters = gpu::list_adapters(&instance).await;
    let mut s = String::new();
    let env = |k: &str| std::env::var(k).unwrap_or_else(|_| "(unset)".into());
    let _ = writeln!(
        s,
        "WGPU_BACKEND={}  WGPU_ADAPTER_NAME={}",
        env("WGPU_BACKEND"),
        env("WGPU_ADAPTER_NAME")
    );
    if adapters.is_empty() {
        let _ = writeln!(s, "adapters: none found");
    } else {
        let _ = writeln!(s, "adapters:");
        for a in &adapters {
            let i = a.get_info();
            let _ = writeln!(
                s,
                "  - {} | backend {:?} | {:?} | driver {} {}",
                i.name, i.backend, i.device_type, i.driver, i.driver_info
            );
        }
    }
    match gpu::choose_adapter(&instance).await {
        Ok(a) => {
            let i = a.get_info();
            let l = a.limits();
            let f = a.features();
            let yes = |b: bool| if b { "yes" } else { "no" };
            let _ = writeln!(s, "wisp would use: {} ({:?}, {:?})", i.name, i.backend, i.device_type);
            let _ = writeln!(
                s,
                "  max storage binding size : {} MiB ({} bytes)",
                l.max_storage_buffer_binding_size >> 20,
                l.max_storage_buffer_binding_size
            );
            let _ = writeln!(
                s,
                "  max buffer size          : {} MiB ({} bytes)",
                l.max_buffer_size >> 20,
                l.max_buffer_size
            );
            let _ = writeln!(
                s,
                "  workgroup storage        : {} bytes",
                l.max_compute_workgroup_storage_size
            );
            let _ = writeln!(
                s,
                "  invocations / workgroup  : {}",
                l.max_compute_invocations_per_workgroup
            );
            let _ = writeln!(
                s,
                "  workgroups / dimension   : {}",
                l.max_compute_workgroups_per_dimension
            );
            let _ = writeln!(
                s,
                "  storage buffers / stage  : {}",
                l.max_storage_buffers_per_shader_stage
            );
            let _ = writeln!(
                s,
                "  timestamp queries        : {}",
                yes(f.contains(wgpu::Features::TIMESTAMP_QUERY))
            );
            let sub = f.contains(wgpu::Features::SUBGROUP);
            let _ = writeln!(
                s,
                "  subgroups                : {}{}",
                yes(sub),
                if sub {
                    format!(" (size {}..{})", i.subgroup_min_size, i.subgroup_max_size)
                } else {
                    String::new()
                }
            );
            let ranking = crate::prims::sort::Ranking::for_adapter(f & gpu::OPTIONAL_FEATURES, &i);
            // A WISP_SORT_RANKING that did not take (misspelt, or a kernel
            // this adapter cannot run) is said here rather than ignored.
            let ignored = match std::env::var("WISP_SORT_RANKING") {
                Ok(v) if v.trim() != ranking.name() => format!(
                    " (WISP_SORT_RANKING={v:?} ignored: not one of portable, subgroup, serial, or not runnable here)"
                ),
                _ => String::new(),
            };
            let _ = writeln!(s, "  radix sort ranking       : {}{ignored}", ranking.describe());
            let _ = writeln!(
                s,
                "  float32 atomics          : {}",
                yes(f.contains(wgpu::Features::SHADER_FLOAT32_ATOMIC))
            );
        }
        Err(e) => {
            let _ = writeln!(
                s,
                "wisp would use: the CPU, parallel (the CPU twin with --backend twin): {e}"
            );
        }
    }
    let chosen = match crate::backend::choose(crate::backend::Preference::Auto) {
        Ok(c) => format!("{}: {}", c.kind.name(), c.reason),
        Err(e) => format!("none ({e})"),
    };
    let _ = writeln!(s, "--backend auto chooses {chosen}");
    s
}
