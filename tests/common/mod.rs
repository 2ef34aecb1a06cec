//! Helpers shared by the integration tests.
#![allow(dead_code, clippy::needless_range_loop)]

use lodestar::params::RunParams;
use lodestar::particles::Particles;
use lodestar::setup::{adiabatic_params, fill_lattice, Lattice};
use lodestar::simulation::Simulation;
use lodestar::snapshot::IntegratorState;

pub const TAU: f64 = 2.0 * std::f64::consts::PI;

/// nx³ cubic lattice of density rho0 in the periodic unit box with the given (v, u) field.
pub fn lattice_sim(
    nx: usize,
    rho0: f64,
    state: impl Fn([f64; 3]) -> ([f64; 3], f64),
    tweak: impl FnOnce(&mut RunParams),
) -> Simulation {
    lattice_sim_on(Lattice::Cubic, nx, rho0, state, tweak)
}

/// `cells`³ cells of a `kind` lattice (one site each, two on bcc, …) of density rho0 filling
/// the periodic unit box exactly, with the given (v, u) field.
pub fn lattice_sim_on(
    kind: Lattice,
    cells: usize,
    rho0: f64,
    state: impl Fn([f64; 3]) -> ([f64; 3], f64),
    tweak: impl FnOnce(&mut RunParams),
) -> Simulation {
    let (_, domain) = lodestar::setup::unit_box(cells).unwrap();
    let dx = 1.0 / (cells as f64 * kind.along_row());
    let mut p = Particles::default();
    let m = rho0 * kind.cell_volume() * dx.powi(3);
    fill_lattice(&mut p, kind, domain.min, domain.max, dx, m, state).unwrap();
    let mut params = adiabatic_params("lattice", 5.0 / 3.0, domain, 1.0, 1.0);
    tweak(&mut params);
    p.alpha.fill(params.viscosity.alpha);
    Simulation::new(p, params, IntegratorState::START)
}

/// Largest |a_i − b_i| over i, divided by the largest |b_i|.
pub fn rel_max_err(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

/// An MHD lattice: `lattice_sim` with the paper's MHD parameters and B(x) from `field`,
/// B/ρ set from the converged densities, ready to evaluate.
pub fn mhd_lattice_sim(
    nx: usize,
    rho0: f64,
    state: impl Fn([f64; 3]) -> ([f64; 3], f64),
    field: impl Fn([f64; 3]) -> [f64; 3],
    tweak: impl FnOnce(&mut RunParams),
) -> Simulation {
    let mut sim = lattice_sim(nx, rho0, state, |p| {
        p.mhd = Some(lodestar::params::MhdParams::paper(
            lodestar::params::Formalism::AverageH,
        ));
        tweak(p)
    });
    sim.parts.enable_mhd();
    set_field(&mut sim, field);
    sim
}

/// Sets B(x) on the particles: converges the densities and stores B/ρ.
pub fn set_field(sim: &mut Simulation, field: impl Fn([f64; 3]) -> [f64; 3]) {
    let p = &mut sim.parts;
    for i in 0..p.len() {
        let b = field([p.pos[0][i], p.pos[1][i], p.pos[2][i]]);
        for d in 0..3 {
            p.bfield[d][i] = b[d];
        }
    }
    sim.init_field().unwrap();
}

/// A quasi-random number in [−½, ½) from an integer seed (golden-ratio sequence).
pub fn frac(k: f64) -> f64 {
    (k * 0.754_877_666).fract() - 0.5
}

/// The shearing, compressing state of the brute-force tests: (v, u) at x.
pub fn shearing_state(x: [f64; 3]) -> ([f64; 3], f64) {
    let v = [
        0.3 * (TAU * x[1]).sin(),
        -0.2 * (TAU * x[0]).cos(),
        0.4 * (TAU * x[2]).sin(),
    ];
    (v, 1.0 + 0.3 * (TAU * x[0]).sin())
}

/// Moves every particle of an nx³ lattice by up to ±⅛ of the spacing per axis and gives
/// each its own α in [0.2, 1): varying h and dissipation for the brute-force tests.
pub fn perturb(sim: &mut Simulation, nx: usize) {
    for i in 0..sim.parts.len() {
        for d in 0..3 {
            sim.parts.pos[d][i] += 0.25 / nx as f64 * frac((i * (d + 3)) as f64);
        }
        sim.parts.alpha[i] = 0.2 + 0.8 * (i as f64 * 0.618_034).fract();
    }
}
