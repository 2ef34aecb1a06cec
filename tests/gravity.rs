//! Self-gravity: the tree against direct summation (tests.md G1) and the ζ terms against
//! the energy they must conserve.
#![allow(clippy::needless_range_loop)]

use lodestar::params::{GravityBoundary, GravityParams};
use lodestar::simulation::Simulation;
use lodestar::snapshot::IntegratorState;
use lodestar::validate::gravity::{g1_sphere, tree_errors, tree_gravity};

/// G1's sphere is in open space, where the boundary rule does not matter.
const OPEN: GravityBoundary = GravityBoundary::MinimumImage;

/// The default gravity at opening angle θ with `boundary`.
fn prm(theta: f64, boundary: GravityBoundary) -> GravityParams {
    GravityParams {
        theta,
        boundary,
        ..GravityParams::default()
    }
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

#[test]
fn g1_tree_matches_direct_sum_at_1000_particles() {
    let mut sim = g1_sphere(1000, 1e-4).unwrap();
    let all: Vec<usize> = (0..sim.parts.len()).collect();
    let e0 = tree_errors(&mut sim, &prm(0.0, OPEN), &all);
    println!("theta 0: {e0:?}");
    assert!(
        e0.max < 1e-12 && e0.potential < 1e-12,
        "θ = 0 must be the direct sum"
    );
    let e = tree_errors(&mut sim, &prm(0.5, OPEN), &all);
    println!("theta 0.5: {e:?}");
    assert!(
        e.max <= 1e-2,
        "G1 max relative force error {:.3e} > 1e-2",
        e.max
    );
    assert!(
        e.rms <= 1e-3,
        "G1 RMS relative force error {:.3e} > 1e-3",
        e.rms
    );
    assert!(
        e.potential <= 5.2e-4,
        "G1 potential error {:.3e} > 5.2e-4",
        e.potential
    );
    // total potential near −(3/5) GM²/R (Phantom allows 3.6e-2 at N = 1000)
    let (_, phi) = tree_gravity(&mut sim, &prm(0.5, OPEN));
    let p = &sim.parts;
    let egrav: f64 = 0.5 * (0..p.len()).map(|i| p.mass[i] * phi[i]).sum::<f64>();
    println!("E_grav = {egrav:.5}");
    assert!((egrav + 0.6).abs() < 3.6e-2 * 0.6);
}

/// G1 at 10⁵ particles against the direct sum for every 250th particle, and the error
/// against θ (at θ ≥ 1 the softening-overlap rule alone decides).
#[test]
fn g1_at_100000_particles_error_grows_with_theta() {
    let mut sim = g1_sphere(100_000, 1e-4).unwrap();
    let targets: Vec<usize> = (0..sim.parts.len()).step_by(250).collect();
    let mut last = 0.0;
    for theta in [0.3, 0.5, 0.7, 1.0] {
        let e = tree_errors(&mut sim, &prm(theta, OPEN), &targets);
        println!("N = 1e5, theta {theta}: {e:?}");
        assert!(e.rms > last, "RMS error must grow with θ");
        last = e.rms;
        if theta == 0.5 {
            assert!(e.max <= 1e-2 && e.rms <= 1e-3 && e.potential <= 5.2e-4);
        }
    }
    // the nodes' field expanded about each walk's centre (the default) against every node
    // summed for each particle: within a tenth of the tree's own RMS error
    let expanded = tree_errors(&mut sim, &prm(0.5, OPEN), &targets);
    let each = tree_errors(
        &mut sim,
        &GravityParams {
            expansion: 0.0,
            ..prm(0.5, OPEN)
        },
        &targets,
    );
    println!("N = 1e5, theta 0.5: expanded {expanded:?}, each node for each particle {each:?}");
    assert!(expanded.rms != each.rms, "no node was expanded");
    assert!(expanded.rms <= 1.1 * each.rms && expanded.max <= 1.3 * each.max);
}

#[test]
fn direct_gravity_conserves_momentum() {
    let mut sim = g1_sphere(1000, 1e-4).unwrap();
    let (acc, _) = tree_gravity(&mut sim, &prm(0.0, OPEN));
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
    let mut sim = g1_sphere(n, 1e-12).unwrap();
    // a velocity per particle id, so it follows the particle through every re-sort
    let vel = |id: u64| {
        let f = |k: f64| ((id as f64 + 1.0) * k).sin();
        [f(0.37), f(0.71), f(1.13)]
    };
    let (acc, _) = tree_gravity(&mut sim, &prm(0.0, OPEN));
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
        let (_, phi) = tree_gravity(sim, &prm(0.0, OPEN));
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

/// In a periodic box the tree takes node separations with the minimum image, or with
/// `boundary = "isolated"` as open space (a cloud in a box of external medium): either way
/// it matches the direct sum with the same rule, and the two rules differ.
#[test]
fn periodic_box_gravity_matches_the_direct_sum_for_both_boundary_rules() {
    // random positions (a lattice has pairs at exactly half the box, where the minimum
    // image is ambiguous), with an overdense blob at (0.2, 0.1, 0)
    let (_, domain) = lodestar::setup::unit_box(16).unwrap();
    let mut rng = lodestar::setup::gravity::SplitMix::new(3);
    let mut p = lodestar::particles::Particles::default();
    let n = 4096;
    for i in 0..n {
        let mut x: [f64; 3] = std::array::from_fn(|_| rng.uniform() - 0.5);
        if i % 4 == 0 {
            x = std::array::from_fn(|d| [0.2, 0.1, 0.0][d] + 0.15 * (x[d]));
        }
        p.push(i as u64, 1.0 / n as f64, x, [0.0; 3], 1.0, 0.08);
    }
    let mut params = lodestar::setup::adiabatic_params("lattice", 5.0 / 3.0, domain, 1.0, 1.0);
    params.gravity = Some(lodestar::params::GravityParams::default());
    let mut sim = Simulation::new(p, params, IntegratorState::START);
    sim.density().unwrap();
    let targets: Vec<usize> = (0..sim.parts.len()).step_by(7).collect();
    let mut accs = Vec::new();
    for boundary in [GravityBoundary::MinimumImage, GravityBoundary::Isolated] {
        let e0 = tree_errors(&mut sim, &prm(0.0, boundary), &targets);
        let e = tree_errors(&mut sim, &prm(0.5, boundary), &targets);
        println!("{boundary:?}: θ 0 {e0:?}; θ 0.5 {e:?}");
        assert!(e0.max < 1e-11, "θ = 0 is the direct sum");
        assert!(e.rms < 1e-3 && e.max < 1e-2 && e.potential < 5.2e-4);
        accs.push(tree_gravity(&mut sim, &prm(0.5, boundary)).0);
    }
    let differ = accs[0]
        .iter()
        .zip(&accs[1])
        .any(|(a, b)| (a[0] - b[0]).abs() > 1e-3 * norm(*a));
    assert!(
        differ,
        "the two boundary rules must differ in a periodic box"
    );
}
