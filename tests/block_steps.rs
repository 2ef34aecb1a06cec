//! Individual block timesteps (tests.md U8, S5): derivatives from a partial active set equal
//! the all-active ones; block and global steps give the same Sod tube and free fall; the
//! neighbour limiter holds. (A sink forming with block steps, bitwise reproducible and
//! resumed exactly, is in reproducibility.rs.)
#![allow(clippy::needless_range_loop)]

use lodestar::analysis::riemann;
use lodestar::params::{Formalism, RunParams};
use lodestar::particles::{Active, Particles};
use lodestar::setup::gravity::SplitMix;
use lodestar::setup::{self, mhd, Lattice};
use lodestar::simulation::Simulation;
use lodestar::snapshot::IntegratorState;
use lodestar::validate::gravity::freefall_errors;

/// The derivatives U8 compares, with their tolerance relative to the largest magnitude.
fn derivatives(p: &Particles) -> Vec<(&'static str, Vec<f64>, f64)> {
    let mut out = Vec::new();
    for d in 0..3 {
        out.push(("acc", p.acc[d].clone(), 1e-4));
    }
    out.push(("du", p.du.clone(), 1e-5));
    out.push(("dalpha", p.dalpha.clone(), 1e-5));
    if p.mhd {
        for d in 0..3 {
            out.push(("dB/rho", p.dbrho[d].clone(), 1e-5));
        }
        out.push(("dpsi", p.dpsi.clone(), 1e-5));
    }
    out
}

/// U8: evaluates everything, then poisons every derivative and re-evaluates a random third
/// of the particles: the active ones get back their all-active derivatives, the others keep
/// the poison (they are neither computed nor overwritten).
fn partial_active_set_matches(mut sim: Simulation) {
    sim.evaluate().unwrap();
    let all = derivatives(&sim.parts);
    let p = &mut sim.parts;
    for a in p.acc.iter_mut().chain(p.dbrho.iter_mut()) {
        a.fill(f64::NAN);
    }
    for a in [&mut p.du, &mut p.dpsi, &mut p.dalpha] {
        a.fill(f64::NAN);
    }
    let mut rng = SplitMix::new(7);
    let active: Vec<bool> = (0..p.len()).map(|_| rng.uniform() < 0.3).collect();
    sim.evaluate_active(Active::Only(&active)).unwrap();
    for ((name, want, tol), (_, got, _)) in all.iter().zip(derivatives(&sim.parts)) {
        let scale = want.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-300);
        for i in 0..want.len() {
            if active[i] {
                let err = (got[i] - want[i]).abs() / scale;
                assert!(
                    err < *tol,
                    "{name} of particle {i}: {} vs {}",
                    got[i],
                    want[i]
                );
            } else {
                assert!(
                    got[i].is_nan(),
                    "{name} of inactive particle {i} was written"
                );
            }
        }
    }
}

#[test]
fn u8_partial_active_set_equals_all_active_mhd() {
    // Orszag–Tang (adiabatic, cleaning, both switches) with jittered positions and a ψ field
    let (mut parts, params) =
        mhd::orszag_tang(16, Lattice::Closepacked, 0.1, Formalism::AverageH).unwrap();
    let mut rng = SplitMix::new(3);
    let dx = 1.0 / 16.0;
    for i in 0..parts.len() {
        for d in 0..2 {
            parts.pos[d][i] += 0.2 * dx * (rng.uniform() - 0.5);
        }
        parts.psi[i] = 0.1 * (rng.uniform() - 0.5);
    }
    let mut sim = Simulation::new(parts, params, IntegratorState::START);
    sim.init_field().unwrap();
    partial_active_set_matches(sim);
}

#[test]
fn u8_partial_active_set_equals_all_active_gravity_and_sinks() {
    // a cold sphere falling onto a central sink: tree gravity, softening, the sink rule
    let (mut parts, params) = setup::gravity::sink_accretion(3000, 0.2, 0.05, 1.0, 1.0).unwrap();
    let mut rng = SplitMix::new(5);
    for i in 0..parts.len() {
        parts.u[i] *= 1.0 + rng.uniform();
    }
    partial_active_set_matches(Simulation::new(parts, params, IntegratorState::START));
}

/// Mean |ρ − ρ_exact| over |x| < 0.4 of a Sod tube at t = 0.2, and the particles.
fn sod_run(block: bool) -> (f64, Particles) {
    let gamma = 5.0 / 3.0;
    let (mut parts, mut params) =
        setup::sod(32, 16, Lattice::Closepacked, gamma, 0.2, 0.2).unwrap();
    params.integrator.block_steps = block;
    parts.alpha.fill(params.viscosity.alpha);
    let mut sim = Simulation::new(parts, params, IntegratorState::START);
    sim.advance_to(0.2).unwrap();
    let exact = riemann::sod(gamma);
    let p = sim.parts;
    let sel: Vec<usize> = (0..p.len()).filter(|&i| p.pos[0][i].abs() < 0.4).collect();
    let l1 = sel
        .iter()
        .map(|&i| (p.rho[i] - exact.sample(p.pos[0][i] / 0.2).rho).abs())
        .sum::<f64>()
        / sel.len() as f64;
    (l1, p)
}

/// S5 (Sod): the block-step tube differs from the global-step one by less than 10% of their
/// error against the exact solution (particle by particle, matched by id).
#[test]
fn s5_block_and_global_steps_agree_on_sod() {
    let (l1_global, g) = sod_run(false);
    let (l1_block, b) = sod_run(true);
    let mut by_id: Vec<(u64, f64)> = g.id.iter().cloned().zip(g.rho.iter().cloned()).collect();
    by_id.sort_unstable_by_key(|x| x.0);
    let sel: Vec<usize> = (0..b.len()).filter(|&i| b.pos[0][i].abs() < 0.4).collect();
    let diff = sel
        .iter()
        .map(|&i| {
            let k = by_id.binary_search_by_key(&b.id[i], |x| x.0).unwrap();
            (b.rho[i] - by_id[k].1).abs()
        })
        .sum::<f64>()
        / sel.len() as f64;
    println!("Sod nx 32: L1 global {l1_global:.4e}, block {l1_block:.4e}, between {diff:.4e}");
    assert!(
        diff < 0.1 * l1_global.min(l1_block),
        "L1 between runs {diff:e}"
    );
}

/// S5 (H4): the mass radii of block and global runs agree to 0.5% up to 0.9 t_ff (both
/// against the exact collapse is H4's test, at 10⁴ particles).
#[test]
fn s5_block_and_global_steps_agree_on_free_fall() {
    let times = [0.5, 0.75, 0.9];
    let global = freefall_errors(4000, &times, false).unwrap();
    let block = freefall_errors(4000, &times, true).unwrap();
    println!(
        "H4 4000: particle-updates global {} block {}",
        global.counters.particle_updates, block.counters.particle_updates
    );
    for (k, t) in times.iter().enumerate() {
        let (eg, eb) = (global.errors[k], block.errors[k]);
        println!("t/t_ff {t}: global {eg:+.4?} block {eb:+.4?}");
        for j in 0..3 {
            let between = (1.0 + eb[j]) / (1.0 + eg[j]) - 1.0;
            assert!(between.abs() < 5e-3, "radius {j} at {t}: {between:e}");
        }
    }
}

/// After a block that holds a sink (so the steps span many bins), no two neighbours'
/// steps differ by more than the limiter's factor 4; without the limiter they do.
#[test]
fn neighbour_limiter_keeps_neighbours_within_a_factor_4() {
    let spread = |limiter: bool| {
        let (parts, mut params): (Particles, RunParams) =
            setup::gravity::sink_accretion(3000, 0.2, 0.05, 1.0, 1.0).unwrap();
        params.integrator.block_steps = true;
        params.integrator.neighbour_limiter = limiter;
        params.integrator.dt_max = 0.05;
        let mut sim = Simulation::new(parts, params, IntegratorState::START);
        sim.advance_to(0.2).unwrap();
        sim.reorder();
        let p = &sim.parts;
        let mut worst = 1.0f64;
        for a in 0..p.len() {
            for b in 0..p.len() {
                let r2: f64 = (0..3).map(|d| (p.pos[d][a] - p.pos[d][b]).powi(2)).sum();
                if r2 < (2.0 * p.h[a].max(p.h[b])).powi(2) {
                    worst = worst.max(p.dt[a] / p.dt[b]);
                }
            }
        }
        let bins = p.dt.iter().fold(1.0f64, |m, &dt| m.max(0.05 / dt)).log2();
        (worst, bins)
    };
    let (with, bins) = spread(true);
    let (without, _) = spread(false);
    println!("neighbour step ratio: {with} with the limiter ({bins} bins), {without} without");
    assert!(bins >= 4.0, "the run should span several bins: {bins}");
    assert!(with <= 4.0, "neighbours' steps differ by {with}");
    assert!(
        without > 4.0,
        "without the limiter the test shows nothing: {without}"
    );
}
