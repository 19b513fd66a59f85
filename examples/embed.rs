//! A small wgpu application that embeds wisp: it makes its own instance,
//! adapter, device and queue (headless, drawing into an offscreen texture),
//! builds two simulations of different scenes on that one device, records
//! several frames of each into its own command encoder, then draws both marker
//! buffers with its own render pipeline (wisp's buffers bound directly, not
//! wisp's compositor), submits once, and writes a PNG.
//!
//! ```sh
//! cargo run --example embed -- out.png
//! ```

use std::path::{Path, PathBuf};
use wisp::sim::Simulation;
use wisp::GpuContext;

const W: u32 = 960;
const H: u32 = 480;
const FRAMES: u32 = 12;

/// Points: one instance per marker, a 2-pixel quad each, coloured per simulation.
const SHADER: &str = r#"
struct View {
    view_proj: mat4x4<f32>,
    color: vec4<f32>,
    // Clip-space x offset of this half of the image, and the quad half-size in clip units.
    offset_size: vec4<f32>,
}
@group(0) @binding(0) var<uniform> view: View;
@group(0) @binding(1) var<storage, read> positions: array<vec4<f32>>;

struct Out {
    @builtin(position) pos: vec4<f32>,
    @location(0) color: vec4<f32>,
}

@vertex
fn vs_main(@builtin(vertex_index) v: u32, @builtin(instance_index) i: u32) -> Out {
    let p = positions[i];
    var o: Out;
    o.color = view.color;
    // wisp keeps not-yet-emitted markers as NaN: put them outside the clip volume.
    if (!(p.x == p.x) || !(p.y == p.y) || !(p.z == p.z)) {
        o.pos = vec4<f32>(2.0, 2.0, 2.0, 1.0);
        return o;
    }
    let corner = vec2<f32>(f32(v & 1u), f32((v >> 1u) & 1u)) * 2.0 - 1.0;
    var c = view.view_proj * vec4<f32>(p.xyz, 1.0);
    c.x = c.x * 0.5 + view.offset_size.x * c.w;
    c = vec4<f32>(c.xy + corner * view.offset_size.y * c.w, c.zw);
    o.pos = c;
    return o;
}

@fragment
fn fs_main(i: Out) -> @location(0) vec4<f32> {
    return i.color;
}
"#;

fn main() {
    let out = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("embed.png"));
    if let Err(e) = pollster::block_on(run(&out)) {
        eprintln!("embed: {e}");
        std::process::exit(1);
    }
}

async fn run(out: &Path) -> Result<(), Box<dyn std::error::Error>> {
    // The application's own device: wisp never sees the instance or adapter.
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = match instance.request_adapter(&wgpu::RequestAdapterOptions::default()).await {
        Ok(a) => a,
        Err(_) => wisp::gpu::choose_adapter(&instance).await?,
    };
    let (device, queue) = adapter.request_device(&wgpu::DeviceDescriptor::default()).await?;
    println!("embed: adapter {}", adapter.get_info().name);
    let ctx = GpuContext::from_device(device.clone(), queue.clone());

    // Two scenes on one device; the app draws, so wisp's render stages are left out.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut sims = Vec::new();
    for name in ["sphere.toml", "torus.toml"] {
        let mut scene = wisp::scene::Scene::load(&root.join(name))?;
        scene.render = None;
        let before = ctx.pipelines_built();
        sims.push(Simulation::gpu(&scene, &ctx)?);
        println!(
            "embed: {name}: {} pipelines compiled for it ({} markers)",
            ctx.pipelines_built() - before,
            scene.total_markers()
        );
    }

    let target = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("embed.target"),
        size: wgpu::Extent3d {
            width: W,
            height: H,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8Unorm,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let target_view = target.create_view(&Default::default());
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("embed.points"),
        source: wgpu::ShaderSource::Wgsl(SHADER.into()),
    });
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("embed.points"),
        layout: None,
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs_main"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: wgpu::TextureFormat::Rgba8Unorm,
                blend: Some(wgpu::BlendState {
                    color: wgpu::BlendComponent {
                        src_factor: wgpu::BlendFactor::SrcAlpha,
                        dst_factor: wgpu::BlendFactor::One,
                        operation: wgpu::BlendOperation::Add,
                    },
                    alpha: wgpu::BlendComponent::OVER,
                }),
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleStrip,
            ..Default::default()
        },
        depth_stencil: None,
        multisample: wgpu::MultisampleState::default(),
        multiview_mask: None,
        cache: None,
    });

    // Every frame of both simulations and the drawing: one encoder, one submit.
    let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("embed.frame"),
    });
    for _ in 0..FRAMES {
        for sim in &mut sims {
            sim.record_step(&mut enc)?;
        }
    }
    let colors = [[1.0, 0.55, 0.2, 0.06], [0.3, 0.7, 1.0, 0.06]];
    let mut draws = Vec::new();
    for (k, sim) in sims.iter().enumerate() {
        let v = sim.view().ok_or("a GPU simulation has a view")?;
        let g = v.grid;
        let centre = g.origin + (g.max_corner() - g.origin) * 0.5;
        let eye = centre + glam::Vec3::new(0.0, 0.8, 3.2);
        let vp = glam::Mat4::perspective_rh(0.75, 1.0, 0.05, 50.0) * glam::Mat4::look_at_rh(eye, centre, glam::Vec3::Y);
        let mut u = vp.to_cols_array().to_vec();
        u.extend(colors[k]);
        u.extend([if k == 0 { -0.5 } else { 0.5 }, 2.0 / H as f32, 0.0, 0.0]);
        let ubuf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("embed.view"),
            size: (u.len() * 4) as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        queue.write_buffer(&ubuf, 0, bytemuck::cast_slice(&u));
        // The markers come in pieces of at most one storage binding (one piece
        // unless they outgrow it): one bind group and one draw per piece.
        for piece in v.markers.positions.pieces() {
            let bg = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("embed.points"),
                layout: &pipeline.get_bind_group_layout(0),
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: ubuf.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Buffer(v.markers.positions.piece_binding(piece.index)),
                    },
                ],
            });
            let live = (v.markers.live as u64).saturating_sub(piece.first).min(piece.len) as u32;
            draws.push((bg, live));
        }
        println!(
            "embed: simulation {k}: {} frames recorded, {} live markers of {} (stride {} B, {} piece(s))",
            v.frames,
            v.markers.live,
            v.markers.capacity,
            v.markers.stride,
            v.markers.positions.n_pieces()
        );
    }
    {
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("embed.draw"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &target_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: 0.04,
                        g: 0.04,
                        b: 0.06,
                        a: 1.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&pipeline);
        for (bg, live) in &draws {
            pass.set_bind_group(0, bg, &[]);
            pass.draw(0..4, 0..*live);
        }
    }
    let row = (W * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("embed.readback"),
        size: (row * H) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    enc.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture: &target,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &readback,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(H),
            },
        },
        wgpu::Extent3d {
            width: W,
            height: H,
            depth_or_array_layers: 1,
        },
    );
    queue.submit([enc.finish()]);
    let (tx, rx) = std::sync::mpsc::channel();
    readback.map_async(wgpu::MapMode::Read, .., move |r| {
        let _ = tx.send(r);
    });
    device.poll(wgpu::PollType::wait_indefinitely())?;
    rx.recv()??;
    let data = readback.get_mapped_range(..)?;
    let mut rgba = Vec::with_capacity((W * H * 4) as usize);
    for y in 0..H as usize {
        rgba.extend_from_slice(&data[y * row as usize..y * row as usize + W as usize * 4]);
    }
    drop(data);
    readback.unmap();
    let image = wisp::image::Image {
        width: W,
        height: H,
        rgba,
    };
    let lit = image.rgba.chunks(4).filter(|p| p[0] > 40 || p[2] > 40).count();
    std::fs::write(out, image.png()?)?;
    println!("embed: wrote {} ({W}x{H}, {lit} lit pixels)", out.display());
    if lit == 0 {
        return Err("the image is blank".into());
    }
    Ok(())
}
