//! Self-gravity: the tree against direct summation (tests.md G1), the ζ terms against the
#![allow(clippy::needless_range_loop)]
//! energy they must conserve, and the uniform-sphere potential (G2).

use lodestar::gravity::{compute_gravity, direct_sum};
use lodestar::params::GravityParams;
use lodestar::setup::gravity::gravity_sphere;
use lodestar::simulation::Simulation;
use lodestar::snapshot::IntegratorState;
use lodestar_kernels::Simd;

/// A random uniform sphere with converged densities (ζ included).
fn sphere(n: usize, tol: f64) -> Simulation {
    let (p, mut params) = gravity_sphere(n, 7, 1.0, 1.0).unwrap();
    params.density.tol = tol;
    let mut sim = Simulation::new(p, params, IntegratorState::START);
    sim.density().unwrap();
    sim
}

/// Tree accelerations and potentials at opening angle θ.
fn tree_gravity(sim: &mut Simulation, theta: f64) -> (Vec<[f64; 3]>, Vec<f64>) {
    let tree = sim.tree().clone();
    let prm = GravityParams {
        theta,
        ..GravityParams::default()
    };
    let p = &mut sim.parts;
    for d in 0..3 {
        p.acc[d].fill(0.0);
    }
    compute_gravity::<Simd>(p, &tree, &sim.params.domain, &prm);
    let acc = (0..p.len())
        .map(|i| [p.acc[0][i], p.acc[1][i], p.acc[2][i]])
        .collect();
    (acc, p.gpot.clone())
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// Per-particle relative force errors of the tree against the direct sum over `targets`, and
/// the relative error of Σ m Φ over them.
fn errors(sim: &mut Simulation, theta: f64, targets: &[usize]) -> (Vec<f64>, f64) {
    let (acc, phi) = tree_gravity(sim, theta);
    let exact = direct_sum(
        &sim.parts,
        &sim.params.domain,
        &GravityParams::default(),
        targets,
    );
    let mut errs = Vec::new();
    let (mut pot, mut pot_exact) = (0.0, 0.0);
    for (&i, (a, f)) in targets.iter().zip(&exact) {
        let diff = [acc[i][0] - a[0], acc[i][1] - a[1], acc[i][2] - a[2]];
        errs.push(norm(diff) / norm(*a));
        pot += sim.parts.mass[i] * phi[i];
        pot_exact += sim.parts.mass[i] * f;
    }
    (errs, (pot - pot_exact).abs() / pot_exact.abs())
}

fn max_rms(e: &[f64]) -> (f64, f64) {
    let max = e.iter().cloned().fold(0.0, f64::max);
    let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
    (max, rms)
}

#[test]
fn g1_tree_matches_direct_sum_at_1000_particles() {
    let mut sim = sphere(1000, 1e-4);
    let all: Vec<usize> = (0..sim.parts.len()).collect();
    let (e0, p0) = errors(&mut sim, 0.0, &all);
    let (m0, _) = max_rms(&e0);
    println!("theta 0: max {m0:.2e}, potential {p0:.2e}");
    assert!(m0 < 1e-12 && p0 < 1e-12, "θ = 0 must be the direct sum");
    let (e, pot) = errors(&mut sim, 0.5, &all);
    let (max, rms) = max_rms(&e);
    println!("theta 0.5: max {max:.2e}  rms {rms:.2e}  potential {pot:.2e}");
    assert!(max <= 1e-2, "G1 max relative force error {max:.3e} > 1e-2");
    assert!(rms <= 1e-3, "G1 RMS relative force error {rms:.3e} > 1e-3");
    assert!(pot <= 5.2e-4, "G1 potential error {pot:.3e} > 5.2e-4");
    // total potential near −(3/5) GM²/R (Phantom allows 3.6e-2 at N = 1000)
    let (_, phi) = tree_gravity(&mut sim, 0.5);
    let egrav: f64 = 0.5
        * (0..sim.parts.len())
            .map(|i| sim.parts.mass[i] * phi[i])
            .sum::<f64>();
    println!("E_grav = {egrav:.5}");
    assert!((egrav + 0.6).abs() < 3.6e-2 * 0.6);
}

/// G1 at 10⁵ particles against the direct sum for every 250th particle, and the error
/// against θ (at θ ≥ 1 the softening-overlap rule alone decides).
#[test]
fn g1_at_100000_particles_error_grows_with_theta() {
    let mut sim = sphere(100_000, 1e-4);
    let targets: Vec<usize> = (0..sim.parts.len()).step_by(250).collect();
    let mut last = 0.0;
    for theta in [0.3, 0.5, 0.7, 1.0] {
        let (e, pot) = errors(&mut sim, theta, &targets);
        let (max, rms) = max_rms(&e);
        println!("N = 1e5, theta {theta}: max {max:.2e}  rms {rms:.2e}  potential {pot:.2e}");
        assert!(rms > last, "RMS error must grow with θ");
        last = rms;
        if theta == 0.5 {
            assert!(max <= 1e-2 && rms <= 1e-3 && pot <= 5.2e-4);
        }
    }
}

#[test]
fn direct_gravity_conserves_momentum() {
    let mut sim = sphere(1000, 1e-4);
    let (acc, _) = tree_gravity(&mut sim, 0.0);
    let p = &sim.parts;
    let scale: f64 = (0..p.len()).map(|i| p.mass[i] * norm(acc[i])).sum();
    for d in 0..3 {
        let total: f64 = (0..p.len()).map(|i| p.mass[i] * acc[i][d]).sum();
        assert!(total.abs() < 1e-14 * scale, "Σ m a_{d} = {total:.3e}");
    }
}

/// With h = h(ρ(x)), the softened potential energy changes at the rate −Σ m v·a only if the
/// ζ terms are in the force (Price & Monaghan 2007). Moving the particles by ±ε v and
/// differencing E_grav tests the force, the ζ sign and the potential together.
#[test]
fn softened_force_is_the_gradient_of_the_potential_energy() {
    let n = 2000;
    let mut sim = sphere(n, 1e-12);
    // a velocity per particle id, so it follows the particle through every re-sort
    let vel = |id: u64| {
        let f = |k: f64| ((id as f64 + 1.0) * k).sin();
        [f(0.37), f(0.71), f(1.13)]
    };
    let (acc, _) = tree_gravity(&mut sim, 0.0);
    let p = &sim.parts;
    let rate: f64 = (0..n)
        .map(|i| {
            let v = vel(p.id[i]);
            -p.mass[i] * (0..3).map(|d| v[d] * acc[i][d]).sum::<f64>()
        })
        .sum();
    let energy_at = |sim: &mut Simulation, eps: f64| {
        let shift = |sim: &mut Simulation, s: f64| {
            for i in 0..n {
                let v = vel(sim.parts.id[i]);
                for d in 0..3 {
                    sim.parts.pos[d][i] += s * v[d];
                }
            }
        };
        shift(sim, eps);
        sim.reorder();
        sim.density().unwrap();
        let (_, phi) = tree_gravity(sim, 0.0);
        let e: f64 = 0.5 * (0..n).map(|i| sim.parts.mass[i] * phi[i]).sum::<f64>();
        shift(sim, -eps);
        e
    };
    let eps = 1e-5;
    let e_plus = energy_at(&mut sim, eps);
    let e_minus = energy_at(&mut sim, -eps);
    let fd = (e_plus - e_minus) / (2.0 * eps);
    println!("dE/dt: finite difference {fd:.10e}, −Σ m v·a {rate:.10e}");
    assert!((fd - rate).abs() < 1e-6 * rate.abs());
}
