//! wisp's smoke inside an app's own 3-D scene. The app makes its own device,
//! colour target (4× MSAA, resolved; `Rgba8UnormSrgb`, as a PNG is sRGB, or
//! with `--linear` `Rgba8Unorm`, its bytes written as they are) and depth buffer, draws a lit opaque
//! teapot with its own pipeline, then wisp's smoke around it with
//! [`wisp::SmokeRenderer`] into the same pass, depth-tested against the
//! teapot, from its own orbiting camera, and writes one PNG per frame.
//!
//! ```sh
//! cargo run --example scene -- OUT_DIR            # OUT_DIR/00000.png …
//! cargo run --example scene -- OUT_DIR --frames 120 --linear
//! ```
//!
//! `tests/scene_example.rs` runs this file's [`render`] headless and checks
//! the occlusion both ways and the sRGB target against the linear one.

use glam::{Mat4, UVec2, Vec3, Vec4};
use std::path::{Path, PathBuf};
use wisp::renderer::SmokeCamera;
use wisp::{GpuContext, Simulation, SmokeRenderer, SmokeTarget};

/// What to render.
#[derive(Clone, Debug)]
pub struct Options {
    pub frames: u32,
    pub width: u32,
    pub height: u32,
    /// Colour formats to draw every frame into (one renderer and one mesh
    /// pipeline each).
    pub formats: Vec<wgpu::TextureFormat>,
    pub samples: u32,
    /// Markers in the smoke.
    pub markers: u64,
    /// Also draw the teapot alone and the smoke alone (tests).
    pub layers: bool,
    /// The smoke's balls (centre, radius), each with `markers / len` markers;
    /// empty: one ball around the teapot.
    pub balls: Vec<([f32; 3], f32)>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            frames: 48,
            width: 640,
            height: 480,
            formats: vec![wgpu::TextureFormat::Rgba8UnormSrgb],
            samples: 4,
            markers: 100_000,
            layers: false,
            balls: Vec::new(),
        }
    }
}

/// One frame's pictures (RGBA8 rows, top first, as the targets store them).
#[derive(Clone)]
pub struct Frame {
    pub index: u32,
    /// Per format of [`Options::formats`]: teapot and smoke.
    pub images: Vec<Vec<u8>>,
    /// With [`Options::layers`], in the first format: the teapot alone, and
    /// the smoke alone (no teapot, nothing hiding it).
    pub mesh_only: Option<Vec<u8>>,
    pub smoke_only: Option<Vec<u8>>,
    pub view: Mat4,
    pub proj: Mat4,
    /// With [`Options::layers`]: the markers (read back).
    pub markers: Vec<Vec4>,
}

/// The teapot's triangles in world space (what the test ray-casts).
pub type Triangles = Vec<[Vec3; 3]>;

pub const BACKGROUND: [f64; 3] = [0.04, 0.05, 0.07];
const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The teapot: flat-shaded (Lambert and a little ambient) in its own colour.
const MESH_SHADER: &str = r#"
struct View { view_proj: mat4x4<f32>, light: vec4<f32>, color: vec4<f32> }
@group(0) @binding(0) var<uniform> u: View;
struct Out { @builtin(position) pos: vec4<f32>, @location(0) @interpolate(flat) rgb: vec3<f32> }
@vertex
fn vs_main(@location(0) p: vec3<f32>, @location(1) n: vec3<f32>) -> Out {
    var o: Out;
    o.pos = u.view_proj * vec4<f32>(p, 1.0);
    let lit = 0.25 + 0.75 * abs(dot(normalize(n), -u.light.xyz));
    o.rgb = u.color.rgb * lit;
    return o;
}
@fragment
fn fs_main(i: Out) -> @location(0) vec4<f32> { return vec4<f32>(i.rgb, 1.0); }
"#;

#[allow(dead_code)]
fn main() {
    let mut args = std::env::args().skip(1);
    let mut out: Option<PathBuf> = None;
    let mut o = Options::default();
    while let Some(a) = args.next() {
        let mut num = |what: &str| -> u64 {
            match args.next().and_then(|v| v.parse().ok()) {
                Some(v) => v,
                None => {
                    eprintln!("scene: {what} takes a number");
                    std::process::exit(2)
                }
            }
        };
        match a.as_str() {
            "--frames" => o.frames = num("--frames") as u32,
            "--markers" => o.markers = num("--markers"),
            "--linear" => o.formats = vec![wgpu::TextureFormat::Rgba8Unorm],
            _ if out.is_none() && !a.starts_with("--") => out = Some(PathBuf::from(a)),
            _ => {
                eprintln!("usage: scene OUT_DIR [--frames N] [--markers N] [--linear]");
                std::process::exit(2)
            }
        }
    }
    let Some(out) = out else {
        eprintln!("usage: scene OUT_DIR [--frames N] [--markers N] [--linear]");
        std::process::exit(2)
    };
    let result = std::fs::create_dir_all(&out).map_err(|e| e.into()).and_then(|()| {
        pollster::block_on(render(&o, |f| {
            let path = out.join(format!("{:05}.png", f.index));
            write_png(&path, o.width, o.height, &f.images[0])
        }))
    });
    match result {
        Ok(_) => println!("scene: {} frames in {}", o.frames, out.display()),
        Err(e) => {
            eprintln!("scene: {e}");
            std::process::exit(1)
        }
    }
}

type Error = Box<dyn std::error::Error>;

/// The camera at frame `f`: a slow orbit around the teapot, a little above it.
pub fn camera(f: u32, o: &Options) -> (Mat4, Mat4) {
    let a = 0.6 + f as f32 * 0.02;
    let eye = Vec3::new(2.4 * a.sin(), 0.55, 2.4 * a.cos());
    let view = Mat4::look_at_rh(eye, Vec3::new(0.0, -0.05, 0.0), Vec3::Y);
    let proj = Mat4::perspective_rh(40f32.to_radians(), o.width as f32 / o.height as f32, 0.05, 50.0);
    (view, proj)
}

/// The smoke: the shipped torus scene's look and target (a ring around the
/// teapot, tilted 15°), emitted as balls on the ring (or `o.balls`).
fn smoke_scene(o: &Options) -> Result<wisp::scene::Scene, Error> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/torus.toml");
    let mut scene = wisp::scene::Scene::load(&path)?;
    // By default eight balls on the target ring itself, so the smoke is a ring
    // around the teapot from the first frame: in front of it below, behind it above.
    let ring = |k: u32| {
        let a = k as f32 * std::f32::consts::TAU / 8.0;
        let p = glam::Quat::from_rotation_x(15f32.to_radians()) * Vec3::new(0.5 * a.cos(), 0.0, 0.5 * a.sin());
        (p.to_array(), 0.15)
    };
    let balls = match o.balls.is_empty() {
        true => (0..8).map(ring).collect(),
        false => o.balls.clone(),
    };
    let one = scene.emitters[0].clone();
    scene.emitters = balls
        .iter()
        .map(|&(center, radius)| wisp::scene::Emitter {
            center: Some(center),
            radius: Some(radius),
            markers: o.markers / balls.len() as u64,
            ..one.clone()
        })
        .collect();
    let k = &mut scene.targets[0].keyframes[0];
    (k.position, k.rotation) = ([0.0; 3], [15.0, 0.0, 0.0]);
    if let Some(r) = &mut scene.render {
        (r.particle_size, r.opacity) = (0.012, 0.2);
    }
    scene.recheck()?;
    Ok(scene)
}

/// The teapot's triangles, centred on the origin and 0.6 across.
pub fn teapot() -> Result<Triangles, Error> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/meshes/teapot.obj");
    let (models, _) = tobj::load_obj(&path, &tobj::GPU_LOAD_OPTIONS)?;
    let mut tris = Vec::new();
    for m in &models {
        let p = &m.mesh.positions;
        let v = |i: u32| Vec3::new(p[3 * i as usize], p[3 * i as usize + 1], p[3 * i as usize + 2]);
        for t in m.mesh.indices.chunks_exact(3) {
            tris.push([v(t[0]), v(t[1]), v(t[2])]);
        }
    }
    let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    for v in tris.iter().flatten() {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    let (c, s) = ((lo + hi) * 0.5, 0.6 / (hi - lo).max_element());
    for v in tris.iter_mut().flatten() {
        *v = (*v - c) * s;
    }
    Ok(tris)
}

/// One colour format's targets and pipelines.
struct Output {
    msaa: wgpu::TextureView,
    resolve: wgpu::Texture,
    mesh: wgpu::RenderPipeline,
    mesh_bind: wgpu::BindGroup,
    uniform: wgpu::Buffer,
    smoke: SmokeRenderer,
}

/// Run the smoke for `o.frames` frames around the teapot, calling `frame` with
/// each frame's pictures.
pub async fn render(o: &Options, mut frame: impl FnMut(&Frame) -> Result<(), Error>) -> Result<Triangles, Error> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = match instance.request_adapter(&wgpu::RequestAdapterOptions::default()).await {
        Ok(a) => a,
        Err(_) => wisp::gpu::choose_adapter(&instance).await?,
    };
    let (device, queue) = adapter.request_device(&wgpu::DeviceDescriptor::default()).await?;
    let ctx = GpuContext::from_device(device.clone(), queue.clone());

    let mut scene = smoke_scene(o)?;
    // The app draws: the simulation runs no render stages of its own, and the
    // look (colour, light, shadows) goes to the renderer.
    let look = scene.render.take().ok_or("the torus scene has a [render] table")?;
    let mut sim = Simulation::gpu(&scene, &ctx)?;

    let tris = teapot()?;
    let mut verts: Vec<f32> = Vec::with_capacity(tris.len() * 18);
    for t in &tris {
        let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
        for v in t {
            verts.extend_from_slice(&[v.x, v.y, v.z, n.x, n.y, n.z]);
        }
    }
    let vbuf = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("scene.teapot"),
        size: (verts.len() * 4) as u64,
        usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    queue.write_buffer(&vbuf, 0, bytemuck::cast_slice(&verts));

    let size = wgpu::Extent3d {
        width: o.width,
        height: o.height,
        depth_or_array_layers: 1,
    };
    let texture = |label, format, samples, usage| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size,
            mip_level_count: 1,
            sample_count: samples,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
    };
    let attach = wgpu::TextureUsages::RENDER_ATTACHMENT;
    let depth = texture("scene.depth", DEPTH, o.samples, attach).create_view(&Default::default());
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("scene.mesh"),
        source: wgpu::ShaderSource::Wgsl(MESH_SHADER.into()),
    });
    let mut outputs = Vec::new();
    for &format in &o.formats {
        let mesh = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("scene.mesh"),
            layout: None,
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: 24,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3],
                })],
            },
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(format.into())],
            }),
            // The teapot is open (no bottom): both faces drawn.
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: wgpu::MultisampleState {
                count: o.samples,
                ..Default::default()
            },
            multiview_mask: None,
            cache: None,
        });
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("scene.view"),
            size: 96,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mesh_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("scene.view"),
            layout: &mesh.get_bind_group_layout(0),
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            }],
        });
        let mut smoke = SmokeRenderer::new(&ctx, SmokeTarget::new(format, Some(DEPTH)).with_samples(o.samples))?;
        smoke.set_look(&sim, &look)?;
        outputs.push(Output {
            msaa: texture("scene.msaa", format, o.samples, attach).create_view(&Default::default()),
            resolve: texture("scene.color", format, 1, attach | wgpu::TextureUsages::COPY_SRC),
            mesh,
            mesh_bind,
            uniform,
            smoke,
        });
    }

    for f in 0..o.frames {
        let (view, proj) = camera(f, o);
        let cam = SmokeCamera::new(view, proj, UVec2::new(o.width, o.height));
        let mut enc = device.create_command_encoder(&Default::default());
        sim.record_step(&mut enc)?;
        let mut images = Vec::new();
        let (mut mesh_only, mut smoke_only) = (None, None);
        for (k, out) in outputs.iter_mut().enumerate() {
            let light = Vec3::new(-0.6, -0.7, -0.4).normalize();
            let teapot_rgb = [0.85f32, 0.42, 0.22];
            let mut u: Vec<f32> = (proj * view).to_cols_array().to_vec();
            u.extend_from_slice(&[light.x, light.y, light.z, 0.0]);
            u.extend_from_slice(&[teapot_rgb[0], teapot_rgb[1], teapot_rgb[2], 1.0]);
            queue.write_buffer(&out.uniform, 0, bytemuck::cast_slice(&u));
            out.smoke.prepare(&sim, &mut enc, &cam)?;
            let layers: &[(bool, bool)] = match (o.layers && k == 0, true) {
                (true, _) => &[(true, true), (true, false), (false, true)],
                _ => &[(true, true)],
            };
            for &(mesh, smoke) in layers {
                {
                    let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                        label: Some("scene.pass"),
                        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                            view: &out.msaa,
                            depth_slice: None,
                            resolve_target: Some(&out.resolve.create_view(&Default::default())),
                            ops: wgpu::Operations {
                                load: wgpu::LoadOp::Clear(background()),
                                store: wgpu::StoreOp::Discard,
                            },
                        })],
                        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                            view: &depth,
                            depth_ops: Some(wgpu::Operations {
                                load: wgpu::LoadOp::Clear(1.0),
                                store: wgpu::StoreOp::Discard,
                            }),
                            stencil_ops: None,
                        }),
                        timestamp_writes: None,
                        occlusion_query_set: None,
                        multiview_mask: None,
                    });
                    if mesh {
                        pass.set_pipeline(&out.mesh);
                        pass.set_bind_group(0, &out.mesh_bind, &[]);
                        pass.set_vertex_buffer(0, vbuf.slice(..));
                        pass.draw(0..(tris.len() * 3) as u32, 0..1);
                    }
                    if smoke {
                        out.smoke.draw(&mut pass);
                    }
                }
                let image = read_rgba(&device, &queue, &mut enc, &out.resolve, o.width, o.height).await?;
                match (mesh, smoke) {
                    (true, true) => images.push(image),
                    (true, false) => mesh_only = Some(image),
                    _ => smoke_only = Some(image),
                }
            }
        }
        queue.submit(Some(enc.finish()));
        if f == 0 && !o.layers {
            let mb = |b: u64| b as f64 / 1048576.0;
            println!(
                "scene: {} markers; the renderer keeps {:.1} MiB for them, {:.1} bytes a marker",
                scene.total_markers(),
                mb(outputs[0].smoke.bytes_for(&sim)),
                outputs[0].smoke.bytes_for(&sim) as f64 / scene.total_markers() as f64
            );
        }
        let markers = match o.layers {
            true => sim.markers()?,
            false => Vec::new(),
        };
        frame(&Frame {
            index: f,
            images,
            mesh_only,
            smoke_only,
            view,
            proj,
            markers,
        })?;
    }
    Ok(tris)
}

/// The clear colour (linear, as every colour here: an sRGB target encodes it).
fn background() -> wgpu::Color {
    let c = BACKGROUND;
    wgpu::Color {
        r: c[0],
        g: c[1],
        b: c[2],
        a: 1.0,
    }
}

/// Copy `tex` out (submitting what `enc` holds so far, then a fresh encoder in
/// its place) and read it back.
async fn read_rgba(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    enc: &mut wgpu::CommandEncoder,
    tex: &wgpu::Texture,
    w: u32,
    h: u32,
) -> Result<Vec<u8>, Error> {
    let row = (w * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("scene.readback"),
        size: (row * h) as u64,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    enc.copy_texture_to_buffer(
        tex.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buf,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(h),
            },
        },
        wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
    );
    let done = std::mem::replace(enc, device.create_command_encoder(&Default::default()));
    queue.submit(Some(done.finish()));
    let (tx, rx) = std::sync::mpsc::channel();
    buf.slice(..).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device.poll(wgpu::PollType::wait_indefinitely())?;
    rx.recv()??;
    let data = buf.slice(..).get_mapped_range()?;
    let mut rgba = Vec::with_capacity((w * h * 4) as usize);
    for y in 0..h as usize {
        rgba.extend_from_slice(&data[y * row as usize..y * row as usize + w as usize * 4]);
    }
    Ok(rgba)
}

#[allow(dead_code)]
pub fn write_png(path: &Path, w: u32, h: u32, rgba: &[u8]) -> Result<(), Error> {
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut png = png::Encoder::new(file, w, h);
    png.set_color(png::ColorType::Rgba);
    png.set_depth(png::BitDepth::Eight);
    png.write_header()?.write_image_data(rgba)?;
    Ok(())
}
