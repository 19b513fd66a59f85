//! Mesh targets on the device: vertex slots, the posed mesh, its tree (refit
//! on the GPU whenever the mesh is posed), the SDF on the grid, and for
//! deforming meshes the tetrahedra and each target sample's embedding.
//! Built only for scenes with a mesh target.

use crate::error::{Result, WispError};
use crate::gpu::{dispatch, whole, GpuContext};
use crate::mesh::bvh::{Bvh, BvhNode, MeshParams, SDF_WORKGROUP};
use crate::mesh::target::TargetMesh;
use crate::prims::{groups, WORKGROUP};
use crate::twin;

/// The mesh kernels, built once per device for scenes with a mesh target.
#[derive(Debug)]
pub struct MeshPipelines {
    pub pose: wgpu::ComputePipeline,
    pub refit: wgpu::ComputePipeline,
    pub sdf: wgpu::ComputePipeline,
    pub embed: wgpu::ComputePipeline,
    pub pose_mesh: wgpu::ComputePipeline,
}

impl MeshPipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let p = |f: &str| ctx.compute_pipeline(f, &[]);
        Ok(MeshPipelines {
            pose: p("mesh_pose.wgsl")?,
            refit: p("mesh_refit.wgsl")?,
            sdf: p("mesh_sdf.wgsl")?,
            embed: p("target_embed.wgsl")?,
            pose_mesh: p("target_pose_mesh.wgsl")?,
        })
    }
}

/// What the mesh kernels bind from the simulation.
pub struct MeshShared<'a> {
    pub sim_uniform: &'a wgpu::Buffer,
    pub frame_uniform: &'a wgpu::Buffer,
    pub sdf: &'a wgpu::Buffer,
    pub target_local: &'a wgpu::Buffer,
    pub target_world: &'a wgpu::Buffer,
    pub n_cells: u32,
    pub n_controls: u32,
    /// The grid's cell size (sets the SDF's distance band).
    pub cell: f32,
}

#[derive(Debug)]
struct Deform {
    embed_bg: wgpu::BindGroup,
    pose_mesh_bg: wgpu::BindGroup,
    pub embed_tet: wgpu::Buffer,
    pub embed_bary: wgpu::Buffer,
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
}

impl MeshGpu {
    pub fn new(ctx: &GpuContext, pipes: &MeshPipelines, mesh: &TargetMesh, sh: &MeshShared<'_>) -> Result<Self> {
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
            band: crate::mesh::bvh::BAND_CELLS * sh.cell,
            ..Default::default()
        };
        let pose_bg = |rest: u32| {
            let u = ctx.uniform("wisp.mesh", &MeshParams { rest, ..base });
            ctx.bind(
                "wisp.mesh_pose",
                &pipes.pose,
                &[whole(&u), whole(sh.frame_uniform), whole(&keys), whole(&posed)],
            )
        };
        let pose_rest_bg = pose_bg(1);
        let pose_anim_bg = pose_bg(0);
        let refit = bvh
            .levels
            .iter()
            .rev()
            .map(|&(first, count)| {
                let u = ctx.uniform("wisp.mesh.level", &MeshParams { first, count, ..base });
                let bg = ctx.bind(
                    "wisp.mesh_refit",
                    &pipes.refit,
                    &[whole(&u), whole(&posed), whole(&tris), whole(&topo), whole(&nodes)],
                );
                (count, bg)
            })
            .collect();
        let mu = ctx.uniform("wisp.mesh", &base);
        let sdf_bg = ctx.bind(
            "wisp.mesh_sdf",
            &pipes.sdf,
            &[
                whole(sh.sim_uniform),
                whole(&mu),
                whole(&posed),
                whole(&tris),
                whole(&topo),
                whole(&nodes),
                whole(sh.sdf),
            ],
        );
        let deform = if mesh.deforming() {
            let t = mesh.tetrahedralize()?;
            let lu = ctx.uniform("wisp.locator", &t.gpu_locator());
            let tets: Vec<[u32; 4]> = t.tets.clone();
            let tb = twin::upload(ctx, "mesh.tets", &tets)?;
            let offsets = twin::upload(ctx, "mesh.locator.offsets", &t.locator.offsets)?;
            let items = twin::upload(ctx, "mesh.locator.items", &t.locator.items)?;
            let embed_tet = ctx.storage_buffer("targets.embed_tet", sh.n_controls as u64 * 4)?;
            let embed_bary = ctx.storage_buffer("targets.embed_bary", sh.n_controls as u64 * 16)?;
            let embed_bg = ctx.bind(
                "wisp.target_embed",
                &pipes.embed,
                &[
                    whole(sh.sim_uniform),
                    whole(&lu),
                    whole(&keys),
                    whole(&tb),
                    whole(&offsets),
                    whole(&items),
                    whole(sh.target_local),
                    whole(&embed_tet),
                    whole(&embed_bary),
                ],
            );
            let pose_mesh_bg = ctx.bind(
                "wisp.target_pose_mesh",
                &pipes.pose_mesh,
                &[
                    whole(sh.sim_uniform),
                    whole(&tb),
                    whole(&embed_tet),
                    whole(&embed_bary),
                    whole(&posed),
                    whole(sh.target_world),
                ],
            );
            Some(Deform {
                embed_bg,
                pose_mesh_bg,
                embed_tet,
                embed_bary,
            })
        } else {
            None
        };
        Ok(MeshGpu {
            n_verts,
            n_cells: sh.n_cells,
            n_controls: sh.n_controls,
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

    fn record_pose_vertices(&self, pipes: &MeshPipelines, enc: &mut wgpu::CommandEncoder, rest: bool) {
        let bg = if rest { &self.pose_rest_bg } else { &self.pose_anim_bg };
        dispatch(
            enc,
            "wisp.mesh_pose",
            &pipes.pose,
            bg,
            groups(self.n_verts as usize, WORKGROUP),
            None,
        );
    }

    /// Pose the vertices (rest shape or this frame's keyframe blend), refit
    /// the tree level by level, and write the SDF grid.
    pub fn record_sdf(&self, pipes: &MeshPipelines, enc: &mut wgpu::CommandEncoder, rest: bool) {
        self.record_pose_vertices(pipes, enc, rest);
        for (count, bg) in &self.refit {
            dispatch(
                enc,
                "wisp.mesh_refit",
                &pipes.refit,
                bg,
                groups(*count as usize, WORKGROUP),
                None,
            );
        }
        dispatch(
            enc,
            "wisp.mesh_sdf",
            &pipes.sdf,
            &self.sdf_bg,
            groups(self.n_cells as usize, SDF_WORKGROUP),
            None,
        );
    }

    /// Deforming meshes: each new sample's tetrahedron and barycentric coordinates.
    pub fn record_embed(&self, pipes: &MeshPipelines, enc: &mut wgpu::CommandEncoder) {
        if let Some(d) = &self.deform {
            dispatch(
                enc,
                "wisp.target_embed",
                &pipes.embed,
                &d.embed_bg,
                groups(self.n_controls as usize, WORKGROUP),
                None,
            );
        }
    }

    /// Deforming meshes: this frame's vertices, then the samples from them.
    pub fn record_pose(&self, pipes: &MeshPipelines, enc: &mut wgpu::CommandEncoder) {
        if let Some(d) = &self.deform {
            self.record_pose_vertices(pipes, enc, false);
            dispatch(
                enc,
                "wisp.target_pose_mesh",
                &pipes.pose_mesh,
                &d.pose_mesh_bg,
                groups(self.n_controls as usize, WORKGROUP),
                None,
            );
        }
    }

    /// Embedding buffers (tet index, barycentric), for tests.
    pub fn embedding(&self) -> Option<(&wgpu::Buffer, &wgpu::Buffer)> {
        self.deform.as_ref().map(|d| (&d.embed_tet, &d.embed_bary))
    }
}
