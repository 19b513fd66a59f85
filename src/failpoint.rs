//! A test hook that makes a moment of a run certain: with
//! `WISP_TEST_HALT` set, the process stops itself (SIGSTOP, as `kill -STOP`
//! would) at the moment it names, once, so that a test can wait for it to be
//! stopped and then signal or kill it exactly there, on any machine at any
//! speed. Unset (as for every user), each check is one relaxed load.
//!
//! - `frame:N`: after frame N's files are written, before the run looks at
//!   its stop flag (a SIGTERM sent while halted stops the run after frame N).
//! - `write:TEXT`: in the middle of writing the first file whose name
//!   contains TEXT, with part of it in the temporary file and nothing under
//!   the final name yet.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

enum Halt {
    Frame(u32),
    Write(String),
}

fn armed() -> Option<&'static Halt> {
    static HALT: OnceLock<Option<Halt>> = OnceLock::new();
    HALT.get_or_init(|| {
        let v = std::env::var("WISP_TEST_HALT").ok()?;
        if let Some(n) = v.strip_prefix("frame:") {
            n.trim().parse().ok().map(Halt::Frame)
        } else {
            v.strip_prefix("write:").map(|t| Halt::Write(t.to_string()))
        }
    })
    .as_ref()
}

static FIRED: AtomicBool = AtomicBool::new(false);

fn halt() {
    if FIRED.swap(true, Ordering::SeqCst) {
        return;
    }
    #[cfg(unix)]
    // SAFETY: raise is async-signal-safe and takes no pointers.
    unsafe {
        libc::raise(libc::SIGSTOP);
    }
}

/// Frame `f` is done and its files are written.
pub(crate) fn frame_done(f: u32) {
    if let Some(Halt::Frame(n)) = armed() {
        if *n == f {
            halt();
        }
    }
}

/// Part of `path` is in its temporary file.
pub(crate) fn mid_write(path: &std::path::Path) {
    if let Some(Halt::Write(t)) = armed() {
        if path
            .file_name()
            .is_some_and(|n| n.to_string_lossy().contains(t.as_str()))
        {
            halt();
        }
    }
}
