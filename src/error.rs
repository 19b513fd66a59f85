//! The one error type for everything a user (or a device) can cause.

use std::path::PathBuf;

/// Errors wisp reports instead of panicking.
#[derive(Debug, thiserror::Error)]
pub enum WispError {
    /// No adapter matched the request (backends from `WGPU_BACKEND`, name from
    /// `WGPU_ADAPTER_NAME`).
    #[error("no GPU adapter found ({detail}); install a Vulkan driver (e.g. Debian's mesa-vulkan-drivers for lavapipe) or use the CPU twin")]
    NoAdapter { detail: String },

    /// The adapter refused the device request.
    #[error("could not create a device on adapter {adapter}: {message}")]
    RequestDevice { adapter: String, message: String },

    /// A WGSL source could not be assembled (bad include) or compiled.
    #[error("shader {file}: {message}")]
    Shader { file: String, message: String },

    /// wgpu reported a validation error while building or running work.
    #[error("GPU validation error in {context}: {message}")]
    Validation { context: String, message: String },

    /// The device failed or was lost during a run.
    #[error("GPU device error in {context}: {message}")]
    Device { context: String, message: String },

    /// The device ran out of memory.
    #[error("out of device memory in {context}: {message}")]
    OutOfMemory { context: String, message: String },

    /// A request exceeds what the device (or wisp) supports: names what, the
    /// bytes (or elements) it needs and the limit, before anything is allocated.
    #[error("{what} needs {needed} but the limit is {limit}")]
    TooLarge { what: String, needed: u64, limit: u64 },

    /// Host memory for a marker-sized array could not be had: refused before
    /// allocating where the budget is known, or by the allocator.
    #[error("{what} needs {needed} bytes of host memory but {limit}")]
    HostMemory { what: String, needed: u64, limit: String },

    /// A parameter outside its valid range.
    #[error("invalid parameter {name} = {value}: {allowed}")]
    InvalidParameter {
        name: String,
        value: String,
        allowed: String,
    },

    /// Reading back a buffer failed.
    #[error("buffer map failed in {context}: {message}")]
    Map { context: String, message: String },

    /// A scene file that cannot be used: names the file, the key, where the
    /// parser knows it the line and column, and what is allowed.
    #[error("{}{}: {}{}", file.display(), line.map(|(l, c)| format!(":{l}:{c}")).unwrap_or_default(), if key.is_empty() { String::new() } else { format!("{key}: ") }, message)]
    Scene {
        file: PathBuf,
        key: String,
        line: Option<(usize, usize)>,
        message: String,
    },

    /// A mesh file that cannot be a target (names the file and why).
    #[error("{}: {message}", file.display())]
    Mesh { file: PathBuf, message: String },

    /// No window system to open a window on (`wisp view`).
    #[error("no window system: {detail}; wisp view needs X11 or Wayland (DISPLAY or WAYLAND_DISPLAY set), e.g. a virtual screen: xvfb-run -s '-screen 0 1280x1024x24' wisp view SCENE")]
    NoWindowSystem { detail: String },

    /// The window or its surface failed (`wisp view`).
    #[error("window: {message}")]
    Window { message: String },

    /// Another live run holds the output folder (its lock file names it).
    #[error("{} is in use by another wisp run ({holder}); wait for it to end, stop it, or give this run another --out", path.display())]
    Busy { path: PathBuf, holder: String },

    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

pub type Result<T, E = WispError> = std::result::Result<T, E>;

/// Read a whole input file of at most `limit` bytes. Only regular files: a
/// FIFO would block and `/dev/zero` never end; the limit also stops a file
/// that reports no size (procfs) or grows while read.
pub fn read_limited(path: &std::path::Path, limit: u64) -> Result<Vec<u8>> {
    use std::io::{Error, ErrorKind, Read};
    let io = |source: Error| WispError::Io {
        path: path.to_path_buf(),
        source,
    };
    if !std::fs::metadata(path).map_err(io)?.is_file() {
        return Err(io(Error::new(ErrorKind::InvalidInput, "not a regular file")));
    }
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .map_err(io)?
        .take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(io(Error::new(
            ErrorKind::InvalidData,
            format!("larger than {limit} bytes, the most wisp reads"),
        )));
    }
    Ok(bytes)
}

impl WispError {
    /// Classify a wgpu error captured by an error scope.
    pub fn from_wgpu(context: &str, err: wgpu::Error) -> Self {
        match err {
            wgpu::Error::OutOfMemory { .. } => WispError::OutOfMemory {
                context: context.to_string(),
                message: err.to_string(),
            },
            other => WispError::Validation {
                context: context.to_string(),
                message: format_wgpu_error(&other),
            },
        }
    }

    pub fn invalid(name: &str, value: impl ToString, allowed: &str) -> Self {
        WispError::InvalidParameter {
            name: name.to_string(),
            value: value.to_string(),
            allowed: allowed.to_string(),
        }
    }
}

/// wgpu's Display stops at the outer message; the useful part is in the source chain.
fn format_wgpu_error(err: &wgpu::Error) -> String {
    use std::error::Error as _;
    let mut s = err.to_string();
    let mut src = err.source();
    while let Some(e) = src {
        let m = e.to_string();
        if !s.contains(&m) {
            s.push_str(": ");
            s.push_str(&m);
        }
        src = e.source();
    }
    s
}
