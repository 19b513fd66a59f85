//! The one error type for everything a user (or a device) can cause.

use std::path::PathBuf;

/// Errors wisp reports instead of panicking.
#[derive(Debug, thiserror::Error)]
pub enum WispError {
    /// No adapter matched the request (backends from `WGPU_BACKEND`, name from
    /// `WGPU_ADAPTER_NAME`).
    #[error("no GPU adapter found ({detail}); install a Vulkan driver (e.g. Debian's mesa-vulkan-drivers for lavapipe) or use the CPU twin")]
    NoAdapter {
        /// What was looked for and what was seen (the backends tried, or the
        /// adapters `WGPU_ADAPTER_NAME` matched none of).
        detail: String,
    },

    /// The adapter refused the device request.
    #[error("could not create a device on adapter {adapter}: {message}")]
    RequestDevice {
        /// The adapter's name.
        adapter: String,
        /// wgpu's reason.
        message: String,
    },

    /// A WGSL source could not be assembled (bad include) or compiled.
    #[error("shader {file}: {message}")]
    Shader {
        /// The WGSL file (under `wgsl/`) being assembled or compiled.
        file: String,
        /// The include or compiler error.
        message: String,
    },

    /// wgpu reported a validation error while building or running work.
    #[error("GPU validation error in {context}: {message}")]
    Validation {
        /// The work that was being built or run (a stage, a primitive).
        context: String,
        /// wgpu's error with its source chain.
        message: String,
    },

    /// The device failed or was lost during a run.
    #[error("GPU device error in {context}: {message}")]
    Device {
        /// The work that was running.
        context: String,
        /// What wgpu said about the failure or loss.
        message: String,
    },

    /// The device ran out of memory.
    #[error("out of device memory in {context}: {message}")]
    OutOfMemory {
        /// The allocation or work that failed.
        context: String,
        /// wgpu's error.
        message: String,
    },

    /// A request exceeds what the device (or wisp) supports: names what, the
    /// bytes (or elements) it needs and the limit, before anything is allocated.
    #[error("{what} needs {needed} but the limit is {limit}")]
    TooLarge {
        /// The buffer, texture or count that is too large.
        what: String,
        /// What it needs, in bytes or elements (as `what` says).
        needed: u64,
        /// The most allowed, in the same unit.
        limit: u64,
    },

    /// Host memory for a marker-sized array could not be had: refused before
    /// allocating where the budget is known, or by the allocator.
    #[error("{what} needs {needed} bytes of host memory but {limit}")]
    HostMemory {
        /// The array that could not be had.
        what: String,
        /// Its size in bytes.
        needed: u64,
        /// Why not, in words: the budget and where it comes from, or that
        /// the allocator refused it.
        limit: String,
    },

    /// A parameter outside its valid range.
    #[error("invalid parameter {name} = {value}: {allowed}")]
    InvalidParameter {
        /// The parameter (a scene key, an option, an argument).
        name: String,
        /// The value given, as text.
        value: String,
        /// What is allowed, in words.
        allowed: String,
    },

    /// Reading back a buffer failed.
    #[error("buffer map failed in {context}: {message}")]
    Map {
        /// The buffer being read back.
        context: String,
        /// wgpu's error.
        message: String,
    },

    /// A scene file that cannot be used: names the file, the key, where the
    /// parser knows it the line and column, and what is allowed.
    #[error("{}{}: {}{}", file.display(), line.map(|(l, c)| format!(":{l}:{c}")).unwrap_or_default(), if key.is_empty() { String::new() } else { format!("{key}: ") }, message)]
    Scene {
        /// The scene file (the scene's `path`).
        file: PathBuf,
        /// The dotted key at fault (`target[1].keyframe[0].scale`); empty
        /// when the fault is the file itself.
        key: String,
        /// Line and column, both from 1, where the parser knows them.
        line: Option<(usize, usize)>,
        /// What is wrong and what is allowed.
        message: String,
    },

    /// A `--set KEY=VALUE` scene override that cannot be used: malformed, an
    /// unknown key, a value of the wrong type or out of range. Names the
    /// override as typed and, where the fault is deeper in its value (or in
    /// the table it is in), the key at fault.
    #[error("--set {arg}: {}{message}", if key.is_empty() { String::new() } else { format!("{key}: ") })]
    Override {
        /// The override as given, `KEY=VALUE`.
        arg: String,
        /// The dotted key at fault when it is not the override's own key
        /// (a key inside a table value, or the table the key is in); else empty.
        key: String,
        /// The scene file the override applies to.
        file: PathBuf,
        /// What is wrong and what is allowed.
        message: String,
    },

    /// A mesh file that cannot be a target (names the file and why).
    #[error("{}: {message}", file.display())]
    Mesh {
        /// The OBJ file.
        file: PathBuf,
        /// Why it cannot be used.
        message: String,
    },

    /// No window system to open a window on (`wisp view`).
    #[error("no window system: {detail}; wisp view needs X11 or Wayland (DISPLAY or WAYLAND_DISPLAY set), e.g. a virtual screen: xvfb-run -s '-screen 0 1280x1024x24' wisp view SCENE")]
    NoWindowSystem {
        /// Why: no `DISPLAY` or `WAYLAND_DISPLAY`, or the event loop's error.
        detail: String,
    },

    /// The window or its surface failed (`wisp view`).
    #[error("window: {message}")]
    Window {
        /// What failed.
        message: String,
    },

    /// Another live run holds the output folder (its lock file names it).
    #[error("{} is in use by another wisp run ({holder}); wait for it to end, stop it, or give this run another --out", path.display())]
    Busy {
        /// The output folder.
        path: PathBuf,
        /// The run holding it, as its lock file describes it.
        holder: String,
    },

    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
}

/// `Result` with [`WispError`] as its error.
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

    /// A [`WispError::InvalidParameter`]: `name` is `value`, but only
    /// `allowed` (in words) is.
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
