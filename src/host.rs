//! Host memory for marker-sized arrays: a budget known before anything is
//! allocated, and fallible allocation, so that a scene too large for the
//! machine ends with an error naming the buffer, not an abort.
//!
//! Rust's `vec!` aborts the process when the allocator refuses; with an
//! address-space limit (`ulimit -v`) that is what a large scene would do.
//! Every host array whose length grows with the marker count goes through
//! [`try_vec`] (or [`try_with_capacity`]) instead, and executors check the
//! whole request against [`budget`] before their first allocation. Under
//! Linux's overcommit an allocation can succeed and still be killed later, so
//! the budget check is the guard that matters; fallible allocation catches
//! what the budget did not foresee.

use crate::error::{Result, WispError};

/// How much host memory a process may still use, and why that much.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Budget {
    pub bytes: u64,
    /// Where the figure comes from, in words.
    pub source: String,
}

/// The host memory this process may still allocate: the smaller of the
/// machine's available memory (`MemAvailable`) and what the address-space
/// limit (`ulimit -v`) leaves beside the process's current size. None where
/// neither is known (not Linux).
pub fn budget() -> Option<Budget> {
    let avail = meminfo_available();
    let room = address_space_room();
    match (avail, room) {
        (Some(a), Some((r, limit))) if r < a => Some(Budget {
            bytes: r,
            source: format!(
                "{} left under this process's address-space limit of {} (ulimit -v)",
                human(r),
                human(limit)
            ),
        }),
        (Some(a), _) => Some(Budget {
            bytes: a,
            source: format!("{} of memory available on this machine (MemAvailable)", human(a)),
        }),
        (None, Some((r, limit))) => Some(Budget {
            bytes: r,
            source: format!(
                "{} left under this process's address-space limit of {} (ulimit -v)",
                human(r),
                human(limit)
            ),
        }),
        (None, None) => None,
    }
}

fn meminfo_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// (bytes left, limit) under RLIMIT_AS, when a limit is set.
fn address_space_room() -> Option<(u64, u64)> {
    let limits = std::fs::read_to_string("/proc/self/limits").ok()?;
    let line = limits.lines().find(|l| l.starts_with("Max address space"))?;
    // "Max address space   <soft>   <hard>   bytes"
    let soft = line.trim_start_matches("Max address space").split_whitespace().next()?;
    let limit: u64 = soft.parse().ok()?; // "unlimited" does not parse: no limit
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let vm = status.lines().find(|l| l.starts_with("VmSize:"))?;
    let used = vm.split_whitespace().nth(1)?.parse::<u64>().ok()? * 1024;
    Some((limit.saturating_sub(used), limit))
}

/// Refuse `bytes` of host memory for `what` when the budget cannot hold them.
pub fn check(what: &str, bytes: u64) -> Result<()> {
    match budget() {
        Some(b) if bytes > b.bytes => Err(WispError::HostMemory {
            what: what.to_string(),
            needed: bytes,
            limit: b.source,
        }),
        _ => Ok(()),
    }
}

fn refused(what: &str, bytes: u64) -> WispError {
    WispError::HostMemory {
        what: what.to_string(),
        needed: bytes,
        limit: match budget() {
            Some(b) => format!("the allocator refused it ({})", b.source),
            None => "the allocator refused it".into(),
        },
    }
}

/// An empty vector with room for `n` elements, or an error naming `what`.
pub fn try_with_capacity<T>(what: &str, n: usize) -> Result<Vec<T>> {
    let bytes = (n as u64).saturating_mul(std::mem::size_of::<T>() as u64);
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| refused(what, bytes))?;
    Ok(v)
}

/// `vec![value; n]`, or an error naming `what` instead of an abort.
pub fn try_vec<T: Clone>(what: &str, n: usize, value: T) -> Result<Vec<T>> {
    let mut v = try_with_capacity(what, n)?;
    v.resize(n, value);
    Ok(v)
}

/// Bytes in binary units, as `wisp plan` prints them.
pub fn human(b: u64) -> String {
    if b >= 1 << 30 {
        format!("{:.2} GiB", b as f64 / (1u64 << 30) as f64)
    } else if b >= 1 << 20 {
        format!("{:.2} MiB", b as f64 / (1u64 << 20) as f64)
    } else if b >= 1 << 10 {
        format!("{:.1} KiB", b as f64 / 1024.0)
    } else {
        format!("{b} B")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_impossible_allocation_is_an_error_not_an_abort() {
        let e = try_vec::<u64>("test.huge", usize::MAX / 16, 0).unwrap_err();
        assert!(e.to_string().contains("test.huge"), "{e}");
        let v = try_vec("test.small", 5, 7u32).unwrap();
        assert_eq!(v, vec![7; 5]);
    }

    #[test]
    fn the_budget_refuses_more_than_it_holds() {
        // Linux always has /proc/meminfo: no budget there is a bug, not a skip.
        let b = match budget() {
            Some(b) => b,
            None if cfg!(target_os = "linux") => panic!("no host memory budget on Linux"),
            None => {
                eprintln!("the_budget_refuses_more_than_it_holds: SKIPPED (no budget off Linux)");
                return;
            }
        };
        assert!(b.bytes > 0);
        assert!(check("test.all", b.bytes.saturating_add(1 << 40)).is_err());
        assert!(check("test.none", 1).is_ok());
    }
}
