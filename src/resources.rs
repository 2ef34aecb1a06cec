//! The memory a job needs, checked before it is allocated: a setup, a snapshot or a run too
//! large for the machine stops with a clear error instead of being killed mid-way.

use crate::error::{Error, Result};

/// Bytes of particle state per particle: 8 each for the 40-odd f64 arrays of an MHD run
/// with self-gravity (`Particles::bytes_per_particle` gives 337), rounded up.
pub const STATE_BYTES: u64 = 400;

/// Bytes per particle that a running simulation holds in all (the state, the tree, the
/// step phases, the pair loops' caches): 1 350 measured (resident set of a 2.1e5-particle
/// MHD collapse with self-gravity, a sink and block steps), rounded up.
pub const RUN_BYTES: u64 = 1600;

/// Memory this process may still take: MemAvailable of /proc/meminfo, or the cgroup's
/// limit where lower; `None` where neither is readable (the check is then skipped).
pub fn available_bytes() -> Option<u64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok().and_then(|s| {
        s.lines()
            .find_map(|l| l.strip_prefix("MemAvailable:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
            .map(|kb| kb * 1024)
    });
    let cgroup = std::fs::read_to_string("/sys/fs/cgroup/memory.max")
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok())
        .and_then(|limit| {
            let used = std::fs::read_to_string("/sys/fs/cgroup/memory.current").ok()?;
            Some(limit.saturating_sub(used.trim().parse::<u64>().ok()?))
        });
    match (meminfo, cgroup) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// Refuses `what` when `n` particles at `bytes_each`, less the `held` bytes already
/// allocated for them, exceed `available` bytes.
pub fn ensure_fits(
    what: &str,
    n: u64,
    bytes_each: u64,
    held: u64,
    available: Option<u64>,
) -> Result<()> {
    let total = n.saturating_mul(bytes_each);
    match available {
        Some(free) if total.saturating_sub(held) > free => {
            let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
            Err(Error::Memory(format!(
                "{what} needs about {:.1} GiB ({n} particles at {bytes_each} bytes), but {:.1} GiB of memory is available: use fewer particles or a machine with more memory",
                gib(total),
                gib(free + held)
            )))
        }
        _ => Ok(()),
    }
}

/// [`ensure_fits`] against this machine's available memory.
pub fn ensure_memory(what: &str, n: u64, bytes_each: u64, held: u64) -> Result<()> {
    ensure_fits(what, n, bytes_each, held, available_bytes())
}

/// Refuses to `action` (setting up, running) a simulation of `n` particles whose state is
/// already held, where the rest of what a run holds does not fit.
pub fn ensure_simulation_fits(action: &str, n: usize) -> Result<()> {
    let n = n as u64;
    ensure_memory(
        &format!("{action} {n} particles"),
        n,
        RUN_BYTES,
        n * STATE_BYTES,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_what_does_not_fit_and_names_the_sizes() {
        let gib = 1u64 << 30;
        assert!(ensure_fits("a lattice", 500_000, RUN_BYTES, 0, Some(gib)).is_ok());
        let e = ensure_fits("a lattice", 10_000_000, RUN_BYTES, 0, Some(gib)).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("a lattice") && msg.contains("10000000 particles"),
            "{msg}"
        );
        assert!(msg.contains("14.9 GiB") && msg.contains("1.0 GiB"), "{msg}");
        // what is already held counts as available to the same job
        let held = 10_000_000 * STATE_BYTES;
        let fits = ensure_fits("a run", 10_000_000, RUN_BYTES, held, Some(12 * gib));
        assert!(fits.is_ok());
        // unknown memory: no check; and no overflow for absurd counts
        assert!(ensure_fits("x", u64::MAX, RUN_BYTES, 0, None).is_ok());
        assert!(ensure_fits("x", u64::MAX, RUN_BYTES, 0, Some(gib)).is_err());
    }

    #[test]
    fn this_machine_reports_its_memory() {
        if std::path::Path::new("/proc/meminfo").exists() {
            assert!(available_bytes().is_some_and(|b| b > 0));
        }
    }
}
