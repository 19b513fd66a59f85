//! Splat, blur, scan and sort at 10^5, 10^6 and 4·10^6 elements: GPU (timestamp
//! queries where the adapter has them, else wall clock around a waited submit)
//! beside the CPU twin, with throughput and the GPU/CPU ratio.
//!
//! `cargo bench --bench primitives` (sizes: `WISP_BENCH_SIZES=1e5,1e6`).

use glam::{UVec3, Vec4};
use std::time::Instant;
use wisp::prims::blur::{self, BlurPlan};
use wisp::prims::scan::{self, ScanPlan};
use wisp::prims::sort::{self, SortPlan};
use wisp::prims::splat::{self, SplatParams, SplatPlan};
use wisp::timing::GpuTimer;
use wisp::{twin, GpuContext, Grid, Primitives};

const REPS: usize = 3;

struct Row {
    name: &'static str,
    n: usize,
    detail: String,
    gpu_ms: f64,
    clock: &'static str,
    cpu_ms: f64,
}

/// Best of REPS GPU runs of `record` (after one warm-up).
fn time_gpu(
    ctx: &GpuContext,
    timer: &mut Option<GpuTimer>,
    record: &dyn Fn(&mut wgpu::CommandEncoder),
) -> (f64, &'static str) {
    let mut best = f64::INFINITY;
    let mut clock = "wall";
    for rep in 0..=REPS {
        let mut enc = ctx.encoder("bench");
        let t0 = Instant::now();
        let ms = match timer {
            Some(t) => {
                t.span(&mut enc, "span", |e| record(e));
                let spans = t.finish(ctx, enc).expect("timer");
                clock = "timestamp";
                spans[0].1
            }
            None => {
                record(&mut enc);
                ctx.submit_and_wait(enc).expect("submit");
                t0.elapsed().as_secs_f64() * 1e3
            }
        };
        if rep > 0 {
            best = best.min(ms);
        }
    }
    (best, clock)
}

fn time_cpu(mut f: impl FnMut()) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..REPS {
        let t0 = Instant::now();
        f();
        best = best.min(t0.elapsed().as_secs_f64() * 1e3);
    }
    best
}

fn random_points(n: usize, seed: u32) -> Vec<Vec4> {
    let mut s = wisp::rng::Stream::new(seed, wisp::rng::stage::TEST);
    (0..n)
        .map(|_| Vec4::new(s.range(-1.0, 1.0), s.range(-1.0, 1.0), s.range(-1.0, 1.0), 0.0))
        .collect()
}

fn random_u32(n: usize, seed: u32) -> Vec<u32> {
    let mut s = wisp::rng::Stream::new(seed, wisp::rng::stage::TEST);
    (0..n).map(|_| s.next_u32()).collect()
}

fn main() {
    let sizes: Vec<usize> = std::env::var("WISP_BENCH_SIZES")
        .unwrap_or_else(|_| "1e5,1e6,4e6".into())
        .split(',')
        .map(|s| s.trim().parse::<f64>().expect("WISP_BENCH_SIZES: numbers like 1e6") as usize)
        .collect();
    let ctx = match GpuContext::headless() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("primitives bench: {e}");
            std::process::exit(1);
        }
    };
    let prims = Primitives::new(&ctx).expect("pipelines");
    // The device's own ranking first, then every other one it runs.
    let others: Vec<Primitives> = sort::Ranking::runnable(prims.ranking, ctx.features(), &ctx.info)
        .into_iter()
        .skip(1)
        .map(|r| Primitives::with_ranking(&ctx, r).expect("sort pipelines"))
        .collect();
    let sort_row = |r: sort::Ranking| match r {
        sort::Ranking::Subgroup => "radix sort (subgroup)",
        sort::Ranking::Serial => "radix sort (serial)",
        _ => "radix sort (portable)",
    };
    let mut timer = GpuTimer::new(&ctx, 1);
    let mut rows = Vec::new();

    for &n in &sizes {
        // Splat n particles into 64³.
        let grid = Grid::cube(-1.0, 2.0, 64).unwrap();
        let pts = random_points(n, 1);
        let pb = twin::upload(&ctx, "bench.points", &pts).unwrap();
        let plan = SplatPlan::new(&prims, &grid, &pb, n as u32, n as u32).unwrap();
        let (gpu_ms, clock) = time_gpu(&ctx, &mut timer, &|e| plan.record(&prims, e));
        let params = SplatParams::new(&grid, n as u32, plan.scale);
        let mut g = vec![0i32; grid.n_cells()];
        let cpu_ms = time_cpu(|| {
            g.fill(0);
            let mut st = [0u32; 2];
            splat::splat(&params, &pts, &mut g, &mut st);
        });
        rows.push(Row {
            name: "splat",
            n,
            detail: "into 64^3".into(),
            gpu_ms,
            clock,
            cpu_ms,
        });

        // Tent blur (radius 3) of a grid of about n cells.
        let side = (n as f64).cbrt().round() as u32;
        let dims = UVec3::splat(side);
        let cells = (side * side * side) as usize;
        let src: Vec<f32> = random_u32(cells, 2).iter().map(|&h| wisp::rng::u01(h)).collect();
        let sb = twin::upload(&ctx, "bench.src", &src).unwrap();
        let ob = ctx.storage_buffer("bench.out", cells as u64 * 4).unwrap();
        let bp = BlurPlan::new(&prims, dims, 3, &sb, &ob).unwrap();
        let (gpu_ms, clock) = time_gpu(&ctx, &mut timer, &|e| bp.record(&prims, e));
        let cpu_ms = time_cpu(|| {
            blur::tent_blur_3d(dims, 3, &src).unwrap();
        });
        rows.push(Row {
            name: "tent blur",
            n: cells,
            detail: format!("{side}^3, r=3"),
            gpu_ms,
            clock,
            cpu_ms,
        });

        // Exclusive scan of n u32 (in place; re-scanning scanned data costs the same).
        let data = random_u32(n, 3);
        let db = twin::upload(&ctx, "bench.scan", &data).unwrap();
        let sp = ScanPlan::new(&prims, &db, n as u64).unwrap();
        let (gpu_ms, clock) = time_gpu(&ctx, &mut timer, &|e| sp.record(&prims, e));
        let cpu_ms = time_cpu(|| {
            let mut d = data.clone();
            scan::exclusive_scan(&mut d);
        });
        rows.push(Row {
            name: "scan",
            n,
            detail: "u32, exclusive".into(),
            gpu_ms,
            clock,
            cpu_ms,
        });

        // Radix sort of n key-value pairs, 32-bit keys. Each GPU rep sorts the
        // previous rep's output; LSD radix sort costs the same on any input.
        let keys = random_u32(n, 4);
        let vals: Vec<u32> = (0..n as u32).collect();
        let kb = twin::upload(&ctx, "bench.keys", &keys).unwrap();
        let vb = twin::upload(&ctx, "bench.vals", &vals).unwrap();
        let so = SortPlan::new(&prims, &kb, Some(&vb), n as u32, 32).unwrap();
        let (gpu_ms, clock) = time_gpu(&ctx, &mut timer, &|e| so.record(&prims, e));
        let cpu_ms = time_cpu(|| {
            let mut k = keys.clone();
            let mut v = vals.clone();
            sort::radix_sort(&mut k, Some(&mut v), 32);
        });
        rows.push(Row {
            name: sort_row(prims.ranking),
            n,
            detail: "u32 key + u32 value".into(),
            gpu_ms,
            clock,
            cpu_ms,
        });
        // The other rankings beside the device's own, on the same keys.
        for pp in &others {
            let so = SortPlan::new(pp, &kb, Some(&vb), n as u32, 32).unwrap();
            let (gpu_ms, clock) = time_gpu(&ctx, &mut timer, &|e| so.record(pp, e));
            rows.push(Row {
                name: sort_row(pp.ranking),
                n,
                detail: "u32 key + u32 value".into(),
                gpu_ms,
                clock,
                cpu_ms,
            });
        }
        let std_ms = time_cpu(|| {
            let mut kv: Vec<(u32, u32)> = keys.iter().copied().zip(vals.iter().copied()).collect();
            kv.sort_by_key(|p| p.0);
        });
        rows.push(Row {
            name: "  (std stable sort)",
            n,
            detail: "CPU reference".into(),
            gpu_ms: f64::NAN,
            clock: "-",
            cpu_ms: std_ms,
        });
    }

    println!(
        "adapter: {} ({:?}, {:?})",
        ctx.info.name, ctx.info.backend, ctx.info.device_type
    );
    println!("CPU twins: single-threaded, as written loop-for-loop beside the kernels");
    println!(
        "{:<20} {:>9} {:<22} {:>10} {:>10} {:>10} {:>11} {:>11} {:>9}",
        "primitive", "n", "detail", "GPU ms", "clock", "CPU ms", "GPU Mel/s", "CPU Mel/s", "CPU/GPU"
    );
    for r in rows {
        let tp = |ms: f64| r.n as f64 / (ms * 1e3);
        println!(
            "{:<20} {:>9} {:<22} {:>10.3} {:>10} {:>10.3} {:>11.1} {:>11.1} {:>9.2}",
            r.name,
            r.n,
            r.detail,
            r.gpu_ms,
            r.clock,
            r.cpu_ms,
            tp(r.gpu_ms),
            tp(r.cpu_ms),
            r.cpu_ms / r.gpu_ms
        );
    }
}
