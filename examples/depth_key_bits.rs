//! What fewer depth-key bits would cost in the picture: a scene run a few
//! frames on the CPU twin, then its last frame composited again with the
//! depth sort on the top `b` of the key's 30 significant bits (ties keep
//! marker order, as the stable sort does), against the full 32-bit key.
//! Fewer bits mean fewer radix passes (8 bits each) and, stored as u16, 4
//! bytes a marker less (keys and their ping-pong); this measures the error.
//!
//! `cargo run --release --example depth_key_bits -- [SCENE] [MARKERS] [FRAMES]`
//! (defaults: scenes/sphere-turbulent.toml, 1e6, 3).

use wisp::prims::sort::radix_sort;
use wisp::scene::Scene;
use wisp::sim::params::FrameParams;
use wisp::sim::stages::render::{composite, depth_sort};
use wisp::sim::Simulation;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args.first().map_or("scenes/sphere-turbulent.toml", |s| s.as_str());
    let markers: f64 = args.get(1).map_or(Ok(1e6), |s| s.parse())?;
    let frames: u32 = args.get(2).map_or(Ok(3), |s| s.parse())?;
    let scene = wisp::bench::scaled(&Scene::load(path.as_ref())?, markers as u64);
    let mut sim = Simulation::cpu(&scene)?;
    for _ in 0..frames {
        sim.step()?;
    }
    let fp = FrameParams::from_scene(&scene, frames - 1);
    let cpu = sim.cpu_state().ok_or("a CPU simulation")?;
    let r = cpu.render.as_ref().ok_or("the scene has no [render]")?;
    let rp = r.rp;
    let n = rp.n_markers as usize;
    let live = fp.n_emitted.min(rp.n_markers) as usize;
    let (mut keys, mut order) = (vec![0u32; n], vec![0u32; n]);
    depth_sort::depth_keys(&rp, &cpu.marker_pos, &mut keys, &mut order);
    let full = {
        let (mut k, mut o) = (keys.clone(), order.clone());
        radix_sort(&mut k, Some(&mut o), 32);
        composite::composite(&rp, &o, &cpu.marker_pos, &r.shade, None, live)
    };
    println!(
        "scene {path}, {n} markers, frame {} composited at {}x{}",
        frames - 1,
        rp.width,
        rp.height
    );
    println!(
        "{:>9} {:>7} {:>16} {:>16} {:>15}",
        "key bits", "passes", "mean |diff|/255", "max |diff|/255", "pixels changed"
    );
    for bits in [32u32, 24, 20, 16, 12, 8] {
        // The key spans 30 bits (inverted depth + 2^29 in [2^27, 7 * 2^27]; the
        // top two bits are always set): keep the top `bits` of those 30.
        let (mut k, mut o) = (keys.clone(), order.clone());
        if bits < 32 {
            let shift = 30 - bits;
            let mask = (1u32 << bits) - 1;
            for x in k.iter_mut() {
                // Not-yet-emitted markers (key u32::MAX) stay last.
                *x = if *x == u32::MAX { mask } else { (*x >> shift) & mask };
            }
        }
        radix_sort(&mut k, Some(&mut o), bits);
        let img = composite::composite(&rp, &o, &cpu.marker_pos, &r.shade, None, live);
        let (mut sum, mut max, mut changed) = (0u64, 0u8, 0usize);
        for (a, b) in img.chunks(4).zip(full.chunks(4)) {
            let mut any = false;
            for c in 0..3 {
                let d = a[c].abs_diff(b[c]);
                sum += d as u64;
                max = max.max(d);
                any |= d != 0;
            }
            changed += any as usize;
        }
        let px = full.len() / 4;
        println!(
            "{:>9} {:>7} {:>16.4} {:>16} {:>14.2}%",
            bits,
            bits.div_ceil(8),
            sum as f64 / (3 * px) as f64,
            max,
            100.0 * changed as f64 / px as f64
        );
    }
    Ok(())
}
