//! SPMHD derivatives on the 100³ lattice against analytic fields (tests.md U4, U5, U6) and
//! the reduction of average-h to the standard formalism (U11).
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use lodestar::force::{compute_forces, Thermo};
use lodestar::magnetic::cleaning_speed;
use lodestar::params::{Formalism, RunParams};
use lodestar::particles::Active;
use lodestar::simulation::Simulation;
use lodestar_kernels::Simd;
use std::f64::consts::PI;

fn velocity(x: [f64; 3]) -> [f64; 3] {
    let s = |a: f64| (TAU * a).sin();
    let c = |a: f64| (TAU * a).cos();
    [
        0.5 / PI * s(x[0]),
        0.5 / PI * (s(x[0]) - s(x[2])),
        0.05 / PI * c(2.0 * x[1]),
    ]
}

/// The field of Phantom's `derivsmhd`: ∇·B = cos 2πx, ∇×B = (−30 sin 2πy, 10 sin 2πz, 10 cos 2πx).
fn field(x: [f64; 3]) -> [f64; 3] {
    let s = |a: f64| (TAU * a).sin();
    let c = |a: f64| (TAU * a).cos();
    [
        -5.0 / PI * c(x[2]) + 0.5 / PI * s(x[0]) + 0.2,
        5.0 / PI * s(x[0]) + 0.3,
        15.0 / PI * c(x[1]) + 0.5,
    ]
}

fn no_dissipation(p: &mut RunParams) {
    p.viscosity.alpha = 0.0;
    p.conductivity.alpha_u = 0.0;
    let m = p.mhd.as_mut().unwrap();
    m.resistivity_switch = false;
    m.alpha_b = 0.0;
}

fn positions(sim: &Simulation) -> Vec<[f64; 3]> {
    let p = &sim.parts;
    (0..p.len())
        .map(|i| [p.pos[0][i], p.pos[1][i], p.pos[2][i]])
        .collect()
}

fn exact(xs: &[[f64; 3]], f: impl Fn([f64; 3]) -> f64) -> Vec<f64> {
    xs.iter().map(|&x| f(x)).collect()
}

#[test]
fn u4_mhd_derivatives_match_analytic() {
    // P = 0 as in Phantom's test, so the Børve subtraction is fully on (χ = 1)
    let mut sim = mhd_lattice_sim(
        100,
        1.0,
        |x| (velocity(x), 0.0),
        field,
        |p| {
            no_dissipation(p);
            p.mhd.as_mut().unwrap().formalism = Formalism::Standard;
        },
    );
    sim.evaluate().unwrap();
    let xs = positions(&sim);
    let p = &sim.parts;
    let (s, c) = (|a: f64| (TAU * a).sin(), |a: f64| (TAU * a).cos());
    let divb = exact(&xs, |x| c(x[0]));
    let e_div_sym = rel_max_err(&p.divb_sym, &divb);
    let e_div = rel_max_err(&p.divb, &divb);
    let curl: [Vec<f64>; 3] = [
        exact(&xs, |x| -30.0 * s(x[1])),
        exact(&xs, |x| 10.0 * s(x[2])),
        exact(&xs, |x| 10.0 * c(x[0])),
    ];
    let e_curl: Vec<f64> = (0..3).map(|d| rel_max_err(&p.curlb[d], &curl[d])).collect();
    // d(B/ρ)/dt = (B·∇)v/ρ, ρ = 1
    let dbrho: [Vec<f64>; 3] = [
        exact(&xs, |x| field(x)[0] * c(x[0])),
        exact(&xs, |x| field(x)[0] * c(x[0]) - field(x)[2] * c(x[2])),
        exact(&xs, |x| -0.2 * field(x)[1] * s(2.0 * x[1])),
    ];
    let e_db: Vec<f64> = (0..3)
        .map(|d| rel_max_err(&p.dbrho[d], &dbrho[d]))
        .collect();
    // the χ = 1 force: (B·∇)B − ∇(B²/2) = (∇×B) × B
    let force: [Vec<f64>; 3] = std::array::from_fn(|d| {
        exact(&xs, |x| {
            let b = field(x);
            let j = [-30.0 * s(x[1]), 10.0 * s(x[2]), 10.0 * c(x[0])];
            let jxb = [
                j[1] * b[2] - j[2] * b[1],
                j[2] * b[0] - j[0] * b[2],
                j[0] * b[1] - j[1] * b[0],
            ];
            jxb[d]
        })
    });
    let e_f: Vec<f64> = (0..3).map(|d| rel_max_err(&p.acc[d], &force[d])).collect();
    println!(
        "U4: divB sym {e_div_sym:.2e} diff {e_div:.2e}; curlB {e_curl:?}; d(B/ρ)/dt {e_db:?}; force {e_f:?}"
    );
    assert!(e_div_sym < 2e-3, "symmetric ∇·B {e_div_sym}");
    assert!(e_div < 1e-3, "difference ∇·B {e_div}");
    assert!(e_curl.iter().all(|&e| e < 1e-3), "∇×B {e_curl:?}");
    assert!(
        e_db[0] < 2e-3 && e_db[1] < 2e-3 && e_db[2] < 2e-2,
        "d(B/ρ)/dt {e_db:?}"
    );
    assert!(e_f.iter().all(|&e| e < 2.5e-2), "MHD force {e_f:?}");
}

/// ⟨r⟩/h of the M4 kernel, 4∫q³f(q)dq: the continuum limit of the resistive sum is
/// Σ m_b η (B_a − B_b) F̄/ρ̄² → α_B v_s (2/3)⟨r⟩ ∇²B/ρ (a Taylor expansion of B_b).
const MEAN_R_OVER_H: f64 = 31.0 / 35.0;

#[test]
fn u5_resistivity_is_a_diffusion_and_conserves_energy() {
    // static gas, weak field (v_A ≪ c, so v_s is nearly uniform), constant α_B = 1
    let eps = 1e-2;
    let mut sim = mhd_lattice_sim(
        100,
        1.0,
        |_| ([0.0; 3], 1.0),
        |x| field(x).map(|b| eps * b),
        |p| {
            no_dissipation(p);
            p.mhd.as_mut().unwrap().alpha_b = 1.0;
            p.mhd.as_mut().unwrap().cleaning = false;
        },
    );
    sim.evaluate().unwrap();
    let xs = positions(&sim);
    let p = &sim.parts;
    let g = sim.params.eos.gamma;
    let c_s = (g * (g - 1.0)).sqrt();
    let h = p.h[0];
    let (s, c) = (|a: f64| (TAU * a).sin(), |a: f64| (TAU * a).cos());
    let lap: [Vec<f64>; 3] = [
        exact(&xs, |x| eps * (20.0 * PI * c(x[2]) - 2.0 * PI * s(x[0]))),
        exact(&xs, |x| eps * (-20.0 * PI * s(x[0]))),
        exact(&xs, |x| eps * (-60.0 * PI * c(x[1]))),
    ];
    let kappa = 2.0 / 3.0 * MEAN_R_OVER_H * c_s * h;
    let e: Vec<f64> = (0..3)
        .map(|d| {
            let want: Vec<f64> = lap[d].iter().map(|l| kappa * l).collect();
            rel_max_err(&p.dbrho[d], &want)
        })
        .collect();
    let mut power = 0.0;
    let mut scale = 0.0;
    for i in 0..p.len() {
        let b_db: f64 = (0..3).map(|d| p.bfield[d][i] * p.dbrho[d][i]).sum();
        power += p.mass[i] * (p.du[i] + b_db);
        scale += p.mass[i] * p.du[i].abs();
    }
    println!(
        "U5: d(B/ρ)/dt vs (2/3)⟨r⟩ α_B v_s ∇²B/ρ: {e:?}; energy {:.2e}",
        power / scale
    );
    assert!(e[0] < 3.7e-2 && e[1] < 3.4e-2 && e[2] < 2.2e-1, "{e:?}");
    assert!(
        p.du.iter().all(|&du| du >= 0.0),
        "resistive heating is positive"
    );
    assert!((power / scale).abs() < 1e-12, "energy {}", power / scale);
}

#[test]
fn u6_cleaning_gradient_matches_analytic() {
    let b0 = [0.1, 0.2, 0.3];
    let mut sim = mhd_lattice_sim(100, 1.0, |_| ([0.0; 3], 1.0), |_| b0, no_dissipation);
    let g = sim.params.eos.gamma;
    let b2: f64 = b0.iter().map(|b| b * b).sum();
    let mhd = sim.params.mhd.unwrap();
    let xs = positions(&sim);
    let (s, c) = (|a: f64| (TAU * a).sin(), |a: f64| (TAU * a).cos());
    // the lattice's kernel density (ρ0 = 1 to ~1e-3), fixed by the converged h
    let rho = sim.parts.rho.clone();
    for (i, x) in xs.iter().enumerate() {
        // ψ = ½/π [sin 2πx − cos 2πz + sin 2πy], stored as ψ/c_h
        let c_h = cleaning_speed((g * (g - 1.0)).sqrt(), b2, rho[i], &mhd);
        sim.parts.psi[i] = 0.5 / PI * (s(x[0]) - c(x[2]) + s(x[1])) / c_h;
    }
    sim.evaluate().unwrap();
    let p = &sim.parts;
    let with_rho = |f: &dyn Fn([f64; 3]) -> f64| -> Vec<f64> {
        xs.iter().zip(&p.rho).map(|(&x, r)| f(x) / r).collect()
    };
    let grad: [Vec<f64>; 3] = [
        with_rho(&|x| -c(x[0])),
        with_rho(&|x| -c(x[1])),
        with_rho(&|x| -s(x[2])),
    ];
    let e: Vec<f64> = (0..3).map(|d| rel_max_err(&p.dbrho[d], &grad[d])).collect();
    println!("U6: −∇ψ/ρ {e:?}");
    assert!(e[0] < 8.5e-4 && e[1] < 9.3e-4 && e[2] < 2e-3, "{e:?}");
}

#[test]
fn u11_average_h_reduces_to_standard_for_uniform_h() {
    let mut sim = mhd_lattice_sim(
        24,
        1.0,
        |x| (velocity(x), 1.0),
        field,
        |p| {
            p.viscosity.alpha = 1.0;
        },
    );
    sim.evaluate().unwrap();
    for i in 0..sim.parts.len() {
        sim.parts.psi[i] = 0.01 * ((i as f64) * 0.618_034).fract();
    }
    // the equations agree where Ω = 1 and h̄_ab = h (spec §4.4, §5.2)
    sim.parts.omega.iter_mut().for_each(|o| *o = 1.0);
    let h0 = sim.parts.h[0];
    assert!(sim.parts.h.iter().all(|&h| (h - h0).abs() < 1e-14 * h0));
    sim.reorder();
    // each force pass sets α_B for the next: both start from the same
    let alpha_b = sim.parts.alpha_b.clone();
    let mut results = Vec::new();
    for formalism in [Formalism::Standard, Formalism::AverageH] {
        let mut prm = sim.params.clone();
        prm.mhd.as_mut().unwrap().formalism = formalism;
        let tree = sim.tree().clone();
        let lists = vec![None; tree.groups.len()];
        let p = &mut sim.parts;
        p.alpha_b.clone_from(&alpha_b);
        compute_forces::<Simd>(
            p,
            &tree,
            &prm,
            &lists,
            Active::All,
            |_, _| {},
            &mut Thermo::default(),
        );
        results.push((p.acc.clone(), p.dbrho.clone(), p.du.clone()));
    }
    let (std_h, avg_h) = (&results[0], &results[1]);
    for d in 0..3 {
        let ea = rel_max_err(&avg_h.0[d], &std_h.0[d]);
        let eb = rel_max_err(&avg_h.1[d], &std_h.1[d]);
        assert!(
            ea < 1e-13 && eb < 1e-13,
            "axis {d}: force {ea:e}, d(B/ρ)/dt {eb:e}"
        );
    }
    assert!(rel_max_err(&avg_h.2, &std_h.2) < 1e-13);
}
