//! Mesh targets, used by **target sampling** and **target pose** when the
//! frame's target is a mesh (built only for scenes with a mesh target). The
//! mesh is posed (its rest shape, or a blend of two vertex keyframes, then the
//! rigid pose), its tree refitted level by level, and its signed distance
//! written on the grid (generalized winding number, so open meshes and holes
//! work). A deforming mesh's samples are embedded in the tetrahedra of its rest
//! shape's Delaunay tetrahedralization and re-posed from the posed vertices
//! every frame.
//!
//! Kernels `wgsl/mesh_targets/{mesh_pose,mesh_refit,mesh_sdf,target_embed,target_pose_mesh}.wgsl`;
//! twins [`mesh_pose`], [`mesh_sdf`], [`target_embed`], [`target_pose_mesh`]
//! here and `mesh::bvh::mesh_refit` (the tree's own refit); CPU state
//! [`MeshCpu`]; host [`MeshGpu`].

use crate::error::{Result, WispError};
use crate::gpu::{whole, GpuContext};
use crate::grid::Grid;
use crate::kernel::{kernel, Kernel};
use crate::mesh::bvh::{
    nearest, nearest2, signed, tri_bary, winding, Bvh, BvhNode, MeshParams, BAND_CELLS, SDF_WORKGROUP,
};
use crate::mesh::target::{TargetMesh, Tets};
use crate::mesh::LocatorGpu;
use crate::prims::WORKGROUP;
use crate::sim::core::Core;
use crate::sim::params::{FrameParams, SimParams};
use crate::sim::shared::v3;
use crate::twin;
use glam::{Vec4, Vec4Swizzles};

pub use crate::mesh::bvh::mesh_refit;

/// Which pose an SDF grid of a mesh target was computed for: the target, its
/// frame parameters, and rest (sampling) or animated (statistics) vertices.
/// The stats recompute a mesh target's SDF only when this changes.
pub fn sdf_tag(fp: &FrameParams, rest: bool, deforming: bool) -> Vec<u8> {
    let mut t = crate::gpu::uniform_bytes(&fp.target);
    t.push((rest || !deforming) as u8);
    t
}

// ---- CPU twins ----

/// Twin of `mesh_pose.wgsl`: posed world vertices from the rest shape (slot
/// 0 of `keys`) or the frame's blend of two keyframe slots, then the rigid pose.
pub fn mesh_pose(mp: &MeshParams, frame: &FrameParams, keys: &[Vec4], posed: &mut [Vec4]) {
    let t = &frame.target;
    let n = mp.n_verts as usize;
    let (a, b, s) = (t.shape.y as usize, t.shape.z as usize, t.shape.x);
    for v in 0..n {
        let l = if mp.rest == 1 {
            keys[v].xyz()
        } else {
            keys[a * n + v].xyz().lerp(keys[b * n + v].xyz(), s)
        };
        posed[v] = t.to_world(l).extend(0.0);
    }
}

/// Twin of `mesh_sdf.wgsl`: signed distance at every cell centre (negative
/// inside, where the winding number exceeds ½; magnitude clamped at `mp.band`).
/// Cells in parallel; each is computed exactly as the kernel's thread does.
#[allow(clippy::too_many_arguments)]
pub fn mesh_sdf(
    sim: &SimParams,
    mp: &MeshParams,
    posed: &[Vec4],
    tris: &[[u32; 4]],
    topo: &[[u32; 2]],
    nodes: &[BvhNode],
    sdf: &mut [f32],
) {
    use rayon::prelude::*;
    let g: Grid = sim.grid();
    sdf.par_iter_mut().enumerate().take(g.n_cells()).for_each(|(i, out)| {
        let q = g.cell_centre(g.coord(i));
        let w = winding(q, posed, tris, topo, nodes);
        *out = signed(w, nearest2(q, mp.band * mp.band, posed, tris, topo, nodes));
    });
}

/// Twin of `target_embed.wgsl`: each sample's tetrahedron (best of its
/// locator cell's list: the largest smallest barycentric coordinate, first on
/// ties) and barycentric coordinates, in the rest mesh's local frame.
#[allow(clippy::too_many_arguments)]
pub fn target_embed(
    sim: &SimParams,
    loc: &LocatorGpu,
    rest: &[Vec4],
    tets: &[[u32; 4]],
    offsets: &[u32],
    items: &[u32],
    local_pos: &[Vec4],
    embed_tet: &mut [u32],
    embed_bary: &mut [Vec4],
) {
    for j in 0..sim.n_controls as usize {
        let (t, l) = crate::mesh::tetra::locate_in(
            loc.origin,
            loc.cell,
            loc.dims,
            offsets,
            items,
            tets,
            |k| v3(rest[k as usize]),
            v3(local_pos[j]),
        );
        embed_tet[j] = t;
        embed_bary[j] = Vec4::from_array(l);
    }
}

/// Twin of `target_paint.wgsl`: each sample's painted value (the vertex reds
/// at the nearest point of the mesh as `posed` holds it, the sampling pose),
/// in the w of its local position.
#[allow(clippy::too_many_arguments)]
pub fn target_paint(
    sim: &SimParams,
    frame: &FrameParams,
    posed: &[Vec4],
    tris: &[[u32; 4]],
    topo: &[[u32; 2]],
    nodes: &[BvhNode],
    reds: &[f32],
    local_pos: &mut [Vec4],
) {
    for l in local_pos.iter_mut().take(sim.n_controls as usize) {
        let q = frame.target.to_world(l.xyz());
        let (_, t) = nearest(q, 3.0e38, posed, tris, topo, nodes);
        let mut value = 0.0;
        if t != u32::MAX {
            let t = tris[t as usize];
            let w = tri_bary(q, v3(posed[t[0] as usize]), v3(posed[t[1] as usize]), v3(posed[t[2] as usize]));
            value = w.x * reds[t[0] as usize] + w.y * reds[t[1] as usize] + w.z * reds[t[2] as usize];
        }
        l.w = value;
    }
}

/// Twin of `target_pose_mesh.wgsl`.
pub fn target_pose_mesh(
    sim: &SimParams,
    tets: &[[u32; 4]],
    embed_tet: &[u32],
    embed_bary: &[Vec4],
    posed: &[Vec4],
    world_pos: &mut [Vec4],
) {
    for j in 0..sim.n_controls as usize {
        let t = embed_tet[j];
        if t == u32::MAX {
            world_pos[j] = Vec4::ZERO;
            continue;
        }
        let v = tets[t as usize].map(|k| v3(posed[k as usize]));
        let l = embed_bary[j];
        let p = v[0] * l.x + v[1] * l.y + v[2] * l.z + v[3] * l.w;
        world_pos[j] = p.extend(0.0);
    }
}

/// A mesh target's state on the CPU: vertex slots, posed vertices, the tree
/// and, for deforming meshes, the tetrahedra and each sample's embedding.
#[derive(Debug)]
pub struct MeshCpu {
    pub keys: Vec<Vec4>,
    pub posed: Vec<Vec4>,
    pub bvh: Bvh,
    pub nodes: Vec<BvhNode>,
    pub n_verts: u32,
    pub tets: Option<Tets>,
    pub embed_tet: Vec<u32>,
    pub embed_bary: Vec<Vec4>,
    /// The vertex reds of a `vertex_color` strength map (else none).
    pub reds: Option<Vec<f32>>,
}

impl MeshCpu {
    pub fn new(m: &TargetMesh, n: usize) -> Result<Self> {
        let bvh = Bvh::build(&m.mesh.positions, &m.mesh.triangles);
        let tets = if m.deforming() { Some(m.tetrahedralize()?) } else { None };
        Ok(MeshCpu {
            keys: m.slots(),
            posed: vec![Vec4::ZERO; m.mesh.positions.len()],
            nodes: vec![Default::default(); bvh.topo.len()],
            bvh,
            n_verts: m.mesh.positions.len() as u32,
            embed_tet: if tets.is_some() { vec![u32::MAX; n] } else { Vec::new() },
            embed_bary: if tets.is_some() {
                vec![Vec4::ZERO; n]
            } else {
                Vec::new()
            },
            tets,
            reds: m.reds.clone(),
        })
    }

    pub fn params(&self, rest: bool) -> MeshParams {
        MeshParams {
            n_verts: self.n_verts,
            n_tris: self.bvh.tris.len() as u32,
            n_nodes: self.bvh.topo.len() as u32,
            rest: rest as u32,
            ..Default::default()
        }
    }

    /// mesh_pose, then mesh_refit level by level (deepest first), then mesh_sdf.
    pub fn sdf(&mut self, sim: &SimParams, fp: &FrameParams, rest: bool, sdf: &mut [f32]) {
        let mp = MeshParams {
            band: BAND_CELLS * sim.grid.cell,
            ..self.params(rest)
        };
        mesh_pose(&mp, fp, &self.keys, &mut self.posed);
        crate::mesh::bvh::refit(&self.bvh, &self.posed, &mut self.nodes);
        mesh_sdf(sim, &mp, &self.posed, &self.bvh.tris, &self.bvh.topo, &self.nodes, sdf);
    }

    /// A `vertex_color` map: paint new samples from the posed rest mesh
    /// (after [`MeshCpu::sdf`] with `rest`, which left it and its tree posed).
    pub fn paint(&self, sim: &SimParams, fp: &FrameParams, local: &mut [Vec4]) {
        if let Some(reds) = &self.reds {
            target_paint(sim, fp, &self.posed, &self.bvh.tris, &self.bvh.topo, &self.nodes, reds, local);
        }
    }

    /// Deforming meshes: embed new samples (rest-local positions).
    pub fn embed(&mut self, sim: &SimParams, local: &[Vec4]) {
        if let Some(t) = &self.tets {
            let l = &t.locator;
            target_embed(
                sim,
                &t.gpu_locator(),
                &self.keys,
                &t.tets,
                &l.offsets,
                &l.items,
                local,
                &mut self.embed_tet,
                &mut self.embed_bary,
            );
        }
    }

    /// Deforming meshes: this frame's vertices, then the samples from them.
    pub fn pose_samples(&mut self, sim: &SimParams, fp: &FrameParams, world: &mut [Vec4]) {
        let mp = self.params(false);
        mesh_pose(&mp, fp, &self.keys, &mut self.posed);
        if let Some(t) = &self.tets {
            target_pose_mesh(sim, &t.tets, &self.embed_tet, &self.embed_bary, &self.posed, world);
        }
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/mesh_targets/mesh_pose.wgsl`: one thread per vertex.
    pub struct PoseBinds("mesh_targets/mesh_pose.wgsl", "wisp.mesh_pose", WORKGROUP) {
        mp, frame, keys, posed
    }
}

kernel! {
    /// `wgsl/mesh_targets/mesh_refit.wgsl`: one thread per node of one tree level.
    pub struct RefitBinds("mesh_targets/mesh_refit.wgsl", "wisp.mesh_refit", WORKGROUP) {
        mp, posed, tris, topo, nodes
    }
}

kernel! {
    /// `wgsl/mesh_targets/mesh_sdf.wgsl`: one thread per cell (two tree walks).
    pub struct SdfBinds("mesh_targets/mesh_sdf.wgsl", "wisp.mesh_sdf", SDF_WORKGROUP) {
        sim, mp, posed, tris, topo, nodes, sdf
    }
}

kernel! {
    /// `wgsl/mesh_targets/target_embed.wgsl`: one thread per target sample.
    pub struct EmbedBinds("mesh_targets/target_embed.wgsl", "wisp.target_embed", WORKGROUP) {
        sim, loc, rest, tets, offsets, items, local_pos, embed_tet, embed_bary
    }
}

kernel! {
    /// `wgsl/mesh_targets/target_paint.wgsl`: one thread per target sample.
    pub struct PaintBinds("mesh_targets/target_paint.wgsl", "wisp.target_paint", WORKGROUP) {
        sim, frame, posed, tris, topo, nodes, reds, local_pos
    }
}

kernel! {
    /// `wgsl/mesh_targets/target_pose_mesh.wgsl`: one thread per target sample.
    pub struct PoseMeshBinds("mesh_targets/target_pose_mesh.wgsl", "wisp.target_pose_mesh", WORKGROUP) {
        sim, tets, embed_tet, embed_bary, posed, world_pos
    }
}

pub const KERNELS: &[Kernel] = &[
    PoseBinds::KERNEL,
    RefitBinds::KERNEL,
    SdfBinds::KERNEL,
    EmbedBinds::KERNEL,
    PoseMeshBinds::KERNEL,
    PaintBinds::KERNEL,
];

/// The paint kernel, built only for a mesh target with a `vertex_color` map.
#[derive(Debug)]
pub struct PaintPipeline(pub wgpu::ComputePipeline);

impl PaintPipeline {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(PaintPipeline(PaintBinds::KERNEL.pipeline(ctx)?))
    }
}

/// The mesh kernels, built once per device for scenes with a mesh target.
#[derive(Debug)]
pub struct Pipelines {
    pub pose: wgpu::ComputePipeline,
    pub refit: wgpu::ComputePipeline,
    pub sdf: wgpu::ComputePipeline,
    pub embed: wgpu::ComputePipeline,
    pub pose_mesh: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            pose: PoseBinds::KERNEL.pipeline(ctx)?,
            refit: RefitBinds::KERNEL.pipeline(ctx)?,
            sdf: SdfBinds::KERNEL.pipeline(ctx)?,
            embed: EmbedBinds::KERNEL.pipeline(ctx)?,
            pose_mesh: PoseMeshBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// What the mesh kernels bind from the simulation (or a bench's own buffers).
#[derive(Clone, Copy, Debug)]
pub struct MeshInputs<'a> {
    pub sim_uniform: &'a wgpu::Buffer,
    pub frame_uniform: &'a wgpu::Buffer,
    /// The SDF grid mesh_sdf writes.
    pub sdf: &'a wgpu::Buffer,
    pub target_local: &'a wgpu::Buffer,
    pub target_world: &'a wgpu::Buffer,
    pub n_cells: u32,
    pub n_controls: u32,
    /// The grid's cell size (sets the SDF's distance band).
    pub cell: f32,
}

impl<'a> MeshInputs<'a> {
    pub fn of(core: &'a Core) -> Self {
        MeshInputs {
            sim_uniform: &core.sim_u,
            frame_uniform: &core.frame_u,
            sdf: &core.sdf,
            target_local: &core.target_local,
            target_world: &core.target_world,
            n_cells: core.sim.grid.n_cells,
            n_controls: core.sim.n_controls,
            cell: core.sim.grid.cell,
        }
    }
}

#[derive(Debug)]
struct Deform {
    embed_bg: wgpu::BindGroup,
    pose_mesh_bg: wgpu::BindGroup,
    embed_tet: wgpu::Buffer,
    embed_bary: wgpu::Buffer,
}

/// One mesh target's buffers and bind groups.
#[derive(Debug)]
pub struct MeshGpu {
    n_verts: u32,
    n_cells: u32,
    n_controls: u32,
    pub posed: wgpu::Buffer,
    pub nodes: wgpu::Buffer,
    pose_rest_bg: wgpu::BindGroup,
    pose_anim_bg: wgpu::BindGroup,
    /// (nodes, bind group) per tree level, deepest first.
    refit: Vec<(u32, wgpu::BindGroup)>,
    sdf_bg: wgpu::BindGroup,
    deform: Option<Deform>,
    /// A `vertex_color` map's paint kernel and bind group.
    paint: Option<(std::sync::Arc<PaintPipeline>, wgpu::BindGroup)>,
}

impl MeshGpu {
    pub fn new(ctx: &GpuContext, pipes: &Pipelines, mesh: &TargetMesh, sh: &MeshInputs<'_>) -> Result<Self> {
        let bvh = Bvh::build(&mesh.mesh.positions, &mesh.mesh.triangles);
        let slots = mesh.slots();
        let limit = ctx.limits().max_storage_buffer_binding_size;
        let need = slots.len() as u64 * 16;
        if need > limit {
            return Err(WispError::TooLarge {
                what: format!(
                    "the vertex keyframes of {} ({} vertices x {} slots)",
                    mesh.mesh.path.display(),
                    mesh.mesh.positions.len(),
                    mesh.keyframes.len() + 1
                ),
                needed: need,
                limit,
            });
        }
        let n_verts = mesh.mesh.positions.len() as u32;
        let keys = twin::upload(ctx, "mesh.keys", &slots)?;
        let posed = ctx.storage_buffer("mesh.posed", n_verts as u64 * 16)?;
        let tris = twin::upload(ctx, "mesh.tris", &bvh.tris)?;
        let topo = twin::upload(ctx, "mesh.topo", &bvh.topo)?;
        let nodes = ctx.storage_buffer("mesh.nodes", (bvh.topo.len() * std::mem::size_of::<BvhNode>()) as u64)?;
        let base = MeshParams {
            n_verts,
            n_tris: bvh.tris.len() as u32,
            n_nodes: bvh.topo.len() as u32,
            band: BAND_CELLS * sh.cell,
            ..Default::default()
        };
        let pose_bg = |rest: u32| {
            let u = ctx.uniform("wisp.mesh", &MeshParams { rest, ..base });
            PoseBinds {
                mp: whole(&u),
                frame: whole(sh.frame_uniform),
                keys: whole(&keys),
                posed: whole(&posed),
            }
            .bind(ctx, &pipes.pose)
        };
        let pose_rest_bg = pose_bg(1);
        let pose_anim_bg = pose_bg(0);
        let refit = bvh
            .levels
            .iter()
            .rev()
            .map(|&(first, count)| {
                let u = ctx.uniform("wisp.mesh.level", &MeshParams { first, count, ..base });
                let bg = RefitBinds {
                    mp: whole(&u),
                    posed: whole(&posed),
                    tris: whole(&tris),
                    topo: whole(&topo),
                    nodes: whole(&nodes),
                }
                .bind(ctx, &pipes.refit);
                (count, bg)
            })
            .collect();
        let mu = ctx.uniform("wisp.mesh", &base);
        let sdf_bg = SdfBinds {
            sim: whole(sh.sim_uniform),
            mp: whole(&mu),
            posed: whole(&posed),
            tris: whole(&tris),
            topo: whole(&topo),
            nodes: whole(&nodes),
            sdf: whole(sh.sdf),
        }
        .bind(ctx, &pipes.sdf);
        let n_controls = sh.n_controls;
        let deform = if mesh.deforming() {
            let t = mesh.tetrahedralize()?;
            let lu = ctx.uniform("wisp.locator", &t.gpu_locator());
            let tb = twin::upload(ctx, "mesh.tets", &t.tets)?;
            let offsets = twin::upload(ctx, "mesh.locator.offsets", &t.locator.offsets)?;
            let items = twin::upload(ctx, "mesh.locator.items", &t.locator.items)?;
            let embed_tet = ctx.storage_buffer("targets.embed_tet", n_controls as u64 * 4)?;
            let embed_bary = ctx.storage_buffer("targets.embed_bary", n_controls as u64 * 16)?;
            let embed_bg = EmbedBinds {
                sim: whole(sh.sim_uniform),
                loc: whole(&lu),
                rest: whole(&keys),
                tets: whole(&tb),
                offsets: whole(&offsets),
                items: whole(&items),
                local_pos: whole(sh.target_local),
                embed_tet: whole(&embed_tet),
                embed_bary: whole(&embed_bary),
            }
            .bind(ctx, &pipes.embed);
            let pose_mesh_bg = PoseMeshBinds {
                sim: whole(sh.sim_uniform),
                tets: whole(&tb),
                embed_tet: whole(&embed_tet),
                embed_bary: whole(&embed_bary),
                posed: whole(&posed),
                world_pos: whole(sh.target_world),
            }
            .bind(ctx, &pipes.pose_mesh);
            Some(Deform {
                embed_bg,
                pose_mesh_bg,
                embed_tet,
                embed_bary,
            })
        } else {
            None
        };
        let paint = match &mesh.reds {
            Some(reds) => {
                let pipe = ctx.cached(PaintPipeline::new)?;
                let rb = twin::upload(ctx, "mesh.reds", reds)?;
                let bg = PaintBinds {
                    sim: whole(sh.sim_uniform),
                    frame: whole(sh.frame_uniform),
                    posed: whole(&posed),
                    tris: whole(&tris),
                    topo: whole(&topo),
                    nodes: whole(&nodes),
                    reds: whole(&rb),
                    local_pos: whole(sh.target_local),
                }
                .bind(ctx, &pipe.0);
                Some((pipe, bg))
            }
            None => None,
        };
        Ok(MeshGpu {
            paint,
            n_verts,
            n_cells: sh.n_cells,
            n_controls,
            posed,
            nodes,
            pose_rest_bg,
            pose_anim_bg,
            refit,
            sdf_bg,
            deform,
        })
    }

    pub fn deforming(&self) -> bool {
        self.deform.is_some()
    }

    fn record_pose_vertices(&self, pipes: &Pipelines, enc: &mut wgpu::CommandEncoder, rest: bool) {
        let bg = if rest { &self.pose_rest_bg } else { &self.pose_anim_bg };
        PoseBinds::KERNEL.dispatch(enc, &pipes.pose, bg, self.n_verts as usize);
    }

    /// Pose the vertices (rest shape or this frame's keyframe blend), refit
    /// the tree level by level, and write the SDF grid.
    pub fn record_sdf(&self, pipes: &Pipelines, enc: &mut wgpu::CommandEncoder, rest: bool) {
        self.record_pose_vertices(pipes, enc, rest);
        for (count, bg) in &self.refit {
            RefitBinds::KERNEL.dispatch(enc, &pipes.refit, bg, *count as usize);
        }
        SdfBinds::KERNEL.dispatch(enc, &pipes.sdf, &self.sdf_bg, self.n_cells as usize);
    }

    /// A `vertex_color` map: each new sample's painted value (after
    /// [`MeshGpu::record_sdf`] with `rest`, which posed the rest mesh and its tree).
    pub fn record_paint(&self, enc: &mut wgpu::CommandEncoder) {
        if let Some((p, bg)) = &self.paint {
            PaintBinds::KERNEL.dispatch(enc, &p.0, bg, self.n_controls as usize);
        }
    }

    /// Deforming meshes: each new sample's tetrahedron and barycentric coordinates.
    pub fn record_embed(&self, pipes: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        if let Some(d) = &self.deform {
            EmbedBinds::KERNEL.dispatch(enc, &pipes.embed, &d.embed_bg, self.n_controls as usize);
        }
    }

    /// Deforming meshes: this frame's vertices, then the samples from them.
    pub fn record_pose(&self, pipes: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        if let Some(d) = &self.deform {
            self.record_pose_vertices(pipes, enc, false);
            PoseMeshBinds::KERNEL.dispatch(enc, &pipes.pose_mesh, &d.pose_mesh_bg, self.n_controls as usize);
        }
    }

    /// Embedding buffers (tet index, barycentric), for tests.
    pub fn embedding(&self) -> Option<(&wgpu::Buffer, &wgpu::Buffer)> {
        self.deform.as_ref().map(|d| (&d.embed_tet, &d.embed_bary))
    }
}
