//! The simulation's state as named byte sections, for checkpoints: every
//! buffer that carries information from one frame to the next (markers,
//! control and target particles, the assignment, the counters, the vortices,
//! the grids a frame reads before it rewrites them, the per-marker shade, a
//! deforming mesh's embedding). Everything else a frame recomputes before it
//! reads it. The names are the same on both backends and each section's bytes
//! are the buffer's logical contents, so a section read on one backend has the
//! layout the other expects.

use super::cpu::CpuSim;
use super::gpu::GpuSim;
use super::params::SimParams;
use crate::error::{Result, WispError};
use crate::scene::Scene;
use crate::split::SplitBuffer;
use crate::twin;

/// One section: a name and its length in bytes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Section {
    pub name: String,
    pub bytes: u64,
}

fn sec(name: impl Into<String>, bytes: usize) -> Section {
    Section {
        name: name.into(),
        bytes: bytes as u64,
    }
}

/// The sections of a scene's simulation state, in a fixed order (the same
/// on every backend).
pub fn sections(scene: &Scene) -> Vec<Section> {
    let sim = SimParams::from_scene(scene);
    let (m, n, cells) = (
        sim.n_markers as usize,
        sim.n_controls as usize,
        sim.grid.n_cells as usize,
    );
    let v4 = 16;
    let mut s = vec![
        sec("markers.pos", m * v4),
        sec("markers.prev_vel", m * v4),
    ];
    if scene.colored() {
        s.push(sec("markers.color", m * 4));
    }
    s.extend([
        sec("controls.pos", n * v4),
        sec("controls.vel", n * v4),
        sec("controls.assignment", n * 4),
        sec("targets.local", n * v4),
        sec("targets.world", n * v4),
        sec("counters", 16),
        sec("grid.velocity", cells * v4),
        sec("grid.marker_density", cells * 4),
        sec("grid.control_density", cells * 4),
        sec("target.sdf", cells * 4),
    ]);
    if let Some(t) = &scene.turbulence {
        let cap = t.capacity as usize;
        s.extend([
            sec("grid.combined", cells * v4),
            sec("vortex.pos", cap * v4),
            sec("vortex.omega", cap * v4),
            sec("vortex.prev_vel", cap * v4),
            sec("grid.turbulent_energy", cells * 4),
        ]);
    }
    if scene.render.is_some() {
        s.push(sec("render.shade", m * 4));
    }
    for (i, t) in scene.targets.iter().enumerate() {
        if t.loaded.as_ref().is_some_and(|l| l.deforming()) {
            s.push(sec(format!("target[{i}].embed_tet"), n * 4));
            s.push(sec(format!("target[{i}].embed_bary"), n * v4));
        }
    }
    s
}

fn missing(name: &str) -> WispError {
    WispError::invalid("checkpoint section", name, "a section of this simulation's state")
}

/// The host slice holding section `name` (as bytes).
fn cpu_slice<'a>(c: &'a mut CpuSim, name: &str) -> Result<&'a mut [u8]> {
    use bytemuck::cast_slice_mut as b;
    Ok(match name {
        "markers.pos" => b(&mut c.marker_pos[..]),
        "markers.prev_vel" => b(&mut c.marker_vel[..]),
        "markers.color" => b(&mut c.marker_color.as_mut().ok_or_else(|| missing(name))?.colors[..]),
        "controls.pos" => b(&mut c.control_pos[..]),
        "controls.vel" => b(&mut c.control_vel[..]),
        "controls.assignment" => b(&mut c.assignment[..]),
        "targets.local" => b(&mut c.target_local[..]),
        "targets.world" => b(&mut c.target_world[..]),
        "counters" => b(&mut c.counters[..]),
        "grid.velocity" => b(&mut c.velocity[..]),
        "grid.marker_density" => b(&mut c.marker_density[..]),
        "grid.control_density" => b(&mut c.control_density[..]),
        "target.sdf" => b(&mut c.sdf[..]),
        "grid.combined" | "vortex.pos" | "vortex.omega" | "vortex.prev_vel" | "grid.turbulent_energy" => {
            let v = c.vortex.as_mut().ok_or_else(|| missing(name))?;
            match name {
                "grid.combined" => b(&mut v.combined[..]),
                "vortex.pos" => b(&mut v.pos[..]),
                "vortex.omega" => b(&mut v.omega[..]),
                "vortex.prev_vel" => b(&mut v.prev[..]),
                _ => b(&mut v.energy[..]),
            }
        }
        "render.shade" => b(&mut c.render.as_mut().ok_or_else(|| missing(name))?.shade[..]),
        _ => {
            let (i, field) = mesh_section(name).ok_or_else(|| missing(name))?;
            let m = c
                .meshes
                .get_mut(i)
                .and_then(|m| m.as_mut())
                .ok_or_else(|| missing(name))?;
            match field {
                "embed_tet" => b(&mut m.embed_tet[..]),
                _ => b(&mut m.embed_bary[..]),
            }
        }
    })
}

/// `target[i].embed_tet` / `target[i].embed_bary` → (i, field).
fn mesh_section(name: &str) -> Option<(usize, &str)> {
    let rest = name.strip_prefix("target[")?;
    let (i, field) = rest.split_once("].")?;
    let i = i.parse().ok()?;
    matches!(field, "embed_tet" | "embed_bary").then_some((i, field))
}

pub(crate) fn read_cpu(c: &mut CpuSim, name: &str) -> Result<Vec<u8>> {
    Ok(cpu_slice(c, name)?.to_vec())
}

pub(crate) fn write_cpu(c: &mut CpuSim, name: &str, bytes: &[u8]) -> Result<()> {
    let s = cpu_slice(c, name)?;
    if s.len() != bytes.len() {
        return Err(size_mismatch(name, s.len(), bytes.len()));
    }
    s.copy_from_slice(bytes);
    // A mesh target's SDF grid is recomputed for the next stats.
    c.sdf_tag = None;
    Ok(())
}

fn size_mismatch(name: &str, want: usize, got: usize) -> WispError {
    WispError::invalid(
        "checkpoint section",
        format!("{name}: {got} bytes"),
        &format!("{want} bytes, this simulation's size"),
    )
}

/// A section's device storage: one buffer, or a marker-sized buffer cut in pieces.
enum Device<'a> {
    One(&'a wgpu::Buffer),
    Split(&'a SplitBuffer),
}

/// The split buffers of a simulation's state, by section name.
fn split_buffer<'a>(g: &'a GpuSim, name: &str) -> Result<Option<&'a SplitBuffer>> {
    Ok(match name {
        "markers.pos" => Some(&g.core.marker_pos),
        "markers.prev_vel" => Some(&g.core.marker_vel),
        "markers.color" => Some(g.core.marker_color.as_ref().ok_or_else(|| missing(name))?),
        "render.shade" => Some(&g.render.as_ref().ok_or_else(|| missing(name))?.occlusion.shade),
        _ => None,
    })
}

/// The device storage holding section `name`, checked to hold `len` bytes.
fn gpu_buffer<'a>(g: &'a GpuSim, name: &str, len: u64) -> Result<Device<'a>> {
    if let Some(b) = split_buffer(g, name)? {
        if b.bytes() < len {
            return Err(size_mismatch(name, b.bytes() as usize, len as usize));
        }
        return Ok(Device::Split(b));
    }
    let c = &g.core;
    let b = match name {
        "controls.pos" => &c.control_pos,
        "controls.vel" => &c.control_vel,
        "controls.assignment" => &c.assignment,
        "targets.local" => &c.target_local,
        "targets.world" => &c.target_world,
        "counters" => &c.counters,
        "grid.velocity" => &c.velocity,
        "grid.marker_density" => &g.markers.blurred,
        "grid.control_density" => &g.controls.blurred,
        "target.sdf" => &c.sdf,
        "grid.combined" => &c.advect_velocity,
        "vortex.pos" | "vortex.omega" | "vortex.prev_vel" | "grid.turbulent_energy" => {
            let v = g.vortex.as_ref().ok_or_else(|| missing(name))?;
            match name {
                "vortex.pos" => &v.pos,
                "vortex.omega" => &v.omega,
                "vortex.prev_vel" => &v.prev,
                _ => &v.energy,
            }
        }
        _ => {
            let (i, field) = mesh_section(name).ok_or_else(|| missing(name))?;
            let m = g.meshes.get(i).and_then(|m| m.as_ref()).ok_or_else(|| missing(name))?;
            let (tet, bary) = m.embedding().ok_or_else(|| missing(name))?;
            if field == "embed_tet" {
                tet
            } else {
                bary
            }
        }
    };
    if b.size() < len {
        return Err(size_mismatch(name, b.size() as usize, len as usize));
    }
    Ok(Device::One(b))
}

pub(crate) fn read_gpu(g: &GpuSim, s: &Section) -> Result<Vec<u8>> {
    match gpu_buffer(g, &s.name, s.bytes)? {
        Device::One(b) => twin::read(&g.ctx, b, s.bytes as usize),
        Device::Split(b) => match b.elem() {
            16 => Ok(bytemuck::cast_slice(&b.read::<[u32; 4]>(&g.ctx, 0, s.bytes / 16)?).to_vec()),
            _ => Ok(bytemuck::cast_slice(&b.read::<u32>(&g.ctx, 0, s.bytes / 4)?).to_vec()),
        },
    }
}

pub(crate) fn write_gpu(g: &mut GpuSim, s: &Section, bytes: &[u8]) -> Result<()> {
    if bytes.len() as u64 != s.bytes {
        return Err(size_mismatch(&s.name, s.bytes as usize, bytes.len()));
    }
    match gpu_buffer(g, &s.name, s.bytes)? {
        Device::One(b) => twin::write(&g.ctx, b, bytes),
        Device::Split(b) => match b.elem() {
            16 => b.write(&g.ctx, 0, &bytemuck::pod_collect_to_vec::<u8, [u32; 4]>(bytes)),
            _ => b.write(&g.ctx, 0, &bytemuck::pod_collect_to_vec::<u8, u32>(bytes)),
        },
    }
    g.forget_sdf();
    Ok(())
}
