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
    for (t, errs) in times
        .iter()
        .zip(freefall_errors(10_000, &times, false).unwrap().errors)
    {
        println!("t/t_ff {t}: radius errors (10%, 50%, 90%) {errs:+.4?}");
        let tol = if *t > 0.8 { 0.03 } else { 0.01 };
        assert!(errs.iter().all(|e| e.abs() < tol), "H4 at {t}: {errs:?}");
    }
}

/// H3 at 3000 particles: total energy conserved to 1% up to t = 3; kinetic energy peaks near
/// t ≈ 0.9 and thermal energy near t ≈ 1.1 (Evrard 1988); W0 near −2/3 (softened). Against
/// the independent 1D solution (`EVRARD_1D_AT_0_9`), at 3000 and 10⁴ particles: each of
/// E_kin, E_th, E_pot at t = 0.9 within 30% at 10⁴ (measured −28.4%, −21.4%, −16.5%) and its
/// error falling at order ≥ 0.8 in h (measured 1.01, 1.15, 1.11; 1.1–1.3 up to 10⁵ particles,
/// where the errors are −11.6%, −6.8%, −5.8%).
#[test]
fn h3_evrard_collapse_conserves_energy_and_converges_to_the_1d_solution() {
    let coarse = evrard_figures(3000, 3.0).unwrap();
    println!("{coarse:?}");
    assert!((coarse.w0 + 2.0 / 3.0).abs() < 0.03, "W0 = {}", coarse.w0);
    assert!(coarse.drift < 0.01, "energy drift {:.3e}", coarse.drift);
    assert!(
        (0.7..=1.1).contains(&coarse.t_kinetic_peak)
            && (0.9..=1.3).contains(&coarse.t_thermal_peak)
    );
    let fine = evrard_figures(10_000, 0.9).unwrap();
    let (e_coarse, e_fine) = (
        coarse.errors_at_0_9().unwrap(),
        fine.errors_at_0_9().unwrap(),
    );
    let h_ratio = (fine.particles as f64 / coarse.particles as f64).cbrt();
    for (k, name) in ["E_kin", "E_th", "E_pot"].iter().enumerate() {
        let order = (e_coarse[k] / e_fine[k]).abs().ln() / h_ratio.ln();
        println!(
            "{name}(0.9) against the 1D solution: {:+.3} (3000), {:+.3} (10^4), order {order:.2}",
            e_coarse[k], e_fine[k]
        );
        assert!(e_fine[k].abs() <= 0.3, "{name} at 10^4: {:+.3}", e_fine[k]);
        assert!(order >= 0.8, "{name}: order {order:.2}");
    }
}

/// H5 setup: 1 M_⊙ in R = 5e16 cm with Ω = 7.2e-13 rad/s and c_s = 1.66e4 cm/s gives the
/// thermal and rotational energy ratios α ≈ 0.26 and β ≈ 0.16 of tests.md, t_ff ≈ 1.08e12 s,
/// and the m = 2 density contrast 1 ± A.
#[test]
fn h5_boss_bodenheimer_setup_has_the_published_energy_ratios() {
    use lodestar::setup::gravity::boss_bodenheimer;
    use lodestar::setup::Lattice;
    let (p, params) = boss_bodenheimer(20_000, Lattice::Cubic, 0.1, 1.3, 0.1).unwrap();
    let m: f64 = p.mass.iter().sum();
    let radius = 5.0;
    let egrav = 0.6 * m * m / radius;
    let cs2 = 2.0 / 3.0 * p.u[0];
    let alpha = 1.5 * m * cs2 / egrav;
    let erot: f64 = (0..p.len())
        .map(|i| 0.5 * p.mass[i] * (p.vel[0][i].powi(2) + p.vel[1][i].powi(2)))
        .sum();
    let beta = erot / egrav;
    let t_ff_s = params.run.t_end / 1.3 * params.units.utime();
    println!("alpha {alpha:.3}, beta {beta:.3}, t_ff {t_ff_s:.3e} s");
    assert!((alpha - 0.26).abs() < 0.01 && (beta - 0.16).abs() < 0.01);
    assert!((t_ff_s / 1.08e12 - 1.0).abs() < 0.01);
    // the m = 2 amplitude: for ρ ∝ 1 + A cos 2φ, ⟨cos 2φ⟩ = A/2 over the mass
    let mean_cos: f64 = (0..p.len())
        .map(|i| p.mass[i] * (2.0 * p.pos[1][i].atan2(p.pos[0][i])).cos())
        .sum::<f64>()
        / m;
    println!("m = 2 amplitude {:.4}", 2.0 * mean_cos);
    assert!((2.0 * mean_cos - 0.1).abs() < 0.005);
}

/// P1 setup (tests.md): the cylinder's mass 1 around a sink of 10, v_φ = π/R, β = 8.4 with
/// B0 = 3.50e-3 along z, E_kin = 0.917 (0.788 for v = π/R²), and the total energy ≈ −2.63
/// (thermal energy 0.015 excluded). E_mag = ½B0² Σ m/ρ is 16% above the continuum 1.19e-3:
/// particles on the annulus's free surfaces have low SPH densities.
#[test]
fn p1_cylinder_setup_has_the_derived_values() {
    use lodestar::diagnostics::totals;
    use lodestar::params::Formalism;
    use lodestar::setup::gravity::{cylinder, Cylinder, RotationLaw};
    use lodestar::simulation::Simulation;
    use lodestar::snapshot::IntegratorState;
    // v = π/R² (0.788 in the continuum) is printed, not asserted: its energy sits at the
    // inner edge R = 0.5, which a lattice of spacing 0.29 samples only coarsely (0.753)
    for (law, ekin) in [(RotationLaw::OmegaR2, 0.917), (RotationLaw::VR2, f64::NAN)] {
        let c = Cylinder {
            rotation: law,
            ..Cylinder::paper(Formalism::AverageH)
        };
        let (p, params) = cylinder(8000, &c, 10.0, 0.5).unwrap();
        let mut sim = Simulation::new(p, params, IntegratorState::START);
        sim.init_field().unwrap();
        sim.evaluate().unwrap();
        let t = totals(&sim.parts, &sim.params);
        let b0 = sim.parts.bfield[2][0];
        let gas: f64 = sim.parts.mass.iter().sum();
        println!("{law:?}: N {}, gas {gas:.4}, B0 {b0:.4e}, ekin {:.4}, emag {:.3e}, epot {:.4}, etot − etherm {:.4}", sim.parts.len(), t.ekin, t.emag, t.epot, t.etot - t.etherm);
        assert!((gas - 1.0).abs() < 1e-12 && sim.parts.sinks.mass[0] == 10.0);
        assert!((b0 / 3.50e-3 - 1.0).abs() < 0.02, "B0 = {b0}");
        assert!(
            ekin.is_nan() || (t.ekin / ekin - 1.0).abs() < 0.01,
            "E_kin = {}",
            t.ekin
        );
        if law == RotationLaw::OmegaR2 {
            assert!(
                (t.etot - t.etherm + 2.63).abs() < 0.03,
                "E_tot = {}",
                t.etot - t.etherm
            );
        }
    }
    // --theta 90 lays the same field along x, in the disc plane
    let c = Cylinder {
        theta_deg: 90.0,
        ..Cylinder::paper(Formalism::AverageH)
    };
    let (p, _) = cylinder(8000, &c, 10.0, 0.5).unwrap();
    let b = [p.bfield[0][0], p.bfield[1][0], p.bfield[2][0]];
    assert!(
        (b[0] / 3.50e-3 - 1.0).abs() < 0.02 && b[1] == 0.0 && b[2].abs() < 1e-18,
        "B = {b:?}"
    );
}

/// P1, the paper's contrast (§4.1, Figs 1–2), with the sink alone pulling the gas and in open
/// space (`setup cylinder --no-self-gravity --open`): with self-gravity the ring that piles up
/// at R ≈ 1 has Toomre Q ≈ 0.2 and fragments, in both formalisms alike (docs/validation.md,
/// P1). Here the ring's upper and lower edges hold particles whose h is ~30× that of their
/// densest neighbours. In the standard form (eqs 19–20) their field energy grows e-fold every
/// ~0.05 from t ≈ 3.5, they are flung off, and the total energy passes zero near t = 3.9 (8172
/// particles). With average h (eqs 22–23) the total stays negative and, counting the energy
/// that accretion takes out of the sum, falls at every sample; neither moves the total
/// momentum by more than a few 1e-3 of the gas's.
#[test]
fn p1_cylinder_standard_form_blows_up_and_average_h_does_not() {
    use lodestar::params::Formalism;
    use lodestar::setup::gravity::Cylinder;
    use lodestar::validate::gravity::{cylinder_contrast, cylinder_history};
    let run = |formalism| {
        cylinder_history(8000, &Cylinder::sink_only(formalism), 4.25, 0.05, 0.0).unwrap()
    };
    let (average, standard) = (run(Formalism::AverageH), run(Formalism::Standard));
    for (a, s) in average.iter().zip(&standard).step_by(10) {
        println!(
            "t {:.2}: E_tot {:.4} {:.4}, with accreted {:.4} {:.4}, E_mag {:.4} {:.4}, |P| {:.1e} {:.1e}, v_max {:.2} {:.2} (average-h, standard)",
            a.time, a.etot, s.etot, a.etot_with_accreted, s.etot_with_accreted, a.emag, s.emag, a.momentum, s.momentum, a.v_max, s.v_max
        );
    }
    // before the edges blow up (t = 3) the two forms follow each other
    let c = cylinder_contrast(&average, &standard, 3.0);
    let last = c.standard_end;
    println!("standard: E_tot {:.3} at t = {:.2}", last.etot, last.time);
    assert!(
        last.etot > 0.0 && last.time < 4.25 - 1e-9,
        "the standard form's energy stays negative to t = {}",
        last.time
    );
    assert!(c.split < 0.03, "E_avg/E_std − 1 = {} at t = 3", c.split);
    assert!(c.average_etot_max < 0.0);
    println!(
        "average-h: largest rise of E_tot + accreted between samples {:.2e} |E0|",
        c.average_rise
    );
    assert!(
        c.average_rise < 1e-3,
        "average-h energy rose by {:.3e} |E0|",
        c.average_rise
    );
    // the total momentum (the paper's Fig. 2: "in practice undetectable" in either form) moves
    // once accretion breaks the setup's symmetry, through the block steps of the sink and the
    // gas (measured: 2.6e-3 or 4e-14 in average-h and 4e-14 or 1.9e-3 in standard, as the
    // particles' order decides which breaks it; ≤ 1.4e-5 with global steps); the gas's
    // Σ m|v| is about 4
    let [p_average, p_standard] = c.momentum_max;
    println!("|P| at most {p_average:.2e} (average-h), {p_standard:.2e} (standard)");
    assert!(p_average < 1e-2 && p_standard < 1e-2);
}

/// `validate gravity` keeps each run as it ends: run again, the suite reads a kept run
/// back (the same figures to the bit, the run not repeated); a kept file of other inputs,
/// or one cut short, is replaced by a fresh run.
#[test]
fn gravity_suite_keeps_finished_runs_and_replaces_stale_or_broken_ones() {
    use lodestar::validate::gravity::{kept, FreefallRun};
    let dir = tempfile::tempdir().unwrap();
    let times = [0.25, 0.5];
    let runs = std::cell::Cell::new(0);
    let run = || {
        runs.set(runs.get() + 1);
        freefall_errors(1000, &times, false)
    };
    let keep = |inputs: &str| -> FreefallRun { kept(dir.path(), "h4", inputs, run).unwrap() };
    let first = keep("H4 n 1000");
    assert_eq!(runs.get(), 1);
    assert!(first.counters.particle_updates > 0);
    let again = keep("H4 n 1000");
    assert_eq!(runs.get(), 1, "a finished run is read, not repeated");
    assert_eq!(again, first, "floats kept to the bit");
    let other = keep("H4 n 2000");
    assert_eq!(runs.get(), 2, "a kept run of other inputs is replaced");
    assert_eq!(other.errors, first.errors);
    let path = dir.path().join("h4.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, &text[..text.len() / 2]).unwrap();
    keep("H4 n 2000");
    assert_eq!(runs.get(), 3, "a kept file cut short is replaced");
    keep("H4 n 2000");
    assert_eq!(runs.get(), 3);
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["h4.toml"], "no partial file is left");
}
