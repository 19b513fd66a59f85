//! The GPU context: a caller's device and queue, or a headless one made here.

use crate::error::{Result, WispError};
use crate::shaders;
use std::any::{Any, TypeId};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Maximum workgroups per dispatch dimension (WebGPU's minimum-guaranteed limit,
/// which lavapipe and most drivers also report).
pub const MAX_WORKGROUPS_PER_DIM: u32 = 65_535;

/// Features wisp uses when the adapter has them; none is required.
pub const OPTIONAL_FEATURES: wgpu::Features = wgpu::Features::TIMESTAMP_QUERY
    .union(wgpu::Features::SUBGROUP)
    .union(wgpu::Features::SHADER_FLOAT32_ATOMIC);

/// A parameter struct shared with WGSL: it derives [`encase::ShaderType`], so
/// encase lays it out as WGSL does (vec3 alignment, struct rounding, trailing
/// padding) and no Rust struct carries hand-written `_pad` fields. Written
/// only through [`uniform_bytes`] or [`storage_bytes`].
pub trait ShaderParams: encase::ShaderType + encase::ShaderSize + encase::internal::WriteInto {}
impl<T: encase::ShaderType + encase::ShaderSize + encase::internal::WriteInto> ShaderParams for T {}

/// The bytes of `value` as a WGSL `var<uniform>` of its type holds them
/// (encase's `UniformBuffer`, which also checks the uniform address space's
/// layout rules); padding bytes are zero. Every uniform wisp writes is made here.
pub fn uniform_bytes<T: ShaderParams>(value: &T) -> Vec<u8> {
    let mut b = encase::UniformBuffer::new(Vec::with_capacity(T::SHADER_SIZE.get() as usize));
    // Writing into a Vec fails only if it cannot grow (a few hundred bytes).
    b.write(value).expect("encase: uniform parameters into a Vec");
    b.into_inner()
}

/// The bytes of `value` (one struct, or a slice of them: a runtime-sized
/// array) as a WGSL `var<storage>` holds them (encase's `StorageBuffer`);
/// padding bytes are zero.
pub fn storage_bytes<T: ?Sized + encase::ShaderType + encase::internal::WriteInto>(value: &T) -> Vec<u8> {
    let mut b = encase::StorageBuffer::new(Vec::with_capacity(value.size().get() as usize));
    b.write(value).expect("encase: storage parameters into a Vec");
    b.into_inner()
}

/// A device and queue wisp records into. Cheap to clone.
#[derive(Clone, Debug)]
pub struct GpuContext {
    /// The device everything is created on.
    pub device: wgpu::Device,
    /// The queue work and buffer writes are submitted to.
    pub queue: wgpu::Queue,
    /// The adapter the device is on (name, backend, driver).
    pub info: wgpu::AdapterInfo,
    inner: Arc<Caps>,
}

#[derive(Debug)]
struct Caps {
    limits: wgpu::Limits,
    features: wgpu::Features,
    /// Every storage buffer made through this context (label, bytes), so that
    /// `wisp plan` reports what a simulation really allocates.
    allocations: std::sync::Mutex<Vec<(String, u64)>>,
    /// Pipelines compiled through this context (a test checks that a second
    /// simulation on one device compiles none).
    pipelines_built: AtomicU64,
    /// Per-device objects built once and shared (pipeline sets), by type.
    cache: Mutex<HashMap<TypeId, Arc<dyn Any + Send + Sync>>>,
    /// The first error wgpu reported outside any error scope, or the device
    /// being lost, on a device wisp made (taken by [`GpuContext::take_error`]).
    fault: Arc<Mutex<Option<String>>>,
    /// Set by the device-lost callback: a loss is the error to report even
    /// when a validation error (a buffer of the lost device) came first.
    lost: Arc<Mutex<Option<String>>>,
}

impl GpuContext {
    /// Wrap a caller's device and queue. wisp never needs the instance or adapter.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue) -> Self {
        let info = device.adapter_info();
        let caps = Caps {
            limits: device.limits(),
            features: device.features(),
            allocations: Default::default(),
            pipelines_built: AtomicU64::new(0),
            cache: Default::default(),
            fault: Default::default(),
            lost: Default::default(),
        };
        GpuContext {
            device,
            queue,
            info,
            inner: Arc::new(caps),
        }
    }

    /// A headless device on the best adapter, honouring `WGPU_BACKEND` and
    /// `WGPU_ADAPTER_NAME`; asks for the adapter's own limits so large marker
    /// buffers fit, and for the optional features it has.
    pub fn headless() -> Result<Self> {
        pollster::block_on(Self::headless_async())
    }

    /// [`GpuContext::headless`] without blocking: for callers that drive
    /// their own executor.
    pub async fn headless_async() -> Result<Self> {
        Self::headless_with_limits_async(env_limits).await
    }

    /// [`GpuContext::headless`] on a device requested with `limits(adapter's
    /// limits)`: lower limits make a small device that behaves like a smaller
    /// adapter (tests run the splitting of marker buffers at modest sizes on a
    /// 1 MiB binding and a 4 MiB buffer).
    pub fn headless_with_limits(limits: impl FnOnce(wgpu::Limits) -> wgpu::Limits) -> Result<Self> {
        pollster::block_on(Self::headless_with_limits_async(limits))
    }

    /// [`GpuContext::headless_with_limits`] without blocking.
    pub async fn headless_with_limits_async(limits: impl FnOnce(wgpu::Limits) -> wgpu::Limits) -> Result<Self> {
        let instance = new_instance();
        let adapter = choose_adapter(&instance).await?;
        let info = adapter.get_info();
        let features = adapter.features() & OPTIONAL_FEATURES;
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("wisp"),
                required_features: features,
                required_limits: limits(adapter.limits()),
                ..Default::default()
            })
            .await
            .map_err(|e| WispError::RequestDevice {
                adapter: info.name.clone(),
                message: e.to_string(),
            })?;
        let ctx = Self::from_device(device, queue);
        ctx.catch_faults();
        Ok(ctx)
    }

    /// On a device wisp made, errors outside any error scope and the device's
    /// loss are recorded instead of panicking (wgpu's default for an
    /// uncaptured error), and come back from [`GpuContext::take_error`].
    /// A caller's own device keeps the caller's handlers.
    fn catch_faults(&self) {
        let f = self.inner.fault.clone();
        self.device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut slot) = f.lock() {
                slot.get_or_insert_with(|| e.to_string());
            }
        }));
        let f = self.inner.lost.clone();
        self.device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut slot) = f.lock() {
                slot.get_or_insert_with(|| format!("the device was lost ({reason:?}): {message}"));
            }
        });
    }

    /// The first uncaptured error or device loss since the last call, as an error.
    pub fn take_error(&self, context: &str) -> Result<()> {
        let first = self.inner.fault.lock().ok().and_then(|mut s| s.take());
        if first.is_some() {
            // An error on a device that is going away: let its loss be
            // noticed, so the message says so rather than naming a buffer.
            let _ = self.device.poll(wgpu::PollType::Poll);
        }
        let lost = self.inner.lost.lock().ok().and_then(|s| s.clone());
        let message = match (lost, first) {
            (Some(l), Some(f)) => format!("{l} (first error: {})", f.trim()),
            (Some(l), None) => l,
            (None, Some(f)) => f,
            (None, None) => return Ok(()),
        };
        Err(WispError::Device {
            context: context.to_string(),
            message,
        })
    }

    /// Write `data` into `buf` at byte `offset`, in pieces, so a large write
    /// needs no staging copy of its own size. (Here, below `split` and
    /// `twin`, which both use it.)
    pub fn write_at<T: bytemuck::Pod>(&self, buf: &wgpu::Buffer, offset: u64, data: &[T]) {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        const CHUNK: usize = 1 << 24;
        let mut at = 0usize;
        while at < bytes.len() {
            let n = CHUNK.min(bytes.len() - at);
            self.queue.write_buffer(buf, offset + at as u64, &bytes[at..at + n]);
            at += n;
        }
    }

    /// Fill the whole of `buf` with the 32-bit `word`, in pieces.
    pub fn fill_words(&self, buf: &wgpu::Buffer, word: u32) {
        let words = (buf.size() / 4) as usize;
        const CHUNK: usize = 1 << 20;
        let chunk = vec![word; CHUNK.min(words)];
        let mut at = 0usize;
        while at < words {
            let n = CHUNK.min(words - at);
            self.queue
                .write_buffer(buf, (at * 4) as u64, bytemuck::cast_slice(&chunk[..n]));
            at += n;
        }
    }

    /// The device's limits, as read when the context was made.
    pub fn limits(&self) -> &wgpu::Limits {
        &self.inner.limits
    }

    /// The device's features, as read when the context was made.
    pub fn features(&self) -> wgpu::Features {
        self.inner.features
    }

    /// Storage buffers allocated through this context so far (label, bytes).
    pub fn allocations(&self) -> Vec<(String, u64)> {
        self.inner.allocations.lock().map(|l| l.clone()).unwrap_or_default()
    }

    /// Compute and render pipelines compiled through this context so far.
    pub fn pipelines_built(&self) -> u64 {
        self.inner.pipelines_built.load(Ordering::Relaxed)
    }

    /// Count one pipeline compiled outside [`GpuContext::compute_pipeline`]
    /// (render pipelines).
    pub fn count_pipeline(&self) {
        self.inner.pipelines_built.fetch_add(1, Ordering::Relaxed);
    }

    /// The device's one `T`, built by `build` on first use and shared by every
    /// caller after (pipelines are built once per device, not per simulation).
    /// A failed build is returned and not cached, so a later call tries again.
    pub fn cached<T: Any + Send + Sync>(&self, build: impl FnOnce(&Self) -> Result<T>) -> Result<Arc<T>> {
        let id = TypeId::of::<T>();
        let found = self.inner.cache.lock().ok().and_then(|c| c.get(&id).cloned());
        if let Some(v) = found {
            return v.downcast::<T>().map_err(|_| WispError::Validation {
                context: "device cache".into(),
                message: "entry of the wrong type".into(),
            });
        }
        // Built outside the lock: a build may itself use the cache (a stage's
        // pipelines use the shared primitives).
        let v = Arc::new(build(self)?);
        if let Ok(mut c) = self.inner.cache.lock() {
            let e = c.entry(id).or_insert_with(|| v.clone() as Arc<dyn Any + Send + Sync>);
            if let Ok(t) = e.clone().downcast::<T>() {
                return Ok(t);
            }
        }
        Ok(v)
    }

    /// Whether the device has `TIMESTAMP_QUERY` (stage timings on the GPU).
    pub fn has_timestamps(&self) -> bool {
        self.features().contains(wgpu::Features::TIMESTAMP_QUERY)
    }

    /// Largest storage binding, in bytes (128 MiB on lavapipe).
    pub fn max_binding(&self) -> u64 {
        self.limits()
            .max_storage_buffer_binding_size
            .min(self.limits().max_buffer_size)
    }

    /// Split `n` elements of `elem_size` bytes into ranges (first, len), each
    /// within one storage binding, each starting at a multiple of `multiple`
    /// elements and at an offset the device accepts for a binding.
    pub fn binding_ranges(&self, n: u64, elem_size: u64, multiple: u64) -> Vec<(u64, u64)> {
        fn gcd(a: u64, b: u64) -> u64 {
            if b == 0 {
                a
            } else {
                gcd(b, a % b)
            }
        }
        let align = self.limits().min_storage_buffer_offset_alignment as u64;
        let a = (align / gcd(align, elem_size)).max(1);
        let m = multiple.max(1);
        let step = a / gcd(a, m) * m;
        let per = ((self.max_binding() / elem_size) / step).max(1) * step;
        let mut out = Vec::new();
        let mut first = 0;
        while first < n {
            let len = per.min(n - first);
            out.push((first, len));
            first += len;
        }
        out
    }

    /// Build a compute pipeline from an embedded kernel file under an error scope,
    /// so a shader or validation error is returned, not panicked on.
    pub fn compute_pipeline(&self, file: &str, constants: &[(&str, f64)]) -> Result<wgpu::ComputePipeline> {
        let src = shaders::assemble(file)?;
        self.compute_pipeline_from_wgsl(file, &src, constants)
    }

    /// [`GpuContext::compute_pipeline`] from assembled WGSL text (entry point `main`).
    pub fn compute_pipeline_from_wgsl(
        &self,
        file: &str,
        src: &str,
        constants: &[(&str, f64)],
    ) -> Result<wgpu::ComputePipeline> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(file),
            source: wgpu::ShaderSource::Wgsl(std::borrow::Cow::Borrowed(src)),
        });
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(file),
            layout: None,
            module: &module,
            entry_point: Some("main"),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants,
                zero_initialize_workgroup_memory: true,
            },
            cache: None,
        });
        self.count_pipeline();
        let oom = pollster::block_on(oom.pop());
        let err = pollster::block_on(scope.pop());
        if let Some(e) = oom.or(err) {
            return Err(WispError::Shader {
                file: file.to_string(),
                message: WispError::from_wgpu(file, e).to_string(),
            });
        }
        Ok(pipeline)
    }

    /// Run `f` (which creates resources or records work) under validation and
    /// out-of-memory error scopes, turning captured errors into [`WispError`].
    pub fn checked<T>(&self, context: &str, f: impl FnOnce() -> T) -> Result<T> {
        let v = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let m = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let out = f();
        let m = pollster::block_on(m.pop());
        let v = pollster::block_on(v.pop());
        match m.or(v) {
            Some(e) => Err(WispError::from_wgpu(context, e)),
            None => Ok(out),
        }
    }

    /// [`GpuContext::checked`] for a fallible builder: errors wgpu raises while
    /// `f` creates resources (bind groups, buffers) are returned, not panicked on.
    pub fn scoped<T>(&self, context: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        self.checked(context, f)?
    }

    /// A storage buffer usable by every kernel, for copies and for readback.
    pub fn storage_buffer(&self, label: &str, size: u64) -> Result<wgpu::Buffer> {
        if size > self.limits().max_buffer_size {
            return Err(WispError::TooLarge {
                what: format!("buffer {label}"),
                needed: size,
                limit: self.limits().max_buffer_size,
            });
        }
        let size = size.max(16).next_multiple_of(4);
        if let Ok(mut log) = self.inner.allocations.lock() {
            log.push((label.to_string(), size));
        }
        self.checked(label, || {
            self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })
    }

    /// A texture of one mip level, logged with the buffers (so `wisp plan`
    /// and the memory checks count it), under an error scope.
    pub fn texture(&self, desc: &wgpu::TextureDescriptor<'_>) -> Result<wgpu::Texture> {
        let label = desc.label.unwrap_or("wisp.texture");
        let s = desc.size;
        let texel = desc.format.block_copy_size(None).unwrap_or(4) as u64;
        if let Ok(mut log) = self.inner.allocations.lock() {
            log.push((
                label.to_string(),
                s.width as u64 * s.height as u64 * s.depth_or_array_layers as u64 * texel,
            ));
        }
        self.checked(label, || self.device.create_texture(desc))
    }

    /// A uniform buffer holding `value` ([`uniform_bytes`]), written once.
    pub fn uniform<T: ShaderParams>(&self, label: &str, value: &T) -> wgpu::Buffer {
        let bytes = uniform_bytes(value);
        let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.len() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.queue.write_buffer(&buf, 0, &bytes);
        buf
    }

    /// Record into `enc` a copy of `value` ([`uniform_bytes`]) into uniform
    /// `dst`, from a small buffer of its own, so any number of frames may be
    /// recorded before one submit (`what` names it in errors). Not wgpu's
    /// create_buffer_init, which panics when the device is lost.
    pub fn copy_uniform<T: ShaderParams>(
        &self,
        enc: &mut wgpu::CommandEncoder,
        dst: &wgpu::Buffer,
        value: &T,
        what: &str,
    ) -> Result<()> {
        let bytes = uniform_bytes(value);
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(what),
            size: bytes.len() as u64,
            usage: wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: true,
        });
        let mapped = staging.get_mapped_range_mut(..).map(|mut m| m.copy_from_slice(&bytes));
        staging.unmap();
        if let Err(e) = mapped {
            self.take_error(what)?;
            return Err(WispError::Device {
                context: what.into(),
                message: e.to_string(),
            });
        }
        enc.copy_buffer_to_buffer(&staging, 0, dst, 0, bytes.len() as u64);
        Ok(())
    }

    /// Bind buffers (whole, or as given ranges) to group 0 of `pipeline` in binding order.
    pub fn bind(
        &self,
        label: &str,
        pipeline: &wgpu::ComputePipeline,
        buffers: &[wgpu::BufferBinding<'_>],
    ) -> wgpu::BindGroup {
        let resources = buffers
            .iter()
            .map(|b| wgpu::BindingResource::Buffer(b.clone()))
            .collect();
        self.bind_resources(label, pipeline, resources)
    }

    /// Bind buffers and texture views to group 0 of `pipeline` in binding order.
    pub fn bind_resources(
        &self,
        label: &str,
        pipeline: &wgpu::ComputePipeline,
        resources: Vec<wgpu::BindingResource<'_>>,
    ) -> wgpu::BindGroup {
        let layout = pipeline.get_bind_group_layout(0);
        let entries: Vec<wgpu::BindGroupEntry> = resources
            .into_iter()
            .enumerate()
            .map(|(i, resource)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource,
            })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(label),
            layout: &layout,
            entries: &entries,
        })
    }

    /// Submit an encoder and wait for the device to finish it.
    pub fn submit_and_wait(&self, encoder: wgpu::CommandEncoder) -> Result<()> {
        let idx = self.queue.submit([encoder.finish()]);
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(idx),
                timeout: None,
            })
            .map_err(|e| WispError::Validation {
                context: "device poll".into(),
                message: e.to_string(),
            })?;
        Ok(())
    }

    /// A new command encoder labelled `label`.
    pub fn encoder(&self, label: &str) -> wgpu::CommandEncoder {
        self.device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) })
    }
}

/// Lower the storage-binding and buffer limits to `WISP_MAX_STORAGE_BINDING` and
/// `WISP_MAX_BUFFER` (bytes) where set: a way to run any scene as if on a
/// smaller adapter (the split of marker buffers then shows at small sizes).
pub fn env_limits(mut l: wgpu::Limits) -> wgpu::Limits {
    let var = |k: &str| std::env::var(k).ok().and_then(|v| v.trim().parse::<u64>().ok());
    if let Some(b) = var("WISP_MAX_BUFFER") {
        l.max_buffer_size = l.max_buffer_size.min(b);
    }
    if let Some(b) = var("WISP_MAX_STORAGE_BINDING") {
        l.max_storage_buffer_binding_size = l.max_storage_buffer_binding_size.min(b);
    }
    l.max_storage_buffer_binding_size = l.max_storage_buffer_binding_size.min(l.max_buffer_size);
    l
}

/// Whole-buffer binding.
pub fn whole(buf: &wgpu::Buffer) -> wgpu::BufferBinding<'_> {
    buf.as_entire_buffer_binding()
}

/// A byte range of a buffer as a binding.
pub fn range(buf: &wgpu::Buffer, offset: u64, size: u64) -> wgpu::BufferBinding<'_> {
    wgpu::BufferBinding {
        buffer: buf,
        offset,
        size: std::num::NonZeroU64::new(size),
    }
}

/// Split `workgroups` over x and y so neither exceeds the per-dimension limit.
/// Kernels rebuild the linear index as `wid.x + wid.y * num_workgroups.x`.
pub fn dispatch_dims(workgroups: u32) -> (u32, u32) {
    if workgroups <= MAX_WORKGROUPS_PER_DIM {
        (workgroups.max(1), 1)
    } else {
        let y = workgroups.div_ceil(MAX_WORKGROUPS_PER_DIM);
        (workgroups.div_ceil(y), y)
    }
}

/// Record one labelled compute pass running `pipeline` over `workgroups` workgroups.
pub fn dispatch(
    encoder: &mut wgpu::CommandEncoder,
    label: &str,
    pipeline: &wgpu::ComputePipeline,
    bind_group: &wgpu::BindGroup,
    workgroups: u32,
    timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
) {
    if workgroups == 0 {
        return;
    }
    let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
        label: Some(label),
        timestamp_writes: timestamps,
    });
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, bind_group, &[]);
    let (x, y) = dispatch_dims(workgroups);
    pass.dispatch_workgroups(x, y, 1);
}

/// Backends from `WGPU_BACKEND`, else the primary ones (Vulkan, Metal, DX12).
/// GL is opt-in (`WGPU_BACKEND=gl`): its compute support is too thin for wisp,
/// and probing it headless floods stderr with windowing-system errors.
pub fn backends() -> wgpu::Backends {
    wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY)
}

/// The instance wisp uses headless.
pub fn new_instance() -> wgpu::Instance {
    private_runtime_dir();
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    desc.backends = backends();
    wgpu::Instance::new(desc)
}

/// Mesa's Vulkan drivers (lavapipe among them) print "XDG_RUNTIME_DIR is
/// invalid or not set" on every instance made without one, as on a farm
/// node, in a container or over SSH; wisp needs no display for headless
/// work, so where the variable is unset or names no directory it gets a
/// private one (`$TMPDIR/wisp-runtime-UID`, mode 0700) before the first
/// instance. Once per process; the CLI calls it first thing, while it has
/// one thread.
pub fn private_runtime_dir() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let ok = std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| std::path::Path::new(&d).is_dir());
        if ok {
            return;
        }
        #[cfg(unix)]
        {
            use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
            // SAFETY: getuid has no preconditions.
            let uid = unsafe { libc::getuid() };
            let dir = std::env::temp_dir().join(format!("wisp-runtime-{uid}"));
            let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
            // Only a directory of our own, not one someone else made there.
            let ours = std::fs::symlink_metadata(&dir)
                .is_ok_and(|m| m.is_dir() && m.uid() == uid && m.permissions().mode() & 0o077 == 0);
            if ours {
                std::env::set_var("XDG_RUNTIME_DIR", &dir);
            }
        }
    });
}

/// Whether an adapter is a software rasteriser on the CPU (lavapipe,
/// SwiftShader, WARP): wgpu reports their device type as `Cpu`.
pub fn is_software(info: &wgpu::AdapterInfo) -> bool {
    info.device_type == wgpu::DeviceType::Cpu
}

/// Workgroups for `n` items at `per_group` items each.
pub fn groups(n: usize, per_group: u32) -> u32 {
    n.div_ceil(per_group as usize) as u32
}

/// Every adapter the instance sees.
pub async fn list_adapters(instance: &wgpu::Instance) -> Vec<wgpu::Adapter> {
    instance.enumerate_adapters(backends()).await
}

/// Preference among adapters: a real GPU over a software one, Vulkan/Metal/DX12
/// over GL (GL lacks much of what compute needs).
pub fn adapter_rank(info: &wgpu::AdapterInfo) -> u32 {
    let ty = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 40,
        wgpu::DeviceType::IntegratedGpu => 30,
        wgpu::DeviceType::VirtualGpu => 20,
        wgpu::DeviceType::Cpu => 10,
        wgpu::DeviceType::Other => 5,
    };
    let be = match info.backend {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 2,
        wgpu::Backend::Gl => 1,
        _ => 0,
    };
    ty * 4 + be
}

/// The adapter `headless` would use, or why there is none.
pub async fn choose_adapter(instance: &wgpu::Instance) -> Result<wgpu::Adapter> {
    let adapters = list_adapters(instance).await;
    let wanted = std::env::var("WGPU_ADAPTER_NAME").ok().map(|s| s.to_lowercase());
    let seen: Vec<String> = adapters
        .iter()
        .map(|a| {
            let i = a.get_info();
            format!("{} ({:?})", i.name, i.backend)
        })
        .collect();
    let best = adapters
        .into_iter()
        .filter(|a| match &wanted {
            Some(w) => a.get_info().name.to_lowercase().contains(w),
            None => true,
        })
        .max_by_key(|a| adapter_rank(&a.get_info()));
    best.ok_or_else(|| {
        let backends = std::env::var("WGPU_BACKEND").unwrap_or_else(|_| "vulkan,metal,dx12".into());
        let detail = match (&wanted, seen.is_empty()) {
            (_, true) => format!("no adapter on backends {backends}"),
            (Some(w), false) => {
                format!("WGPU_ADAPTER_NAME={w} matches none of: {}", seen.join(", "))
            }
            (None, false) => "no usable adapter".into(),
        };
        WispError::NoAdapter { detail }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::params::{RangeParams, TargetFrame};
    use glam::Vec4;

    fn words(b: &[u8]) -> Vec<u32> {
        b.chunks(4).map(|c| u32::from_le_bytes(c.try_into().unwrap())).collect()
    }

    /// encase writes the WGSL layout: a vec3's fourth lane taken by the next
    /// scalar, a struct of scalars rounded up to 16 bytes, and zero padding.
    #[test]
    fn uniform_bytes_are_the_wgsl_layout() {
        let g = crate::grid::Grid::new(glam::Vec3::new(1.0, 2.0, 3.0), 0.5, glam::UVec3::new(4, 5, 6))
            .unwrap()
            .gpu();
        let f = |x: f32| x.to_bits();
        assert_eq!(
            words(&uniform_bytes(&g)),
            [
                f(1.0),
                f(2.0),
                f(3.0),
                f(0.5),
                4,
                5,
                6,
                120,
                f(2.0),
                f(3.0),
                f(4.5),
                f(6.0)
            ]
        );
        let r = RangeParams {
            first: 7,
            len: 8,
            group_base: 9,
        };
        assert_eq!(words(&uniform_bytes(&r)), [7, 8, 9, 0]);
        let t = TargetFrame {
            rot_x: Vec4::splat(1.0),
            rot_y: Vec4::splat(2.0),
            rot_z: Vec4::splat(3.0),
            pos_scale: Vec4::splat(4.0),
            shape: Vec4::splat(5.0),
            kind: 6,
            target_id: 7,
        };
        let w = words(&uniform_bytes(&t));
        assert_eq!(w.len(), 24);
        assert_eq!(&w[16..], [f(5.0), f(5.0), f(5.0), f(5.0), 6, 7, 0, 0]);
    }
}
