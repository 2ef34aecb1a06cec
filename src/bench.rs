//! `lodestar bench`: throughput of the density and force passes on a uniform lattice, for
//! the SIMD batches and the scalar reference in the same run (interface.md).

use crate::error::Result;
use crate::setup;
use crate::simulation::{KernelPath, Simulation};
use crate::snapshot::IntegratorState;
use std::time::Instant;

#[derive(Clone, Debug)]
pub struct PathTiming {
    pub density_s: f64,
    pub force_s: f64,
    pub pairs: u64,
}

impl PathTiming {
    pub fn total(&self) -> f64 {
        self.density_s + self.force_s
    }
}

#[derive(Clone, Debug)]
pub struct BenchReport {
    pub physics: &'static str,
    pub n: usize,
    pub threads: usize,
    pub repeats: usize,
    pub simd: PathTiming,
    pub scalar: Option<PathTiming>,
    pub tree_s: f64,
    pub bytes_per_particle: usize,
    pub neighbours_mean: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Times `repeats` density + force evaluations per kernel path (medians); `mhd` adds the
/// field (the density time then includes the field pass).
pub fn run(n: usize, mhd: bool, repeats: usize, with_scalar: bool) -> Result<BenchReport> {
    let nx = (n as f64).cbrt().round().max(8.0) as usize;
    let (parts, params) = setup::lattice(nx, mhd, 1.0, 1.0)?;
    let mut sim = Simulation::new(parts, params, IntegratorState::START);
    let t0 = Instant::now();
    sim.reorder();
    let tree_s = t0.elapsed().as_secs_f64();
    if mhd {
        sim.init_field()?;
    }
    sim.evaluate()?; // converge h once, as in a running simulation
    let mut time_path = |path: KernelPath| -> Result<PathTiming> {
        sim.kernels = path;
        let (mut dens, mut force) = (Vec::new(), Vec::new());
        let mut pairs = 0;
        for _ in 0..repeats.max(1) {
            let before = sim.counters;
            sim.evaluate()?;
            dens.push(sim.counters.density_seconds - before.density_seconds);
            force.push(sim.counters.force_seconds - before.force_seconds);
            pairs = sim.counters.pairs - before.pairs;
        }
        Ok(PathTiming {
            density_s: median(dens),
            force_s: median(force),
            pairs,
        })
    };
    let simd = time_path(KernelPath::Simd)?;
    let scalar = if with_scalar {
        Some(time_path(KernelPath::Scalar)?)
    } else {
        None
    };
    Ok(BenchReport {
        physics: if mhd { "mhd" } else { "hydro" },
        n: sim.parts.len(),
        threads: rayon::current_num_threads(),
        repeats,
        simd,
        scalar,
        tree_s,
        bytes_per_particle: sim.parts.bytes_per_particle(),
        neighbours_mean: sim.density_stats.neighbours_mean,
    })
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

impl BenchReport {
    /// Human-readable lines, then `key: value` lines for scripts.
    pub fn render(&self) -> String {
        let rate = |t: &PathTiming| self.n as f64 / t.total();
        let mut s = format!(
            "lattice {} benchmark: {} particles, {} threads, {} ({} repeats, medians)\n",
            self.physics,
            self.n,
            self.threads,
            cpu_model(),
            self.repeats
        );
        let line = |name: &str, t: &PathTiming| {
            format!(
                "  {name:6}: density {:.4} s, force {:.4} s -> {:.3e} particle-updates/s ({:.3e} per CPU-s), {:.3e} pairs/s\n",
                t.density_s,
                t.force_s,
                rate(t),
                rate(t) / self.threads as f64,
                t.pairs as f64 / t.force_s
            )
        };
        s += &line("simd", &self.simd);
        if let Some(sc) = &self.scalar {
            s += &line("scalar", sc);
            s += &format!(
                "  SIMD / scalar speed-up: {:.2}x\n",
                sc.total() / self.simd.total()
            );
        }
        s += &format!(
            "  tree build {:.4} s; mean neighbours {:.1}; {} bytes of particle state per particle\n",
            self.tree_s, self.neighbours_mean, self.bytes_per_particle
        );
        let r = rate(&self.simd);
        s += &format!("updates_per_s: {r:.6e}\n");
        s += &format!("updates_per_cpu_s: {:.6e}\n", r / self.threads as f64);
        s += &format!(
            "pairs_per_s: {:.6e}\n",
            self.simd.pairs as f64 / self.simd.force_s
        );
        s += &format!(
            "density_s: {:.6e}\nforce_s: {:.6e}\ntree_s: {:.6e}\n",
            self.simd.density_s, self.simd.force_s, self.tree_s
        );
        if let Some(sc) = &self.scalar {
            s += &format!("scalar_updates_per_s: {:.6e}\n", self.n as f64 / sc.total());
            s += &format!("simd_speedup: {:.4}\n", sc.total() / self.simd.total());
        }
        s += &format!(
            "threads: {}\nn: {}\nbytes_per_particle: {}\n",
            self.threads, self.n, self.bytes_per_particle
        );
        s
    }
}
