//! `wisp view SCENE`: the simulation live in a window, tuned while it runs.
//!
//! A winit window on wgpu's surface; the app makes its own instance, adapter
//! (one that can present to the window), device and queue, and hands them to
//! wisp through the bring-your-own-device path ([`GpuContext::from_device`]),
//! as any wgpu application embedding wisp would. Each frame records one
//! simulation step (compute passes, then wisp's compositor into its own
//! `Rgba8Unorm` texture, at the window's size), then a blit of that texture to
//! the surface ([`blit`]) once the step is done. Nothing on the window's
//! thread waits for the device: a step is submitted only when the last one
//! has finished (so the queue never grows and a present never waits behind a
//! step), stats are read back asynchronously ([`Simulation::request_stats`])
//! at most every [`STATS_EVERY`], and steps follow the scene's `dt` as a frame
//! rate (slower only when the device is).
//!
//! The mouse moves the camera ([`orbit`]) through [`Simulation::set_camera`]
//! (a uniform rewrite; a paused frame is redrawn, not re-simulated). The
//! scene file and its meshes are watched ([`reload`]): a good edit restarts
//! the simulation with the new values, keeping the camera; a bad one keeps
//! the last good simulation running and shows the error.

pub mod blit;
pub mod orbit;
pub mod reload;

use crate::error::{Result, WispError};
use crate::gpu::GpuContext;
use crate::readback::{PendingReadback, Readback, ReadbackData};
use crate::scene::Scene;
use crate::sim::{Camera, FrameStats, Simulation};
use orbit::Orbit;
use reload::Reload;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use winit::application::ApplicationHandler;
use winit::dpi::{PhysicalPosition, PhysicalSize};
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

/// Statistics are read back at most this often.
pub const STATS_EVERY: Duration = Duration::from_millis(250);
/// The title is rewritten at most this often.
const TITLE_EVERY: Duration = Duration::from_millis(250);

/// What `wisp view` was asked to do.
#[derive(Clone, Debug)]
pub struct ViewOptions {
    pub scene_path: PathBuf,
    /// `--set` overrides, applied on every (re)load of the scene file.
    pub set: Vec<crate::scene::Override>,
    /// Run the CPU twin (its frames are uploaded to the window's device).
    pub cpu: bool,
    /// Choose as `wisp run --backend auto` does: the window's device when it
    /// is a hardware GPU, else the parallel CPU path (faster than a software
    /// adapter on the same cores), said on stderr.
    pub auto: bool,
    pub seed: Option<u32>,
    /// Run this many frames (the scene's `frames` becomes N), then quit.
    pub frames: Option<u32>,
    /// On quitting, write the last presented frame here (PNG).
    pub screenshot: Option<PathBuf>,
    /// Where `s` saves the current frame (`NNNNN.png`).
    pub snapshot_dir: PathBuf,
}

impl ViewOptions {
    /// The scene as the viewer runs it: the file's, with `--seed` and
    /// `--frames` applied; it must have a `[render]` table.
    pub fn prepare(&self, mut scene: Scene) -> Result<Scene> {
        if let Some(s) = self.seed {
            scene.seed = s;
        }
        if let Some(f) = self.frames {
            if f == 0 {
                return Err(WispError::invalid("--frames", f, "at least 1"));
            }
            scene.frames = f;
        }
        if scene.render.is_none() {
            return Err(WispError::Scene {
                file: scene.path.clone(),
                key: "render".into(),
                line: None,
                message: "wisp view draws the scene, so it needs a [render] table".into(),
            });
        }
        Ok(scene)
    }
}

/// Whether there is a window system to open a window on.
pub fn window_system() -> Result<()> {
    let set = |k: &str| std::env::var_os(k).is_some_and(|v| !v.is_empty());
    if set("DISPLAY") || set("WAYLAND_DISPLAY") {
        Ok(())
    } else {
        Err(WispError::NoWindowSystem {
            detail: "neither DISPLAY nor WAYLAND_DISPLAY is set".into(),
        })
    }
}

/// Open the window and run `scene` (already through [`ViewOptions::prepare`])
/// until Esc, the window closes, or `--frames` frames have run.
pub fn run(opts: ViewOptions, scene: Scene) -> Result<()> {
    window_system()?;
    let event_loop = EventLoop::<Reload>::with_user_event()
        .build()
        .map_err(|e| WispError::NoWindowSystem { detail: e.to_string() })?;
    let mut app = App {
        opts,
        scene: Some(scene),
        proxy: event_loop.create_proxy(),
        viewer: None,
        result: Ok(()),
    };
    event_loop
        .run_app(&mut app)
        .map_err(|e| WispError::Window { message: e.to_string() })?;
    app.result
}

struct App {
    opts: ViewOptions,
    /// The scene until the window exists.
    scene: Option<Scene>,
    proxy: winit::event_loop::EventLoopProxy<Reload>,
    viewer: Option<Viewer>,
    result: Result<()>,
}

impl App {
    fn fail(&mut self, el: &ActiveEventLoop, e: WispError) {
        self.result = Err(e);
        el.exit();
    }
}

impl ApplicationHandler<Reload> for App {
    fn resumed(&mut self, el: &ActiveEventLoop) {
        let Some(scene) = self.scene.take() else { return };
        match Viewer::new(el, &self.opts, scene, self.proxy.clone()) {
            Ok(v) => self.viewer = Some(v),
            Err(e) => self.fail(el, e),
        }
    }

    fn user_event(&mut self, _el: &ActiveEventLoop, r: Reload) {
        if let Some(v) = &mut self.viewer {
            v.reload(r);
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _id: WindowId, ev: WindowEvent) {
        let Some(v) = &mut self.viewer else { return };
        if let Err(e) = v.window_event(el, ev) {
            self.fail(el, e);
        }
    }

    fn about_to_wait(&mut self, el: &ActiveEventLoop) {
        let Some(v) = &mut self.viewer else { return };
        if let Err(e) = v.schedule(el) {
            self.fail(el, e);
        }
    }
}

/// The adapter that can present to `surface`: of those (honouring
/// `WGPU_BACKEND` and `WGPU_ADAPTER_NAME`), the one `wisp run` would prefer.
async fn surface_adapter(instance: &wgpu::Instance, surface: &wgpu::Surface<'_>) -> Result<wgpu::Adapter> {
    let all = crate::gpu::list_adapters(instance).await;
    let seen: Vec<String> = all.iter().map(|a| a.get_info().name).collect();
    let wanted = std::env::var("WGPU_ADAPTER_NAME").ok().map(|s| s.to_lowercase());
    all.into_iter()
        .filter(|a| a.is_surface_supported(surface))
        .filter(|a| {
            wanted
                .as_ref()
                .is_none_or(|w| a.get_info().name.to_lowercase().contains(w))
        })
        .max_by_key(|a| crate::gpu::adapter_rank(&a.get_info()))
        .ok_or_else(|| WispError::NoAdapter {
            detail: match seen.is_empty() {
                true => "no adapter at all".into(),
                false => format!(
                    "none of {} can present to this window{}",
                    seen.join(", "),
                    wanted
                        .map(|w| format!(" and matches WGPU_ADAPTER_NAME={w}"))
                        .unwrap_or_default()
                ),
            },
        })
}

/// A render size for a window size: wisp's limits (16 to 8192 pixels, the
/// device's texture limit).
fn render_size(size: PhysicalSize<u32>, limit: u32) -> (u32, u32) {
    let hi = limit.min(8192);
    (size.width.clamp(16, hi), size.height.clamp(16, hi))
}

/// The frame the window shows: wisp's own render target on the GPU, or the
/// CPU twin's image uploaded.
struct CpuFrame {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
}

struct Viewer {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    ctx: GpuContext,
    presenter: blit::Presenter,
    opts: ViewOptions,
    /// The scene running (the last good one).
    scene: Scene,
    sim: Simulation,
    cpu_frame: Option<CpuFrame>,
    orbit: Orbit,
    /// The scene's own camera, to tell a reload that moves it from one that does not.
    scene_camera: Orbit,
    paused: bool,
    looping: bool,
    step_once: bool,
    /// The camera changed since the last frame was drawn.
    dirty: bool,
    next_due: Instant,
    in_flight: Arc<AtomicU32>,
    stats: Option<FrameStats>,
    last_stats: Instant,
    steps: VecDeque<Instant>,
    error: Option<String>,
    title: String,
    title_at: Instant,
    /// Frames saved with `s`, on their way back: (frame, readback).
    saving: Vec<(u32, PendingReadback)>,
    drag: Option<MouseButton>,
    cursor: Option<PhysicalPosition<f64>>,
    shift: bool,
    /// A frame was drawn (or the window exposed) and not presented since.
    unpresented: bool,
    /// The size of the frame texture when it was last drawn into.
    rendered: Option<(u32, u32)>,
    /// The step just submitted is `--frames`' last: quit once it is presented.
    finish_on_present: bool,
    /// A step ran since stats were last asked for.
    stats_due: bool,
    /// `s` was pressed: save the frame when the device is idle.
    save_requested: bool,
    _watcher: Option<reload::Watcher>,
}

impl Viewer {
    fn new(
        el: &ActiveEventLoop,
        opts: &ViewOptions,
        scene: Scene,
        proxy: winit::event_loop::EventLoopProxy<Reload>,
    ) -> Result<Viewer> {
        let r = scene.render.clone().ok_or_else(crate::sim::gpu::no_render)?;
        let attrs = Window::default_attributes()
            .with_title(format!("wisp view {}", opts.scene_path.display()))
            .with_inner_size(PhysicalSize::new(r.width, r.height));
        let window = Arc::new(el.create_window(attrs).map_err(|e| WispError::Window {
            message: format!("cannot open a window: {e}"),
        })?);
        let mut desc = wgpu::InstanceDescriptor::new_with_display_handle_from_env(Box::new(el.owned_display_handle()));
        desc.backends = crate::gpu::backends();
        let instance = wgpu::Instance::new(desc);
        let surface = instance.create_surface(window.clone()).map_err(|e| WispError::Window {
            message: format!("cannot draw into the window: {e}"),
        })?;
        let adapter = pollster::block_on(surface_adapter(&instance, &surface))?;
        let info = adapter.get_info();
        let mut opts = opts.clone();
        let why = if opts.auto && crate::backend::is_software(&info) {
            opts.cpu = true;
            format!(
                " (auto: the only adapter, {}, is a software one on these same cores, so the parallel CPU path is faster; --backend gpu runs the kernels on it)",
                info.name
            )
        } else {
            String::new()
        };
        let opts = &opts;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("wisp view"),
            required_features: adapter.features() & crate::gpu::OPTIONAL_FEATURES,
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| WispError::RequestDevice {
            adapter: info.name.clone(),
            message: e.to_string(),
        })?;
        // wisp catches its own errors with error scopes; anything else is said, not panicked on.
        device.on_uncaptured_error(Arc::new(|e| eprintln!("wisp: view: GPU error: {e}")));
        // The app's device, handed to wisp: the bring-your-own-device path.
        let ctx = GpuContext::from_device(device, queue);
        let size = window.inner_size();
        let presenter = blit::Presenter::new(&ctx, &surface, &adapter, size.width, size.height)?;
        let backend = if opts.cpu {
            "the CPU (parallel, the twins' bits)"
        } else {
            "the window's GPU device"
        };
        eprintln!(
            "wisp: view: {} on {backend}{why}: adapter {} ({:?}, {:?}); surface {:?} written as {:?}",
            opts.scene_path.display(),
            info.name,
            info.backend,
            info.device_type,
            presenter.choice.surface,
            presenter.choice.view,
        );
        let cam = Orbit::of(&Camera::of(&r));
        let (w, h) = render_size(size, ctx.limits().max_texture_dimension_2d);
        let sim = build(&ctx, opts.cpu, &scene, cam.camera(w, h))?;
        let o = opts.clone();
        let load: reload::Loader =
            Box::new(move |p| Scene::load_with(p, &o.set).and_then(|s| o.prepare(s)).map_err(|e| e.to_string()));
        let watcher = match reload::Watcher::start(&opts.scene_path, &scene, load, move |r| {
            let _ = proxy.send_event(r);
        }) {
            Ok(w) => {
                let meshes = match reload::mesh_files(&scene).len() {
                    0 => String::new(),
                    k => format!(" and {k} mesh files"),
                };
                eprintln!("wisp: view: watching {}{meshes} for changes", opts.scene_path.display());
                Some(w)
            }
            Err(e) => {
                eprintln!("wisp: view: {e}; live reload is off");
                None
            }
        };
        let now = Instant::now();
        let mut v = Viewer {
            window,
            surface,
            ctx,
            presenter,
            opts: opts.clone(),
            scene,
            sim,
            cpu_frame: None,
            orbit: cam,
            scene_camera: cam,
            paused: false,
            looping: false,
            step_once: false,
            dirty: false,
            next_due: now,
            in_flight: Arc::new(AtomicU32::new(0)),
            stats: None,
            last_stats: now - STATS_EVERY,
            steps: VecDeque::new(),
            error: None,
            title: String::new(),
            title_at: now - TITLE_EVERY,
            saving: Vec::new(),
            drag: None,
            cursor: None,
            shift: false,
            unpresented: false,
            rendered: None,
            finish_on_present: false,
            stats_due: false,
            save_requested: false,
            _watcher: watcher,
        };
        v.update_title(true);
        Ok(v)
    }

    fn dt(&self) -> Duration {
        Duration::from_secs_f32(self.scene.dt)
    }

    fn render_size(&self) -> (u32, u32) {
        render_size(self.window.inner_size(), self.ctx.limits().max_texture_dimension_2d)
    }

    fn camera(&self) -> Camera {
        let (w, h) = self.render_size();
        self.orbit.camera(w, h)
    }

    fn at_end(&self) -> bool {
        self.sim.frame() >= self.scene.frames
    }

    /// Frame 0 of the running scene again, with the current camera.
    fn restart(&mut self) -> Result<()> {
        self.sim = build(&self.ctx, self.opts.cpu, &self.scene, self.camera())?;
        self.step_once = true;
        self.next_due = Instant::now();
        self.stats = None;
        Ok(())
    }

    fn reload(&mut self, r: Reload) {
        let path = self.opts.scene_path.display().to_string();
        match r {
            Reload::Loaded { scene, changes } => {
                // The viewer's camera stays, unless the edit moved the scene's camera.
                let theirs = Orbit::of(&Camera::of(scene.render.as_ref().unwrap_or(&Default::default())));
                let orbit = if theirs != self.scene_camera {
                    theirs
                } else {
                    self.orbit
                };
                let (w, h) = self.render_size();
                match build(&self.ctx, self.opts.cpu, &scene, orbit.camera(w, h)) {
                    Ok(sim) => {
                        let what = match changes.is_empty() {
                            true => "no key changed".to_string(),
                            false => changes.join(", "),
                        };
                        eprintln!("wisp: view: reloaded {path} ({what}); restarting from frame 0");
                        self.sim = sim;
                        self.scene = *scene;
                        self.orbit = orbit;
                        self.scene_camera = theirs;
                        self.error = None;
                        self.step_once = true;
                        self.next_due = Instant::now();
                        self.stats = None;
                    }
                    Err(e) => self.report(e.to_string()),
                }
            }
            Reload::Failed(m) => self.report(m),
            Reload::Recovered => {
                eprintln!("wisp: view: {path} is back to the scene that is running");
                self.error = None;
            }
        }
        self.update_title(true);
        self.window.request_redraw();
    }

    /// A bad edit: said as `wisp run` says it, and shown in the title.
    fn report(&mut self, message: String) {
        eprintln!("wisp: {message}");
        eprintln!("wisp: view: keeping the last good scene running");
        self.error = Some(message);
    }

    fn in_flight(&self) -> u32 {
        self.in_flight.load(Ordering::Acquire)
    }

    fn wants_step(&self, now: Instant) -> bool {
        let go = self.step_once || (!self.paused && now >= self.next_due);
        go && (!self.at_end() || self.looping)
    }

    /// Work submitted that the device has not finished.
    fn busy(&self) -> bool {
        self.in_flight() > 0
    }

    fn submit(&self, enc: wgpu::CommandEncoder) {
        self.in_flight.fetch_add(1, Ordering::AcqRel);
        self.ctx.queue.submit([enc.finish()]);
        let n = self.in_flight.clone();
        self.ctx.queue.on_submitted_work_done(move || {
            n.fetch_sub(1, Ordering::AcqRel);
        });
    }

    /// The CPU twin's image into the texture the blit reads.
    fn upload_cpu_frame(&mut self) -> Result<()> {
        let Some(img) = self.sim.image()? else { return Ok(()) };
        let fits = self
            .cpu_frame
            .as_ref()
            .is_some_and(|f| (f.texture.width(), f.texture.height()) == (img.width, img.height));
        if !fits {
            let texture = self.ctx.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("wisp.view_cpu_frame"),
                size: wgpu::Extent3d {
                    width: img.width,
                    height: img.height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba8Unorm,
                usage: wgpu::TextureUsages::TEXTURE_BINDING
                    | wgpu::TextureUsages::COPY_DST
                    | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            });
            let view = texture.create_view(&Default::default());
            self.cpu_frame = Some(CpuFrame { texture, view });
        }
        if let Some(f) = &self.cpu_frame {
            self.ctx.queue.write_texture(
                f.texture.as_image_copy(),
                &img.rgba,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(img.width * 4),
                    rows_per_image: Some(img.height),
                },
                f.texture.size(),
            );
        }
        Ok(())
    }

    /// The texture holding the frame on show, its view and size.
    fn frame_texture(&self) -> Option<(&wgpu::Texture, &wgpu::TextureView)> {
        if self.opts.cpu {
            self.cpu_frame.as_ref().map(|f| (&f.texture, &f.view))
        } else {
            self.sim.view()?.render.map(|r| (r.texture, r.view))
        }
    }

    /// One pass of the frame loop. The device's work and the present are
    /// kept apart so the window never waits for a simulation step: while a
    /// step (or a redraw) is on the device nothing is done here (`schedule`
    /// comes back when it is finished); then its frame is blitted and
    /// presented (a tiny submit, on an idle device), and the next step, when
    /// one is due, is submitted behind it.
    fn redraw(&mut self, el: &ActiveEventLoop) -> Result<()> {
        if self.busy() {
            self.unpresented = true; // an expose while busy: present when done
            return Ok(());
        }
        if self.sim.frame() > 0 {
            self.present(self.finish_on_present && self.opts.screenshot.is_some())?;
        }
        if self.finish_on_present && !self.unpresented {
            el.exit();
            return Ok(());
        }
        let now = Instant::now();
        // Readbacks go in while the device is idle too: a software device
        // (lavapipe) takes a submit only when the one before is done.
        if self.stats_due && now.duration_since(self.last_stats) >= STATS_EVERY && self.sim.request_stats()? {
            self.last_stats = now;
            self.stats_due = false;
        }
        if std::mem::take(&mut self.save_requested) {
            self.save()?;
        }
        let mut enc = self.ctx.encoder("wisp.view");
        let step = self.wants_step(now);
        if step {
            if self.at_end() {
                self.restart()?; // looping
            }
            self.sim.record_step(&mut enc)?;
            self.step_once = false;
            self.next_due = (self.next_due + self.dt()).max(now);
            self.steps.push_back(now);
            self.finish_on_present = self.opts.frames == Some(self.sim.frame());
        } else if self.dirty && self.sim.frame() > 0 {
            self.sim.record_redraw(&mut enc)?;
        } else {
            return Ok(());
        }
        self.dirty = false;
        if self.opts.cpu {
            self.upload_cpu_frame()?;
        }
        self.submit(enc);
        self.rendered = self.frame_texture().map(|(t, _)| (t.width(), t.height()));
        self.unpresented = true;
        self.stats_due |= step;
        Ok(())
    }

    /// The frame on show, blitted to the surface and presented; with `shoot`,
    /// written to `--screenshot` too.
    fn present(&mut self, shoot: bool) -> Result<()> {
        let Some((tex, _)) = self.frame_texture() else {
            return Ok(());
        };
        if self.rendered != Some((tex.width(), tex.height())) {
            // Remade at a new size and not drawn yet: keep what is on screen.
            return Ok(());
        }
        let target = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t) => Some(t),
            wgpu::CurrentSurfaceTexture::Suboptimal(t) => Some(t),
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.presenter.configure(&self.ctx, &self.surface)?;
                None
            }
            wgpu::CurrentSurfaceTexture::Validation => {
                return Err(WispError::Window {
                    message: "the surface refused a frame (validation error)".into(),
                })
            }
            _ => None, // timed out or occluded
        };
        let Some((tex, view)) = self.frame_texture() else {
            return Ok(());
        };
        if target.is_none() && !shoot {
            return Ok(()); // tried again at the next redraw
        }
        let mut enc = self.ctx.encoder("wisp.view_present");
        if let Some(t) = &target {
            self.presenter
                .record(&self.ctx, &mut enc, view, (tex.width(), tex.height()), &t.texture);
        }
        // The screenshot: the presented image itself where the surface can be
        // copied from, else the texture it is drawn from.
        let shot = match (shoot, &target) {
            (false, _) => None,
            (true, Some(t)) if self.presenter.readable => Some((
                Readback::texture(&self.ctx, &mut enc, &t.texture)?,
                "the window surface",
            )),
            (true, _) => Some((Readback::texture(&self.ctx, &mut enc, tex)?, "the frame texture")),
        };
        self.submit(enc);
        if let Some(t) = target {
            self.window.pre_present_notify();
            self.ctx.queue.present(t);
        }
        self.unpresented = false;
        if let Some((rb, from)) = shot {
            self.write_screenshot(rb.map(), from)?;
        }
        Ok(())
    }

    fn write_screenshot(&self, rb: PendingReadback, from: &str) -> Result<()> {
        let Some(path) = &self.opts.screenshot else {
            return Ok(());
        };
        let ReadbackData::Image(img) = rb.wait(&self.ctx)? else {
            return Ok(());
        };
        crate::export::write_atomic(path, &img.png()?)?;
        eprintln!(
            "wisp: view: screenshot of frame {} ({}x{}, read from {from}) written to {}",
            self.sim.frame().saturating_sub(1),
            img.width,
            img.height,
            path.display()
        );
        Ok(())
    }

    /// `s`: the frame on show, read back without waiting, saved when it arrives.
    fn save(&mut self) -> Result<()> {
        if self.sim.frame() == 0 {
            return Ok(());
        }
        let Some((tex, _)) = self.frame_texture() else {
            return Ok(());
        };
        let mut enc = self.ctx.encoder("wisp.view_save");
        let rb = Readback::texture(&self.ctx, &mut enc, tex)?;
        self.submit(enc);
        self.saving.push((self.sim.frame() - 1, rb.map()));
        Ok(())
    }

    fn collect_saves(&mut self) -> Result<()> {
        let mut i = 0;
        while i < self.saving.len() {
            match self.saving[i].1.poll(&self.ctx) {
                None => i += 1,
                Some(r) => {
                    let (f, _) = self.saving.remove(i);
                    if let ReadbackData::Image(img) = r? {
                        let dir = &self.opts.snapshot_dir;
                        std::fs::create_dir_all(dir).map_err(|e| WispError::Io {
                            path: dir.clone(),
                            source: e,
                        })?;
                        let p = dir.join(format!("{f:05}.png"));
                        crate::export::write_atomic(&p, &img.png()?)?;
                        eprintln!("wisp: view: frame {f} saved to {}", p.display());
                    }
                }
            }
        }
        Ok(())
    }

    fn camera_moved(&mut self) {
        let c = self.camera();
        match self.sim.set_camera(c) {
            Ok(()) => {
                self.dirty = true;
                self.window.request_redraw();
            }
            Err(e) => eprintln!("wisp: view: camera: {e}"),
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, ev: WindowEvent) -> Result<()> {
        match ev {
            WindowEvent::CloseRequested => self.quit(el)?,
            WindowEvent::RedrawRequested => self.redraw(el)?,
            WindowEvent::Resized(size) if size.width > 0 && size.height > 0 => {
                self.presenter
                    .resize(&self.ctx, &self.surface, size.width, size.height)?;
                if self.sim.camera() != Some(self.camera()) {
                    self.camera_moved();
                }
                self.window.request_redraw();
            }
            WindowEvent::ModifiersChanged(m) => self.shift = m.state().shift_key(),
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                match event.logical_key.as_ref() {
                    Key::Named(NamedKey::Escape) => self.quit(el)?,
                    Key::Named(NamedKey::Space) if !event.repeat => self.paused = !self.paused,
                    Key::Character(".") => {
                        self.paused = true;
                        self.step_once = true;
                    }
                    Key::Character(c) if !event.repeat => match c.to_lowercase().as_str() {
                        "r" => self.restart()?,
                        "l" => self.looping = !self.looping,
                        "s" => self.save_requested = true,
                        "c" => {
                            self.orbit = self.scene_camera;
                            self.camera_moved();
                        }
                        _ => {}
                    },
                    _ => {}
                }
                self.update_title(true);
                self.window.request_redraw();
            }
            WindowEvent::MouseInput { state, button, .. } => {
                self.drag = (state == ElementState::Pressed).then_some(button);
            }
            WindowEvent::CursorMoved { position, .. } => {
                if let (Some(b), Some(last)) = (self.drag, self.cursor) {
                    let (dx, dy) = ((position.x - last.x) as f32, (position.y - last.y) as f32);
                    let h = self.window.inner_size().height as f32;
                    match b {
                        MouseButton::Left if !self.shift => self.orbit.rotate(dx, dy, h),
                        MouseButton::Left | MouseButton::Right | MouseButton::Middle => self.orbit.pan(dx, dy, h),
                        _ => {}
                    }
                    self.camera_moved();
                }
                self.cursor = Some(position);
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let steps = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => p.y as f32 / 40.0,
                };
                self.orbit.zoom(steps);
                self.camera_moved();
            }
            _ => {}
        }
        Ok(())
    }

    /// Esc or the window closed. With `--screenshot`, the step on the device
    /// is finished and presented, and that frame written. The window goes at
    /// once; the process ends when the device is done (dropping the surface
    /// waits for it).
    fn quit(&mut self, el: &ActiveEventLoop) -> Result<()> {
        if self.opts.screenshot.is_some() && self.sim.frame() > 0 {
            let _ = self.ctx.device.poll(wgpu::PollType::wait_indefinitely());
            self.present(true)?;
        }
        self.window.set_visible(false);
        el.exit();
        Ok(())
    }

    /// Between events: collect what the device finished, refresh the title,
    /// and decide when to wake (a frame is due, or a readback may be done).
    fn schedule(&mut self, el: &ActiveEventLoop) -> Result<()> {
        // Non-blocking: runs the callbacks of finished work and maps.
        let _ = self.ctx.device.poll(wgpu::PollType::Poll);
        match self.sim.poll_stats() {
            Some(Ok(s)) => {
                self.stats = Some(s);
                self.update_title(false);
            }
            Some(Err(e)) => eprintln!("wisp: view: stats: {e}"),
            None => {}
        }
        self.collect_saves()?;
        self.update_title(false);
        let now = Instant::now();
        let mut wake = now + TITLE_EVERY;
        if self.busy() {
            wake = wake.min(now + Duration::from_millis(2));
        } else if self.dirty || self.unpresented || self.save_requested || self.wants_step(now) {
            self.window.request_redraw();
        } else {
            if !self.paused && (!self.at_end() || self.looping) {
                wake = wake.min(self.next_due);
            }
            if self.stats_due {
                let at = self.last_stats + STATS_EVERY;
                if at <= now {
                    self.window.request_redraw();
                }
                wake = wake.min(at.max(now));
            }
        }
        if !self.saving.is_empty() {
            wake = wake.min(now + Duration::from_millis(10));
        }
        el.set_control_flow(ControlFlow::WaitUntil(wake));
        Ok(())
    }

    fn update_title(&mut self, now: bool) {
        let t = Instant::now();
        if !now && t.duration_since(self.title_at) < TITLE_EVERY {
            return;
        }
        let window = Duration::from_secs(2);
        while self.steps.len() > 2 && self.steps.front().is_some_and(|s| t.duration_since(*s) > window) {
            self.steps.pop_front();
        }
        // Steps per second over the last two seconds (or the last two steps,
        // on a slow device); none when the last step is older than that.
        let fps = match (self.steps.front(), self.steps.back()) {
            (Some(a), Some(b)) if self.steps.len() >= 2 && t.duration_since(*b) < window => {
                (self.steps.len() - 1) as f64 / b.duration_since(*a).as_secs_f64().max(1e-6)
            }
            _ => 0.0,
        };
        let title = title(&TitleParts {
            scene: &self.opts.scene_path.display().to_string(),
            frame: self.sim.frame(),
            frames: self.scene.frames,
            fps,
            markers: self.sim.live_markers(),
            stats: self.stats.as_ref(),
            adapter: &self.ctx.info.name,
            paused: self.paused,
            looping: self.looping,
            ended: self.at_end() && !self.looping,
            error: self.error.as_deref(),
        });
        self.title_at = t;
        if title != self.title {
            self.window.set_title(&title);
            self.title = title;
        }
    }
}

/// A simulation of `scene` on the viewer's device (or the CPU twin), drawn from `camera`.
fn build(ctx: &GpuContext, cpu: bool, scene: &Scene, camera: Camera) -> Result<Simulation> {
    let mut sim = match cpu {
        true => Simulation::cpu(scene)?,
        false => Simulation::gpu(scene, ctx)?,
    };
    // Only when it differs, so an untouched view is bit for bit `wisp run`'s.
    if sim.camera() != Some(camera) {
        sim.set_camera(camera)?;
    }
    Ok(sim)
}

/// What the title shows.
pub struct TitleParts<'a> {
    pub scene: &'a str,
    /// Frames run so far, of `frames`.
    pub frame: u32,
    pub frames: u32,
    /// Frames simulated per second, lately.
    pub fps: f64,
    pub markers: u32,
    pub stats: Option<&'a FrameStats>,
    pub adapter: &'a str,
    pub paused: bool,
    pub looping: bool,
    pub ended: bool,
    pub error: Option<&'a str>,
}

/// The window title: an error first (a title is short), then the run's state.
pub fn title(p: &TitleParts<'_>) -> String {
    let mut parts = Vec::new();
    if let Some(e) = p.error {
        parts.push(format!("ERROR {}", e.lines().next().unwrap_or(e)));
    }
    parts.push(format!("wisp view {}", p.scene));
    parts.push(format!("frame {}/{}", p.frame, p.frames));
    parts.push(format!("{:.1} fps", p.fps));
    parts.push(format!("{} markers", p.markers));
    match p.stats {
        Some(s) => {
            parts.push(format!("inside {:.3}", s.inside_fraction));
            if let Some(v) = s.vortices {
                parts.push(format!("{v} vortices"));
            }
        }
        None => parts.push("inside -".into()),
    }
    parts.push(p.adapter.to_string());
    for (on, flag) in [(p.paused, "paused"), (p.looping, "looping"), (p.ended, "end")] {
        if on {
            parts.push(format!("[{flag}]"));
        }
    }
    // ASCII: window managers that draw the legacy (Latin-1) title show it too.
    parts.join(" | ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parts<'a>(stats: Option<&'a FrameStats>, error: Option<&'a str>) -> TitleParts<'a> {
        TitleParts {
            scene: "scenes/sphere.toml",
            frame: 42,
            frames: 90,
            fps: 29.6,
            markers: 200000,
            stats,
            adapter: "llvmpipe",
            paused: true,
            looping: false,
            ended: false,
            error,
        }
    }

    #[test]
    fn the_title_shows_the_run_and_an_error_first() {
        let t = title(&parts(None, None));
        assert_eq!(
            t,
            "wisp view scenes/sphere.toml | frame 42/90 | 29.6 fps | 200000 markers | inside - | llvmpipe | [paused]"
        );
        let s = FrameStats {
            frame: 41,
            backend: "gpu",
            markers: 200000,
            controls: 8000,
            energy: 1.0,
            inside_fraction: 0.73456,
            mean_abs_sdf: 0.1,
            nan_count: 0,
            redistribute_misses: 0,
            mean_marker_speed: 0.2,
            vortices: Some(120),
            mean_vorticity: None,
            vortex_energy: None,
            splat_overflows: None,
            vortex_clamped: None,
            inside_colliders: None,
            collider_pushed: None,
            collider_pushed_controls: None,
            stage_ms: Default::default(),
        };
        let t = title(&parts(
            Some(&s),
            Some("s.toml:3:14: control.attraction: invalid type\nmore"),
        ));
        assert!(
            t.starts_with("ERROR s.toml:3:14: control.attraction: invalid type | wisp view"),
            "{t}"
        );
        assert!(t.contains("inside 0.735 | 120 vortices | llvmpipe"), "{t}");
        assert!(!t.contains("more"));
    }

    #[test]
    fn the_render_follows_the_window_within_wisps_limits() {
        assert_eq!(render_size(PhysicalSize::new(640, 480), 8192), (640, 480));
        assert_eq!(render_size(PhysicalSize::new(4, 20000), 16384), (16, 8192));
        assert_eq!(render_size(PhysicalSize::new(5000, 300), 4096), (4096, 300));
    }
}
