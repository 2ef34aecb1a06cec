//! Self-gravitating evolution: the pressure-free collapse (tests.md H4).

use lodestar::particles::Particles;
use lodestar::setup::gravity::freefall;
use lodestar::setup::Lattice;
use lodestar::simulation::Simulation;
use lodestar::snapshot::IntegratorState;

/// Radii enclosing the mass fractions `fractions` (about the centre of mass).
fn mass_radii(p: &Particles, fractions: &[f64]) -> Vec<f64> {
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
                .map(|x| x.0)
                .unwrap_or(r[r.len() - 1].0)
        })
        .collect()
}

/// r/r0 of a pressure-free shell at t/t_ff: r/r0 = cos²ζ with t/t_ff = (ζ + ½ sin 2ζ)/(π/2).
fn shell_radius(t_over_tff: f64) -> f64 {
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

#[test]
fn shell_radius_reproduces_the_h4_table() {
    for (t, r) in [
        (0.25, 0.96094),
        (0.5, 0.83681),
        (0.75, 0.59715),
        (0.9, 0.35136),
        (0.99, 0.08083),
    ] {
        assert!(
            (shell_radius(t) - r).abs() < 1e-5,
            "{t}: {}",
            shell_radius(t)
        );
    }
}

/// H4: every mass shell falls as r/r0 = cos²ζ on the free-fall time of the sphere's density,
/// t_ff = sqrt(3π/(32Gρ)). A lattice cut to a sphere holds M = 1 at a density that differs
/// from 3/(4π) by O(Δx/R) (the cut surface), so ρ is measured: the mean SPH density inside
/// r < 0.5 at t = 0 (the table's t_ff = 1.1107 is the nominal value). Pass: the radii
/// holding 10%, 50% and 90% of the mass within 1% of the exact values to 0.75 t_ff and 3%
/// at 0.9 t_ff.
#[test]
fn h4_pressure_free_collapse_follows_the_exact_solution() {
    let (mut p, params) = freefall(10_000, Lattice::Cubic, None, 1.0, 1.0).unwrap();
    p.alpha.fill(params.viscosity.alpha);
    let mut sim = Simulation::new(p, params, IntegratorState::START);
    let t_ff = std::f64::consts::PI / (2.0 * 2f64.sqrt());
    let fractions = [0.1, 0.5, 0.9];
    let r0 = mass_radii(&sim.parts, &fractions);
    sim.density().unwrap();
    let p = &sim.parts;
    let inner: Vec<f64> = (0..p.len())
        .filter(|&i| (0..3).map(|d| p.pos[d][i].powi(2)).sum::<f64>() < 0.25)
        .map(|i| p.rho[i])
        .collect();
    let rho = inner.iter().sum::<f64>() / inner.len() as f64;
    let t_ff_rho = (3.0 * std::f64::consts::PI / (32.0 * rho)).sqrt();
    println!(
        "interior density {rho:.5} (nominal {:.5}), t_ff {t_ff_rho:.5}",
        0.75 / std::f64::consts::PI
    );
    for (t, tol) in [(0.25, 0.01), (0.5, 0.01), (0.75, 0.01), (0.9, 0.03)] {
        sim.advance_to(t * t_ff).unwrap();
        let r = mass_radii(&sim.parts, &fractions);
        for k in 0..3 {
            let exact = shell_radius(t * t_ff / t_ff_rho);
            let err = r[k] / r0[k] / exact - 1.0;
            println!(
                "t/t_ff {t}: r{}/r0 = {:.5} (exact {exact:.5}): {:+.2}%",
                fractions[k],
                r[k] / r0[k],
                100.0 * err
            );
            assert!(err.abs() < tol, "H4 radius error {err:.3e} > {tol}");
        }
    }
}

/// H3: the Evrard collapse conserves total energy to 1% up to t = 3, starting from the exact
/// initial energies (W0 = −2/3 to the softening, U0 = 0.05); kinetic energy peaks near
/// t ≈ 0.9 and thermal energy near t ≈ 1.1 (Evrard 1988).
#[test]
fn h3_evrard_collapse_conserves_energy() {
    use lodestar::diagnostics::totals;
    use lodestar::setup::gravity::evrard;
    let (mut p, params) = evrard(3000, Lattice::Cubic, 3.0, 0.1).unwrap();
    p.alpha.fill(params.viscosity.alpha);
    let mut sim = Simulation::new(p, params, IntegratorState::START);
    sim.evaluate().unwrap();
    let t0 = totals(&sim.parts, &sim.params);
    println!(
        "t 0: ekin {:.4} etherm {:.4} epot {:.4} etot {:.4}",
        t0.ekin, t0.etherm, t0.epot, t0.etot
    );
    assert!((t0.etherm - 0.05).abs() < 1e-12);
    assert!((t0.epot + 2.0 / 3.0).abs() < 0.03, "W0 = {}", t0.epot);
    let (mut peak_kin, mut peak_th) = ((0.0, 0.0), (0.0, 0.0));
    let mut worst: f64 = 0.0;
    for k in 1..=30 {
        sim.advance_to(0.1 * k as f64).unwrap();
        let t = totals(&sim.parts, &sim.params);
        let drift = (t.etot - t0.etot) / t0.etot.abs();
        worst = worst.max(drift.abs());
        if t.ekin > peak_kin.1 {
            peak_kin = (sim.state.time, t.ekin);
        }
        if t.etherm > peak_th.1 {
            peak_th = (sim.state.time, t.etherm);
        }
        println!(
            "t {:.1}: ekin {:.4} etherm {:.4} epot {:.4} etot {:.5} drift {drift:+.2e} steps {}",
            sim.state.time, t.ekin, t.etherm, t.epot, t.etot, sim.state.step
        );
    }
    println!("peaks: kinetic {peak_kin:?}, thermal {peak_th:?}; worst drift {worst:.2e}");
    assert!(worst < 0.01, "energy drift {worst:.3e}");
    assert!((0.7..=1.1).contains(&peak_kin.0) && (0.9..=1.3).contains(&peak_th.0));
}
