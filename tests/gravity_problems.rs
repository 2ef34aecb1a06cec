//! Self-gravitating evolution: the pressure-free collapse (tests.md H4) and the Evrard
//! collapse (H3).

use lodestar::validate::gravity::{evrard_figures, freefall_errors, freefall_radius};

#[test]
fn freefall_radius_reproduces_the_h4_table() {
    for (t, r) in [
        (0.25, 0.96094),
        (0.5, 0.83681),
        (0.75, 0.59715),
        (0.9, 0.35136),
        (0.99, 0.08083),
    ] {
        assert!(
            (freefall_radius(t) - r).abs() < 1e-5,
            "{t}: {}",
            freefall_radius(t)
        );
    }
}

/// H4 at 10⁴ particles: every mass shell falls as r/r0 = cos²ζ on the free-fall time of
/// the measured density; the radii holding 10%, 50%, 90% of the mass within 1% of the
/// exact values to 0.75 t_ff and 3% at 0.9 t_ff.
#[test]
fn h4_pressure_free_collapse_follows_the_exact_solution() {
    let times = [0.25, 0.5, 0.75, 0.9];
    for (t, errs) in times.iter().zip(freefall_errors(10_000, &times).unwrap()) {
        println!("t/t_ff {t}: radius errors (10%, 50%, 90%) {errs:+.4?}");
        let tol = if *t > 0.8 { 0.03 } else { 0.01 };
        assert!(errs.iter().all(|e| e.abs() < tol), "H4 at {t}: {errs:?}");
    }
}

/// H3 at 3000 particles: total energy conserved to 1% up to t = 3; kinetic energy peaks near
/// t ≈ 0.9 and thermal energy near t ≈ 1.1 (Evrard 1988); W0 near −2/3 (softened).
#[test]
fn h3_evrard_collapse_conserves_energy() {
    let f = evrard_figures(3000, 3.0).unwrap();
    println!("{f:?}");
    assert!((f.w0 + 2.0 / 3.0).abs() < 0.03, "W0 = {}", f.w0);
    assert!(f.drift < 0.01, "energy drift {:.3e}", f.drift);
    assert!((0.7..=1.1).contains(&f.t_kinetic_peak) && (0.9..=1.3).contains(&f.t_thermal_peak));
}
