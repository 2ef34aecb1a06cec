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
    pub gravity_s: f64,
    pub pairs: u64,
}

impl PathTiming {
    pub fn total(&self) -> f64 {
        self.density_s + self.force_s + self.gravity_s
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
/// field (its gradient comes out of the force pass), `gravity` self-gravity (minimum image
/// in the periodic box).
pub fn run(
    n: usize,
    mhd: bool,
    gravity: bool,
    repeats: usize,
    with_scalar: bool,
) -> Result<BenchReport> {
    let nx = (n as f64).cbrt().round().max(8.0) as usize;
    let (parts, mut params) = setup::lattice(nx, mhd, 1.0, 1.0)?;
    if gravity {
        params.gravity = Some(crate::params::GravityParams::default());
    }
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
        let (mut dens, mut force, mut grav) = (Vec::new(), Vec::new(), Vec::new());
        let mut pairs = 0;
        for _ in 0..repeats.max(1) {
            let before = sim.counters;
            sim.evaluate()?;
            dens.push(sim.counters.density_seconds - before.density_seconds);
            force.push(sim.counters.force_seconds - before.force_seconds);
            grav.push(sim.counters.gravity_seconds - before.gravity_seconds);
            pairs = sim.counters.pairs - before.pairs;
        }
        Ok(PathTiming {
            density_s: median(dens),
            force_s: median(force),
            gravity_s: median(grav),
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
        physics: match (mhd, gravity) {
            (false, false) => "hydro",
            (true, false) => "mhd",
            (false, true) => "hydro+gravity",
            (true, true) => "mhd+gravity",
        },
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

/// The CPU's model name and family, and the SIMD width this build's batches have: VMs
/// of one name differ in both, and the figures with them.
fn cpu_model() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |key: &str| {
        info.lines()
            .find(|l| l.starts_with(key))
            .and_then(|l| l.split(':').nth(1))
            .map(|m| m.trim().to_string())
    };
    let family = field("cpu family").map_or(String::new(), |f| format!(", family {f}"));
    format!(
        "{}{family}, batches of {} f64",
        field("model name").unwrap_or_else(|| "unknown CPU".into()),
        <lodestar_kernels::Simd as lodestar_kernels::Lane>::WIDTH
    )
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
                "  {name:6}: density {:.4} s, force {:.4} s, gravity {:.4} s -> {:.3e} particle-updates/s ({:.3e} per CPU-s), {:.3e} pairs/s\n",
                t.density_s,
                t.force_s,
                t.gravity_s,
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
            "density_s: {:.6e}\nforce_s: {:.6e}\ngravity_s: {:.6e}\ntree_s: {:.6e}\n",
            self.simd.density_s, self.simd.force_s, self.simd.gravity_s, self.tree_s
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

/// Cost of the gravity tree walk at one N, and of direct summation for comparison.
#[derive(Clone, Debug)]
pub struct GravityTiming {
    pub n: usize,
    /// median wall time of one tree-gravity pass
    pub tree_s: f64,
    /// direct summation for all N, extrapolated from `sampled` targets
    pub direct_s: f64,
    pub sampled: usize,
    /// softened pairs, point-mass pairs and multipole nodes evaluated per particle (SIMD
    /// lanes, padding included)
    pub pairs_per_particle: f64,
    pub points_per_particle: f64,
    pub nodes_per_particle: f64,
    /// nodes expanded about a walk's centre, per walk
    pub expanded_per_walk: f64,
}

/// Times the gravity pass on random uniform spheres of each size in `ns` (medians of
/// `repeats`), and direct summation on a sample of targets scaled to all N.
pub fn gravity(ns: &[usize], repeats: usize) -> Result<Vec<GravityTiming>> {
    use crate::gravity::{compute_gravity, direct_sum};
    use crate::params::GravityParams;
    use crate::particles::Active;
    use lodestar_kernels::Simd;
    let mut out = Vec::new();
    for &n in ns {
        let mut sim = crate::validate::gravity::g1_sphere(n, 1e-4)?;
        let mut tree = sim.tree().clone();
        let prm = GravityParams::default();
        let domain = sim.params.domain;
        let mut times = Vec::new();
        let mut stats = Default::default();
        for _ in 0..repeats.max(1) {
            let t0 = Instant::now();
            stats = compute_gravity::<Simd>(&mut sim.parts, &mut tree, &domain, &prm, Active::All);
            times.push(t0.elapsed().as_secs_f64());
        }
        let stats: crate::gravity::GravityStats = stats;
        let sampled = n.min(2000);
        let targets: Vec<usize> = (0..n).step_by(n / sampled).take(sampled).collect();
        let t0 = Instant::now();
        direct_sum(&sim.parts, &domain, &prm, &targets);
        let direct_s = t0.elapsed().as_secs_f64() * n as f64 / targets.len() as f64;
        out.push(GravityTiming {
            n,
            tree_s: median(times),
            direct_s,
            sampled: targets.len(),
            pairs_per_particle: stats.pairs as f64 / n as f64,
            points_per_particle: stats.points as f64 / n as f64,
            nodes_per_particle: stats.nodes as f64 / n as f64,
            expanded_per_walk: stats.expanded as f64 / stats.walks.max(1) as f64,
        });
    }
    Ok(out)
}

/// The gravity scaling table, then `key: value` lines.
pub fn render_gravity(rows: &[GravityTiming]) -> String {
    let threads = rayon::current_num_threads();
    let mut s = format!(
        "tree gravity (θ = 0.5, octupole, random uniform sphere): {threads} threads, {}\n",
        cpu_model()
    );
    s += "         N    tree [s]   µs/particle   / log2 N   direct [s] (extrapolated)   speed-up   softened pairs, point pairs, nodes per particle; nodes expanded per walk\n";
    for r in rows {
        let per = 1e6 * r.tree_s / r.n as f64;
        s += &format!(
            "{:>10} {:>11.4} {:>13.3} {:>10.4} {:>12.3} ({} targets) {:>10.1}   {:.0}, {:.0}, {:.0}; {:.0}\n",
            r.n,
            r.tree_s,
            per,
            per / (r.n as f64).log2(),
            r.direct_s,
            r.sampled,
            r.direct_s / r.tree_s,
            r.pairs_per_particle,
            r.points_per_particle,
            r.nodes_per_particle,
            r.expanded_per_walk
        );
    }
    for r in rows {
        s += &format!(
            "gravity_us_per_particle_{}: {:.6e}\ngravity_speedup_{}: {:.6e}\n",
            r.n,
            1e6 * r.tree_s / r.n as f64,
            r.n,
            r.direct_s / r.tree_s
        );
    }
    s += &format!("threads: {threads}\n");
    s
}
