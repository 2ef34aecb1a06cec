//! Shock tests against exact solutions (tests.md H1 Sod, H2 Sedov), run end to end through
//! `setup` → `run` → snapshot files, as a user would.
#![allow(clippy::needless_range_loop)]

use lodestar::analysis::riemann;
use lodestar::particles::Particles;
use lodestar::setup::{self, Lattice};
use lodestar::snapshot;
use lodestar::{evlog, simulation};
use std::path::Path;

fn run_to_end(dir: &Path) -> Particles {
    let summary = simulation::run(&dir.join("run.toml"), false, false).unwrap();
    let last = summary.snapshots.last().expect("a snapshot").clone();
    snapshot::read(&last).unwrap().parts
}

fn mean_where(p: &Particles, v: &[f64], sel: impl Fn(usize) -> bool) -> f64 {
    let (s, n) = (0..p.len())
        .filter(|&i| sel(i))
        .fold((0.0, 0usize), |(s, n), i| (s + v[i], n + 1));
    assert!(n > 50, "too few particles selected");
    s / n as f64
}

#[test]
fn h1_sod_shock_tube_matches_the_exact_solution() {
    let gamma = 5.0 / 3.0;
    let nx = 128;
    let dir = tempfile::tempdir().unwrap();
    let (parts, params) = setup::sod(nx, 16, Lattice::Closepacked, gamma, 0.2, 0.1).unwrap();
    setup::write_setup(dir.path(), parts, params, false).unwrap();
    let p = run_to_end(dir.path());
    let t = 0.2;
    let exact = riemann::sod(gamma);
    let x = &p.pos[0];
    let sel: Vec<usize> = (0..p.len()).filter(|&i| x[i].abs() < 0.4).collect();
    let l1 = sel
        .iter()
        .map(|&i| (p.rho[i] - exact.sample(x[i] / t).rho).abs())
        .sum::<f64>()
        / sel.len() as f64;
    let pressure: Vec<f64> = (0..p.len())
        .map(|i| (gamma - 1.0) * p.rho[i] * p.u[i])
        .collect();
    // plateaus, away from the waves by a few h
    let rho_l = mean_where(&p, &p.rho, |i| x[i] > 0.0 && x[i] < 0.13);
    let rho_r = mean_where(&p, &p.rho, |i| x[i] > 0.21 && x[i] < 0.33);
    let p_star = mean_where(&p, &pressure, |i| x[i] > 0.0 && x[i] < 0.33);
    let v_star = mean_where(&p, &p.vel[0], |i| x[i] > 0.0 && x[i] < 0.33);
    let star_l = exact.sample(exact.v_star - 1e-3);
    let star_r = exact.sample(exact.v_star + 1e-3);
    // shock: where ρ falls through the midpoint of the jump, in x-bins of the slab
    let mid = 0.5 * (star_r.rho + 0.125);
    let dx_r = 2.0 * 0.5 / nx as f64;
    let bins = 400;
    let mut sum = vec![(0.0, 0usize); bins];
    for i in 0..p.len() {
        if x[i] > 0.25 && x[i] < 0.55 {
            let b = (((x[i] - 0.25) / 0.3) * bins as f64) as usize;
            sum[b.min(bins - 1)].0 += p.rho[i];
            sum[b.min(bins - 1)].1 += 1;
        }
    }
    let prof: Vec<(f64, f64)> = sum
        .iter()
        .enumerate()
        .filter(|(_, s)| s.1 > 0)
        .map(|(b, s)| {
            (
                0.25 + (b as f64 + 0.5) * 0.3 / bins as f64,
                s.0 / s.1 as f64,
            )
        })
        .collect();
    let k = prof
        .iter()
        .position(|&(_, r)| r < mid)
        .expect("shock found");
    let (x0, r0) = prof[k - 1];
    let (x1, r1) = prof[k];
    let x_shock = x0 + (mid - r0) * (x1 - x0) / (r1 - r0);
    let x_exact = exact.right_shock_speed() * t;
    let p_rel = lodestar::diagnostics::relative_momentum(&p);
    println!("Sod momentum |P|/Σm|v| = {p_rel:.2e}");
    assert!(p_rel < 1e-12, "|P|/Σm|v| = {p_rel:e}");
    println!(
        "Sod nx={nx}: L1(rho) = {l1:.4e}; rho*L {rho_l:.5} ({:.5}), rho*R {rho_r:.5} ({:.5}), P* {p_star:.5} ({:.5}), v* {v_star:.5} ({:.5}); shock {x_shock:.5} ({x_exact:.5}), {:.2} dx_R",
        star_l.rho, star_r.rho, exact.p_star, exact.v_star, (x_shock - x_exact).abs() / dx_r
    );
    assert!(l1 <= 2.0e-2, "L1(rho) = {l1}");
    for (got, want) in [
        (rho_l, star_l.rho),
        (rho_r, star_r.rho),
        (p_star, exact.p_star),
        (v_star, exact.v_star),
    ] {
        assert!((got / want - 1.0).abs() < 0.02, "plateau {got} vs {want}");
    }
    assert!(
        (x_shock - x_exact).abs() < 1.5 * dx_r,
        "shock at {x_shock}, exact {x_exact}"
    );
}

#[test]
fn h2_sedov_blast_radius_energy_and_momentum() {
    let dir = tempfile::tempdir().unwrap();
    let (parts, params) = setup::sedov(32, 5.0 / 3.0, 0.1, 0.05).unwrap();
    let e0: f64 = parts.mass.iter().zip(&parts.u).map(|(m, u)| m * u).sum();
    setup::write_setup(dir.path(), parts, params, false).unwrap();
    let p = run_to_end(dir.path());
    // radial density profile: the shock is its peak
    let r = |i: usize| (0..3).map(|d| p.pos[d][i].powi(2)).sum::<f64>().sqrt();
    let nb = 60;
    let mut prof = vec![(0.0, 0usize); nb];
    for i in 0..p.len() {
        let b = (r(i) / 0.6 * nb as f64) as usize;
        if b < nb {
            prof[b].0 += p.rho[i];
            prof[b].1 += 1;
        }
    }
    let (peak, _) = prof
        .iter()
        .enumerate()
        .filter(|(_, s)| s.1 > 0)
        .map(|(b, s)| (b, s.0 / s.1 as f64))
        .fold(
            (0, 0.0),
            |best, (b, v)| if v > best.1 { (b, v) } else { best },
        );
    let r_shock = (peak as f64 + 0.5) * 0.6 / nb as f64;
    let r_exact = 1.1517 * (1.0f64 * 0.1 * 0.1 / 1.0).powf(0.2);
    // conservation, from the evolution log
    let (names, rows) = evlog::read(&dir.path().join("evolution.ev")).unwrap();
    let col = |n: &str| names.iter().position(|c| c == n).unwrap();
    let last = rows.last().unwrap();
    let etot = last[col("etot")];
    let p_rel = lodestar::diagnostics::relative_momentum(&p);
    println!(
        "Sedov 32^3: R = {r_shock:.4} (exact {r_exact:.4}, {:+.2}%), energy error {:.2e}, |P|/Σm|v| {:.2e}",
        100.0 * (r_shock / r_exact - 1.0),
        (etot - e0).abs() / e0,
        p_rel
    );
    assert!((r_shock / r_exact - 1.0).abs() < 0.03);
    assert!((etot - e0).abs() < 1e-3 * e0);
    assert!(p_rel < 1e-12);
}
