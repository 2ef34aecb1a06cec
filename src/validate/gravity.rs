//! `lodestar validate gravity`: tests.md G1, H3, H4, S3, S5 and P1 at their full sizes, and
//! the measurements the CI tests share at reduced sizes. The suite's runs are kept on disk as
//! they end ([`kept`]), so a suite run again after an interruption redoes only the rest.

use super::Report;
use crate::diagnostics::totals;
use crate::error::{Error, Result};
use crate::gravity::{compute_gravity, direct_sum};
use crate::params::{Formalism, GravityBoundary, GravityParams};
use crate::particles::{Active, Particles};
use crate::setup::gravity::{cylinder, evrard, freefall, gravity_sphere, Cylinder};
use crate::setup::Lattice;
use crate::simulation::{Counters, Simulation};
use crate::snapshot::{write_atomic, IntegratorState};
use lodestar_kernels::Simd;
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use std::path::Path;

/// The boundary of the open-space problems (no periodic box, so either gives the same).
const OPEN: GravityBoundary = GravityBoundary::MinimumImage;

/// The default gravity at opening angle θ, in open space.
fn open(theta: f64) -> GravityParams {
    GravityParams {
        theta,
        boundary: OPEN,
        ..GravityParams::default()
    }
}

/// A finished run as kept on disk: what made it and what it gave.
#[derive(Serialize, Deserialize)]
struct Kept<T> {
    inputs: String,
    result: T,
}

/// What `run` gives, kept as `dir/NAME.toml` once it has ended. Where that file already holds
/// a result made from the same `inputs` (a description of the run, to which the version is
/// added), it is read back instead and `run` is not called: so `validate gravity` run again
/// after an interruption redoes only the runs it had not finished (each takes seconds to a
/// few minutes; one cut short starts afresh). A file from other inputs, or one that does not
/// read, is replaced. Floats are written as the shortest decimal that reads back to the same
/// bits, so a kept result is the result.
pub fn kept<T: Serialize + DeserializeOwned>(
    dir: &Path,
    name: &str,
    inputs: &str,
    run: impl FnOnce() -> Result<T>,
) -> Result<T> {
    let path = dir.join(format!("{name}.toml"));
    let inputs = format!("lodestar {}: {inputs}", env!("CARGO_PKG_VERSION"));
    if let Ok(text) = std::fs::read_to_string(&path) {
        if let Ok(k) = toml::from_str::<Kept<T>>(&text) {
            if k.inputs == inputs {
                println!("kept {}", path.display());
                return Ok(k.result);
            }
        }
    }
    println!("running {name} ({inputs})");
    let result = run()?;
    let k = Kept { inputs, result };
    let text = toml::to_string(&k)
        .map_err(|e| Error::Usage(format!("{}: cannot write the result: {e}", path.display())))?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    write_atomic(&path, text.as_bytes())?;
    Ok(k.result)
}

/// The G1 figures at one opening angle.
#[derive(Clone, Copy, Debug)]
pub struct TreeErrors {
    /// largest per-particle |a_tree − a_direct|/|a_direct|
    pub max: f64,
    /// RMS of the same
    pub rms: f64,
    /// |Σ m Φ_tree − Σ m Φ_direct| / |Σ m Φ_direct|
    pub potential: f64,
}

/// A G1 sphere: `n` random particles in the unit sphere with converged densities and ζ.
pub fn g1_sphere(n: usize, density_tol: f64) -> Result<Simulation> {
    let (p, mut params) = gravity_sphere(n, 7, 1.0, 1.0)?;
    params.density.tol = density_tol;
    let mut sim = Simulation::new(p, params, IntegratorState::START);
    sim.density()?;
    Ok(sim)
}

/// Self-gravity of the gas alone at opening angle θ with `boundary` (minimum image or
/// isolated in a periodic box): accelerations and potentials.
pub fn tree_gravity(sim: &mut Simulation, prm: &GravityParams) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut tree = sim.tree().clone();
    let p = &mut sim.parts;
    for d in 0..3 {
        p.acc[d].fill(0.0);
    }
    compute_gravity::<Simd>(p, &mut tree, &sim.params.domain, prm, Active::All);
    let acc = (0..p.len())
        .map(|i| [p.acc[0][i], p.acc[1][i], p.acc[2][i]])
        .collect();
    (acc, p.gpot.clone())
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// The tree at θ against the direct sum for the particles `targets`.
pub fn tree_errors(sim: &mut Simulation, prm: &GravityParams, targets: &[usize]) -> TreeErrors {
    let (acc, phi) = tree_gravity(sim, prm);
    let exact = direct_sum(&sim.parts, &sim.params.domain, prm, targets);
    let mut errs = Vec::with_capacity(targets.len());
    let (mut pot, mut pot_exact) = (0.0, 0.0);
    for (&i, (a, f)) in targets.iter().zip(&exact) {
        let diff = [acc[i][0] - a[0], acc[i][1] - a[1], acc[i][2] - a[2]];
        errs.push(norm(diff) / norm(*a));
        pot += sim.parts.mass[i] * phi[i];
        pot_exact += sim.parts.mass[i] * f;
    }
    TreeErrors {
        max: errs.iter().cloned().fold(0.0, f64::max),
        rms: (errs.iter().map(|x| x * x).sum::<f64>() / errs.len().max(1) as f64).sqrt(),
        potential: (pot - pot_exact).abs() / pot_exact.abs(),
    }
}

/// Radii enclosing the mass fractions `fractions`, about the centre of mass.
pub fn mass_radii(p: &Particles, fractions: &[f64]) -> Vec<f64> {
    let mtot: f64 = p.mass.iter().sum();
    let com: [f64; 3] =
        std::array::from_fn(|d| (0..p.len()).map(|i| p.mass[i] * p.pos[d][i]).sum::<f64>() / mtot);
    let mut r: Vec<(f64, f64)> = (0..p.len())
        .map(|i| {
            let r2: f64 = (0..3).map(|d| (p.pos[d][i] - com[d]).powi(2)).sum();
            (r2.sqrt(), p.mass[i])
        })
        .collect();
    r.sort_by(|a, b| a.0.total_cmp(&b.0));
    fractions
        .iter()
        .map(|f| {
            let mut m = 0.0;
            r.iter()
                .find(|(_, mi)| {
                    m += mi;
                    m >= f * mtot
                })
                .map_or(r[r.len() - 1].0, |x| x.0)
        })
        .collect()
}

/// r/r0 of a pressure-free shell at t/t_ff: r/r0 = cos²ζ with t/t_ff = (ζ + ½ sin 2ζ)/(π/2).
pub fn freefall_radius(t_over_tff: f64) -> f64 {
    let target = t_over_tff * std::f64::consts::FRAC_PI_2;
    let (mut lo, mut hi) = (0.0, std::f64::consts::FRAC_PI_2);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if mid + 0.5 * (2.0 * mid).sin() < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo.cos().powi(2)
}

/// Free-fall time of a lattice sphere from its measured density: the mean SPH density
/// inside r < 0.5 (a lattice cut to a sphere holds M = 1 at a density that differs from
/// 3/(4π) by O(Δx/R)). Needs converged densities.
pub fn measured_free_fall_time(p: &Particles) -> f64 {
    let inner: Vec<f64> = (0..p.len())
        .filter(|&i| (0..3).map(|d| p.pos[d][i].powi(2)).sum::<f64>() < 0.25)
        .map(|i| p.rho[i])
        .collect();
    let rho = inner.iter().sum::<f64>() / inner.len().max(1) as f64;
    (3.0 * std::f64::consts::PI / (32.0 * rho)).sqrt()
}

/// What an H4 run gives: the errors of the 10%, 50%, 90% mass radii against the exact
/// collapse at each t/t_ff, and the work and wall time it took.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FreefallRun {
    pub errors: Vec<[f64; 3]>,
    pub counters: Counters,
    pub wall_seconds: f64,
}

/// H4 with global or individual block steps (`block`), sampled at each t/t_ff of `times`.
pub fn freefall_errors(n: usize, times: &[f64], block: bool) -> Result<FreefallRun> {
    let (mut p, mut params) = freefall(n, Lattice::Cubic, None, 1.0, 1.0)?;
    p.alpha.fill(params.viscosity.alpha);
    params.integrator.block_steps = block;
    let wall = std::time::Instant::now();
    let mut sim = Simulation::new(p, params, IntegratorState::START);
    sim.density()?;
    let t_ff = measured_free_fall_time(&sim.parts);
    let fractions = [0.1, 0.5, 0.9];
    let r0 = mass_radii(&sim.parts, &fractions);
    let mut out = Vec::new();
    for &t in times {
        sim.advance_to(t * t_ff)?;
        let r = mass_radii(&sim.parts, &fractions);
        let exact = freefall_radius(t);
        out.push(std::array::from_fn(|k| r[k] / r0[k] / exact - 1.0));
    }
    Ok(FreefallRun {
        errors: out,
        counters: sim.counters,
        wall_seconds: wall.elapsed().as_secs_f64(),
    })
}

/// H3 figures: the largest relative drift of the total energy up to t_end, the initial
/// potential energy, the times of the kinetic and thermal maxima (sampled every 0.05), and
/// (E_kin, E_th, E_pot) at t = 0.9 if the run gets there; the setup's particle count.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvrardFigures {
    pub particles: usize,
    pub drift: f64,
    pub w0: f64,
    pub t_kinetic_peak: f64,
    pub t_thermal_peak: f64,
    pub at_0_9: Option<[f64; 3]>,
}

/// (E_kin, E_th, E_pot) of the Evrard collapse at t = 0.9, near the kinetic maximum, from the
/// independent 1D spherical Lagrangian solution `scripts/evrard_reference.py --shells 2000`
/// (1 000 shells agree to 1.2% in E_kin, 0.6% in E_th and E_pot).
pub const EVRARD_1D_AT_0_9: [f64; 3] = [0.44493, 0.91136, -1.97287];

impl EvrardFigures {
    /// The relative errors of (E_kin, E_th, E_pot) at t = 0.9 against [`EVRARD_1D_AT_0_9`].
    pub fn errors_at_0_9(&self) -> Option<[f64; 3]> {
        self.at_0_9
            .map(|e| std::array::from_fn(|k| e[k] / EVRARD_1D_AT_0_9[k] - 1.0))
    }
}

pub fn evrard_figures(n: usize, t_end: f64) -> Result<EvrardFigures> {
    let (mut p, params) = evrard(n, Lattice::Cubic, t_end, 0.1)?;
    p.alpha.fill(params.viscosity.alpha);
    let mut sim = Simulation::new(p, params, IntegratorState::START);
    sim.evaluate()?;
    let t0 = totals(&sim.parts, &sim.params);
    let mut f = EvrardFigures {
        particles: sim.parts.len(),
        drift: 0.0,
        w0: t0.epot,
        t_kinetic_peak: 0.0,
        t_thermal_peak: 0.0,
        at_0_9: None,
    };
    let (mut kin, mut th) = (0.0, 0.0);
    let samples = (t_end / 0.05).round() as usize;
    for k in 1..=samples {
        sim.advance_to(t_end * k as f64 / samples as f64)?;
        let t = totals(&sim.parts, &sim.params);
        f.drift = f.drift.max(((t.etot - t0.etot) / t0.etot).abs());
        if t.ekin > kin {
            (kin, f.t_kinetic_peak) = (t.ekin, sim.state.time);
        }
        if t.etherm > th {
            (th, f.t_thermal_peak) = (t.etherm, sim.state.time);
        }
        if (sim.state.time - 0.9).abs() < 1e-9 {
            f.at_0_9 = Some([t.ekin, t.etherm, t.epot]);
        }
    }
    Ok(f)
}

/// What an S3 run gives: the formation time of the first sink in units of the measured t_ff
/// (NaN if none by 1.02 t_ff), the mass error at 1.05 t_ff, and the work and wall time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SinkFormation {
    pub t_form: f64,
    pub mass_error: f64,
    pub counters: Counters,
    pub wall_seconds: f64,
}

/// S3 with global or block steps.
pub fn sink_formation(n: usize, block: bool) -> Result<SinkFormation> {
    let wall = std::time::Instant::now();
    let (mut p, mut params) = freefall(n, Lattice::Cubic, Some(1e4), 1.0, 1.0)?;
    p.alpha.fill(params.viscosity.alpha);
    params.integrator.block_steps = block;
    let mut sim = Simulation::new(p, params, IntegratorState::START);
    sim.density()?;
    let t_ff = measured_free_fall_time(&sim.parts);
    let m0: f64 = sim.parts.mass.iter().sum();
    while sim.parts.sinks.is_empty() && sim.state.time < 1.02 * t_ff {
        let target = sim.state.time + 0.01 * t_ff;
        sim.advance_to(target)?;
    }
    let t_form = sim
        .parts
        .sinks
        .t_form
        .first()
        .map_or(f64::NAN, |t| t / t_ff);
    sim.advance_to(1.05 * t_ff)?;
    let p = &sim.parts;
    let m1 = p.mass.iter().sum::<f64>() + p.sinks.mass.iter().sum::<f64>();
    Ok(SinkFormation {
        t_form,
        mass_error: (m1 - m0).abs(),
        counters: sim.counters,
        wall_seconds: wall.elapsed().as_secs_f64(),
    })
}

/// One sample of a cylinder run (tests.md P1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CylinderSample {
    pub time: f64,
    /// total energy of the gas and the sinks, as in the log (the paper's Fig. 2)
    pub etot: f64,
    /// `etot` plus the energy that accretion has taken out of that sum: a sink conserves the
    /// mass and momentum it swallows, not the energy, so each accreted particle's energy
    /// relative to its sink, m (½|Δv|² + u − G M/|Δx|), leaves the sum with it (a bound
    /// particle's is negative, so `etot` steps up); this is what dissipation alone changes
    pub etot_with_accreted: f64,
    /// |total linear momentum| of the gas and the sinks
    pub momentum: f64,
    pub emag: f64,
    pub v_max: f64,
}

/// The cylinder `c` (tests.md P1) in `n` particles, sampled every `dt` to `t_end`, or until
/// the total energy passes `stop_above` (a standard-form run slows to a crawl once it blows
/// up), with individual block steps (the paper's, and `setup cylinder`'s default). The
/// cylinder is isothermal, so every accreted particle had the same u.
pub fn cylinder_history(
    n: usize,
    c: &Cylinder,
    t_end: f64,
    dt: f64,
    stop_above: f64,
) -> Result<Vec<CylinderSample>> {
    let (p, mut params) = cylinder(n, c, t_end, dt)?;
    params.integrator.block_steps = true;
    let mut sim = crate::setup::start(p, params)?;
    let u = sim.parts.u[0];
    let mut accreted_energy = 0.0;
    let mut samples = Vec::new();
    let samples_wanted = (t_end / dt).round() as usize;
    for k in 0..=samples_wanted {
        if k > 0 {
            sim.advance_to(t_end * k as f64 / samples_wanted as f64)?;
        }
        for a in sim.accretions.drain(..) {
            let s = sim.parts.sinks.id.iter().position(|&id| id == a.sink_id);
            let sink_mass = s.map_or(0.0, |s| sim.parts.sinks.mass[s]);
            accreted_energy += a.mass * (0.5 * norm(a.dv).powi(2) + u - sink_mass / norm(a.dx));
        }
        let t = totals(&sim.parts, &sim.params);
        samples.push(CylinderSample {
            time: sim.state.time,
            etot: t.etot,
            etot_with_accreted: t.etot + accreted_energy,
            momentum: norm(t.momentum),
            emag: t.emag,
            v_max: t.v_max,
        });
        if t.etot > stop_above {
            break;
        }
    }
    Ok(samples)
}

/// The figures of P1's contrast from an average-h and a standard history
/// ([`cylinder_history`], the standard one stopped once its energy passes 0).
#[derive(Clone, Copy, Debug)]
pub struct CylinderContrast {
    /// the standard run's last sample: where its total energy passed 0, if it did
    pub standard_end: CylinderSample,
    /// |E_avg / E_std − 1| at the sample at the time asked
    pub split: f64,
    /// the largest total energy of the average-h run
    pub average_etot_max: f64,
    /// the largest rise of the average-h run's E_tot + accreted energy between samples,
    /// in units of |E_tot(0)|
    pub average_rise: f64,
    /// the largest |total momentum| of each run (average-h, standard)
    pub momentum_max: [f64; 2],
}

/// [`CylinderContrast`] of `average` and `standard`, their energies compared at `t_split`.
pub fn cylinder_contrast(
    average: &[CylinderSample],
    standard: &[CylinderSample],
    t_split: f64,
) -> CylinderContrast {
    let etot_at = |run: &[CylinderSample]| {
        run.iter()
            .find(|s| (s.time - t_split).abs() < 1e-9)
            .map_or(f64::NAN, |s| s.etot)
    };
    let e0 = average[0].etot.abs();
    let momentum_max = |run: &[CylinderSample]| run.iter().map(|s| s.momentum).fold(0.0, f64::max);
    CylinderContrast {
        standard_end: standard[standard.len() - 1],
        split: (etot_at(average) / etot_at(standard) - 1.0).abs(),
        average_etot_max: average.iter().map(|s| s.etot).fold(f64::MIN, f64::max),
        average_rise: average
            .windows(2)
            .map(|w| (w[1].etot_with_accreted - w[0].etot_with_accreted) / e0)
            .fold(f64::MIN, f64::max),
        momentum_max: [momentum_max(average), momentum_max(standard)],
    }
}

/// Runs G1 (10³ and 10⁵ particles, θ = 0.3–1), H4 (10⁴), H3 (10⁴ to t = 3), S3 (4000) and S5
/// (H4 and S3 again with block steps, with the work each scheme took) and P1's contrast of
/// the two formalisms (16 000 particles to t = 10), printing each figure beside its target;
/// `quick` takes a tenth of the particles (P1: 8000 to t = 4.25). Each run that evolves is
/// kept in `out/gravity/` as it ends ([`kept`]), and read back when the suite is run again.
pub fn gravity(out: &Path, quick: bool) -> Result<Report> {
    let dir = out.join("gravity");
    let s3 = |n: usize, block: bool| {
        let steps = if block { "block" } else { "global" };
        kept(
            &dir,
            &format!("s3_{n}_{steps}"),
            &format!("S3 n {n}, {steps} steps"),
            || sink_formation(n, block),
        )
    };
    let scale = |n: usize| if quick { n / 10 } else { n };
    let mut r = Report::default();
    let show = |r: &Report, from: usize| print!("{}", r.tail(from).render());

    let from = r.checks.len();
    for n in [1000, scale(100_000)] {
        let mut sim = g1_sphere(n, 1e-4)?;
        let targets: Vec<usize> = (0..sim.parts.len()).step_by((n / 1000).max(1)).collect();
        let e0 = tree_errors(&mut sim, &open(0.0), &targets);
        r.add(
            format!("G1 N {n}, θ 0: max force error"),
            e0.max,
            "< 1e-12 (direct sum)",
            e0.max < 1e-12,
        );
        let mut last = 0.0;
        for theta in [0.3, 0.5, 0.7, 1.0] {
            let e = tree_errors(&mut sim, &open(theta), &targets);
            let label = |what: &str| format!("G1 N {n}, θ {theta}: {what}");
            if theta == 0.5 {
                r.add(label("max force error"), e.max, "≤ 1e-2", e.max <= 1e-2);
                r.add(label("RMS force error"), e.rms, "≤ 1e-3", e.rms <= 1e-3);
                r.add(
                    label("potential error"),
                    e.potential,
                    "≤ 5.2e-4",
                    e.potential <= 5.2e-4,
                );
            } else {
                // a node is also opened when it lies within 2h of the group (softening), which
                // at θ = 1 implies θ's own test (size < d) and at N = 1000 (h ≈ 0.2) decides
                // the same walk as θ = 0.7: the error cannot fall with θ, but it may stay
                r.add(
                    label("RMS force error"),
                    e.rms,
                    "does not fall with θ",
                    e.rms >= last,
                );
            }
            last = e.rms;
        }
    }
    show(&r, from);

    let from = r.checks.len();
    // one H4 collapse with each kind of step, sampled for H4 (to 0.9 t_ff) and S5 (to 0.95)
    let times = [0.25, 0.5, 0.75, 0.9, 0.95];
    let n_h4 = scale(10_000).max(1000);
    let h4 = |block: bool| {
        let steps = if block { "block" } else { "global" };
        kept(
            &dir,
            &format!("h4_{n_h4}_{steps}"),
            &format!("H4 n {n_h4} to {times:?} t_ff, {steps} steps"),
            || freefall_errors(n_h4, &times, block),
        )
    };
    let global = h4(false)?;
    for (t, errs) in times.iter().zip(&global.errors).filter(|(t, _)| **t <= 0.9) {
        let tol = if *t > 0.8 { 0.03 } else { 0.01 };
        for (f, &e) in [0.1, 0.5, 0.9].iter().zip(errs) {
            r.add(
                format!("H4 N {n_h4}, t/t_ff {t}: r{:.0}% error", 100.0 * f),
                e,
                format!("|·| ≤ {tol}"),
                e.abs() <= tol,
            );
        }
    }
    show(&r, from);

    let from = r.checks.len();
    let n = scale(10_000).max(1000);
    let ev = kept(
        &dir,
        &format!("h3_{n}"),
        &format!("H3 n {n} to t 3"),
        || evrard_figures(n, 3.0),
    )?;
    r.add(
        format!("H3 N {n}: max |ΔE/E| to t = 3"),
        ev.drift,
        "≤ 0.01",
        ev.drift <= 0.01,
    );
    r.add(
        format!("H3 N {n}: W0"),
        ev.w0,
        "−0.6667 (softened: a little above)",
        true,
    );
    r.add(
        format!("H3 N {n}: t of the kinetic maximum"),
        ev.t_kinetic_peak,
        "≈ 0.9",
        (0.7..=1.1).contains(&ev.t_kinetic_peak),
    );
    r.add(
        format!("H3 N {n}: t of the thermal maximum"),
        ev.t_thermal_peak,
        "≈ 1.1",
        (0.9..=1.3).contains(&ev.t_thermal_peak),
    );
    // SPH converges to the 1D solution at about first order in h (docs/validation.md, H3):
    // these are reported, not held to a tolerance
    let errors = ev.errors_at_0_9().expect("the run passes t = 0.9");
    for (name, e) in ["E_kin", "E_th", "E_pot"].iter().zip(errors) {
        r.add(
            format!("H3 N {n}: {name}(0.9) against the 1D reference, relative"),
            e,
            "→ 0 as h (1e4: −0.29, −0.21, −0.16; 1e5: −0.12, −0.07, −0.06)",
            true,
        );
    }
    show(&r, from);

    let from = r.checks.len();
    let n = scale(4000).max(1000);
    let SinkFormation {
        t_form,
        mass_error: dm,
        ..
    } = s3(n, false)?;
    r.add(
        format!("S3 N {n}: sink formation t/t_ff"),
        t_form,
        "[0.99, 1.005]",
        (0.99..=1.005).contains(&t_form),
    );
    r.add(
        format!("S3 N {n}: mass error at 1.05 t_ff"),
        dm,
        "< 1e-12",
        dm < 1e-12,
    );
    show(&r, from);
    let from = r.checks.len();
    let blocks = h4(true)?;
    let worst = global
        .errors
        .iter()
        .zip(&blocks.errors)
        .flat_map(|(g, b)| (0..3).map(move |k| ((1.0 + b[k]) / (1.0 + g[k]) - 1.0).abs()))
        .fold(0.0f64, f64::max);
    r.add(
        format!("S5 H4 N {n_h4}: block vs global radii to 0.95 t_ff"),
        worst,
        "≤ 0.005",
        worst <= 5e-3,
    );
    // the work of both schemes: particle-updates and wall time, global over block
    let work =
        |r: &mut Report, what: String, g: (&Counters, f64), b: (&Counters, f64), min: f64| {
            let updates = |c: &Counters| c.particle_updates as f64;
            let ratio = updates(g.0) / updates(b.0);
            r.add(
                format!(
                    "{what}: updates global/block ({:.3e} in {:.1} s / {:.3e} in {:.1} s)",
                    updates(g.0),
                    g.1,
                    updates(b.0),
                    b.1
                ),
                ratio,
                format!("≥ {min}"),
                ratio >= min,
            );
        };
    work(
        &mut r,
        format!("H4 N {n_h4} to 0.95 t_ff"),
        (&global.counters, global.wall_seconds),
        (&blocks.counters, blocks.wall_seconds),
        3.0,
    );
    let n = scale(4000).max(1000);
    let (g, b) = (s3(n, false)?, s3(n, true)?);
    work(
        &mut r,
        format!("S3 N {n} to 1.05 t_ff"),
        (&g.counters, g.wall_seconds),
        (&b.counters, b.wall_seconds),
        1.0,
    );
    r.add(
        format!("S3 N {n} block steps: sink formation t/t_ff"),
        b.t_form,
        "[0.99, 1.005]",
        (0.99..=1.005).contains(&b.t_form),
    );
    show(&r, from);

    // P1, the paper's contrast (§4.1), without self-gravity and in open space
    // (docs/validation.md, P1)
    let from = r.checks.len();
    let (n, t_end) = if quick { (8000, 4.25) } else { (16_000, 10.0) };
    let run = |formalism: Formalism| {
        kept(
            &dir,
            &format!("p1_{n}_{}", formalism.name()),
            &format!(
                "P1 n {n}, {}, sink only, to t {t_end} or E_tot > 0",
                formalism.name()
            ),
            || cylinder_history(n, &Cylinder::sink_only(formalism), t_end, 0.05, 0.0),
        )
    };
    let (average, standard) = (run(Formalism::AverageH)?, run(Formalism::Standard)?);
    let c = cylinder_contrast(&average, &standard, 2.0);
    r.add(
        format!("P1 N {n} standard: t when E_tot passes 0"),
        c.standard_end.time,
        format!("< {t_end} (the paper: ≈ 4.5)"),
        c.standard_end.etot > 0.0 && c.standard_end.time < t_end - 1e-9,
    );
    r.add(
        format!("P1 N {n}: |E_avg/E_std − 1| at t = 2"),
        c.split,
        "< 0.03",
        c.split < 0.03,
    );
    r.add(
        format!("P1 N {n} average-h: max E_tot to t = {t_end}"),
        c.average_etot_max,
        "< 0",
        c.average_etot_max < 0.0,
    );
    r.add(
        format!("P1 N {n} average-h: largest rise of E_tot + accreted per 0.05, /|E0|"),
        c.average_rise,
        "< 1e-3",
        c.average_rise < 1e-3,
    );
    let p_max = c.momentum_max[0].max(c.momentum_max[1]);
    r.add(
        format!("P1 N {n}: max |P| (gas Σ m|v| ≈ 4)"),
        p_max,
        "< 1e-2",
        p_max < 1e-2,
    );
    show(&r, from);
    Ok(r)
}
