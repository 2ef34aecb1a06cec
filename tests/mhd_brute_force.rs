//! Every SPMHD term of the force pass (∇·B, ∇×B and α_B included) against a direct O(N²) evaluation of the
//! spec's equations (equations.md §2, §4–7), written out independently here, on a perturbed
//! periodic lattice with varying h, random B, v and ψ: both formalisms, χ = 1 and 0, both
//! resistivity signal speeds. This includes tests.md U12: eq. 15 − B_a D_a, computed
//! separately, equals the code's eq. 19 force to 1e-12. The resistivity uses the α_B that
//! the particles held before the evaluation (set by the previous one, as in sphNG); the
//! evaluation then sets α_B from the new field gradient.
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use lodestar::magnetic::{cleaning_speed, psi_physical};
use lodestar::params::{Formalism, MhdParams, ResistivitySignal};
use lodestar::simulation::Simulation;
use lodestar_kernels::cubic::dwdr;

/// The perturbed lattice, evaluated once, then given arbitrary α_B in [0.1, 0.9] (returned)
/// and evaluated again.
fn perturbed_sim(tweak: impl FnOnce(&mut MhdParams)) -> (Simulation, Vec<f64>) {
    let nx = 10;
    let mut sim = mhd_lattice_sim(
        nx,
        1.0,
        shearing_state,
        |_| [0.0; 3],
        |p| {
            p.viscosity.alpha = 0.7;
            p.conductivity.alpha_u = 0.0;
            tweak(p.mhd.as_mut().unwrap());
        },
    );
    perturb(&mut sim, nx);
    set_field(&mut sim, |x| {
        [
            0.8 * (TAU * x[1]).cos() + 0.3,
            0.5 * (TAU * x[2]).sin() - 0.2,
            0.6 * (TAU * x[0]).sin() + 0.1,
        ]
    });
    // noise on top of the smooth field, and a random cleaning field
    for i in 0..sim.parts.len() {
        for d in 0..3 {
            sim.parts.b_rho[d][i] *= 1.0 + 0.2 * frac((7 * i + d) as f64);
        }
        sim.parts.psi[i] = 0.05 * frac((11 * i) as f64);
    }
    sim.evaluate().unwrap();
    let alpha_b_in: Vec<f64> = (0..sim.parts.len())
        .map(|i| 0.1 + 0.8 * frac((13 * i) as f64))
        .collect();
    sim.parts.alpha_b.clone_from(&alpha_b_in);
    sim.evaluate().unwrap();
    (sim, alpha_b_in)
}

/// Magnetic derivatives of every particle from the spec's equations.
struct Direct {
    acc: Vec<[f64; 3]>,
    du: Vec<f64>,
    dbrho: Vec<[f64; 3]>,
    divb_sym: Vec<f64>,
    divb: Vec<f64>,
    curlb: Vec<[f64; 3]>,
    alpha_b: Vec<f64>,
}

/// `alpha_b_in`: the α_B the resistivity uses.
fn direct(sim: &Simulation, alpha_b_in: &[f64]) -> Direct {
    let p = &sim.parts;
    let mhd = sim.params.mhd.unwrap();
    let g = sim.params.eos.gamma;
    let size = sim.params.domain.size();
    let n = p.len();
    let bvec = |i: usize| [p.bfield[0][i], p.bfield[1][i], p.bfield[2][i]];
    let dotp = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let pres: Vec<f64> = (0..n).map(|i| (g - 1.0) * p.rho[i] * p.u[i]).collect();
    let cs: Vec<f64> = (0..n).map(|i| (g * pres[i] / p.rho[i]).sqrt()).collect();
    let psi: Vec<f64> = (0..n)
        .map(|i| {
            let b2 = dotp(bvec(i), bvec(i));
            psi_physical(p.psi[i], cleaning_speed(cs[i], b2, p.rho[i], &mhd), &mhd)
        })
        .collect();
    // sphNG's form of the projected fast speed (spec §6.1)
    let fast = |i: usize, rhat: [f64; 3]| {
        let va2 = dotp(bvec(i), bvec(i)) / p.rho[i];
        let van = dotp(bvec(i), rhat) / p.rho[i].sqrt();
        let s = cs[i] * cs[i] + va2;
        0.5 * ((s - 2.0 * cs[i] * van.abs()).max(0.0).sqrt() + (s + 2.0 * cs[i] * van.abs()).sqrt())
    };
    let mut out = Direct {
        acc: vec![[0.0; 3]; n],
        du: vec![0.0; n],
        dbrho: vec![[0.0; 3]; n],
        divb_sym: vec![0.0; n],
        divb: vec![0.0; n],
        curlb: vec![[0.0; 3]; n],
        alpha_b: vec![0.0; n],
    };
    for a in 0..n {
        let ba = bvec(a);
        let (oa, ra) = (p.omega[a], p.rho[a]);
        let mut eq15 = [0.0f64; 3];
        let mut d_sym = 0.0;
        let mut induction = [0.0f64; 3];
        let mut grad_b = [[0.0f64; 3]; 3];
        for b in 0..n {
            if a == b {
                continue;
            }
            let d: [f64; 3] = std::array::from_fn(|k| {
                let x = p.pos[k][a] - p.pos[k][b];
                x - size[k] * (x / size[k]).round()
            });
            let r = dotp(d, d).sqrt();
            if r >= 2.0 * p.h[a].max(p.h[b]) {
                continue;
            }
            let rhat = d.map(|x| x / r);
            let bb = bvec(b);
            let (ob, rb, mb) = (p.omega[b], p.rho[b], p.mass[b]);
            let (fa, fb) = (dwdr(r, p.h[a]), dwdr(r, p.h[b]));
            let fm = dwdr(r, 0.5 * (p.h[a] + p.h[b]));
            let vab: [f64; 3] = std::array::from_fn(|k| p.vel[k][a] - p.vel[k][b]);
            let w = dotp(vab, rhat);
            let (ba_r, bb_r) = (dotp(ba, rhat), dotp(bb, rhat));
            // hydro: pressure, pdV and the viscosity with the fast speed
            let (ta, tb) = (pres[a] / (oa * ra * ra), pres[b] / (ob * rb * rb));
            let f_mean = 0.5 * (fa / oa + fb / ob);
            let rho_mean = 0.5 * (ra + rb);
            let v_sig = 0.5 * (fast(a, rhat) + fast(b, rhat));
            let mut f_r = ta * fa + tb * fb;
            out.du[a] += mb * ta * w * fa;
            if w < 0.0 {
                let alpha = 0.5 * (p.alpha[a] + p.alpha[b]);
                let pi = alpha * w * (2.0 * w - v_sig) / rho_mean;
                f_r += pi * f_mean;
                out.du[a] += 0.5 * mb * pi * w * f_mean;
            }
            // isotropic magnetic pressure (§4.1)
            f_r +=
                0.5 * dotp(ba, ba) / (oa * ra * ra) * fa + 0.5 * dotp(bb, bb) / (ob * rb * rb) * fb;
            // eq. 15 and D_a (§4.2, §4.3)
            let (sa, sb) = (ba_r * fa / (oa * ra * ra), bb_r * fb / (ob * rb * rb));
            d_sym += mb * (sa + sb);
            for k in 0..3 {
                eq15[k] += mb * (ba[k] * sa + bb[k] * sb);
                out.acc[a][k] -= mb * f_r * rhat[k];
            }
            match mhd.formalism {
                Formalism::AverageH => {
                    // eq. 22 directly, and eq. 23's sum
                    for k in 0..3 {
                        out.acc[a][k] += mb * (bb[k] - ba[k]) * bb_r * fm / (rb * rb);
                        induction[k] += mb * vab[k] * ba_r * fm;
                    }
                }
                Formalism::Standard => {
                    for k in 0..3 {
                        induction[k] += mb * vab[k] * ba_r * fa;
                    }
                }
            }
            // cleaning (§7), resistivity (§6.2)
            let clean = psi[a] / (oa * ra * ra) * fa + psi[b] / (ob * rb * rb) * fb;
            let db: [f64; 3] = std::array::from_fn(|k| ba[k] - bb[k]);
            let eta = match mhd.resistivity_signal {
                ResistivitySignal::Fast => {
                    0.5 * (alpha_b_in[a] + alpha_b_in[b]) * (v_sig + 2.0 * w.abs()) * f_mean
                        / (rho_mean * rho_mean)
                }
                ResistivitySignal::VCrossR => {
                    let c = [
                        vab[1] * rhat[2] - vab[2] * rhat[1],
                        vab[2] * rhat[0] - vab[0] * rhat[2],
                        vab[0] * rhat[1] - vab[1] * rhat[0],
                    ];
                    0.5 * dotp(c, c).sqrt()
                        * (alpha_b_in[a] * fa / (oa * ra * ra)
                            + alpha_b_in[b] * fb / (ob * rb * rb))
                }
            };
            for k in 0..3 {
                out.dbrho[a][k] += -mb * clean * rhat[k] + mb * eta * db[k];
            }
            out.du[a] -= 0.5 * mb * eta * dotp(db, db);
            // the field gradient with h_a only (§2)
            if r < 2.0 * p.h[a] {
                for i in 0..3 {
                    for j in 0..3 {
                        grad_b[i][j] -= mb * db[i] * rhat[j] * fa / (oa * ra);
                    }
                }
            }
        }
        let aniso_scale = match mhd.formalism {
            Formalism::AverageH => 1.0 / (ra * ra),
            Formalism::Standard => 1.0 / (oa * ra * ra),
        };
        for k in 0..3 {
            if mhd.formalism == Formalism::Standard {
                // U12: eq. 19 is eq. 15 − χ B_a D_a
                out.acc[a][k] += eq15[k] - mhd.chi * ba[k] * d_sym;
            }
            out.dbrho[a][k] -= aniso_scale * induction[k];
        }
        out.divb_sym[a] = ra * d_sym;
        out.divb[a] = grad_b[0][0] + grad_b[1][1] + grad_b[2][2];
        out.curlb[a] = [
            grad_b[2][1] - grad_b[1][2],
            grad_b[0][2] - grad_b[2][0],
            grad_b[1][0] - grad_b[0][1],
        ];
        let norm = grad_b.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
        out.alpha_b[a] = (p.h[a] * norm / dotp(ba, ba).sqrt()).clamp(0.0, 1.0);
    }
    out
}

fn max_rel(code: &[f64], direct: &[f64]) -> f64 {
    let scale = direct.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    code.iter()
        .zip(direct)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
        / scale
}

fn check((sim, alpha_b_in): &(Simulation, Vec<f64>), label: &str) {
    let p = &sim.parts;
    let e = direct(sim, alpha_b_in);
    let col = |v: &[[f64; 3]], k: usize| v.iter().map(|x| x[k]).collect::<Vec<_>>();
    let mut worst: Vec<(&str, f64)> = Vec::new();
    for k in 0..3 {
        worst.push(("acc", max_rel(&p.acc[k], &col(&e.acc, k))));
        worst.push(("dB/rho", max_rel(&p.dbrho[k], &col(&e.dbrho, k))));
        worst.push(("curlB", max_rel(&p.curlb[k], &col(&e.curlb, k))));
    }
    worst.push(("du", max_rel(&p.du, &e.du)));
    worst.push(("divB sym", max_rel(&p.divb_sym, &e.divb_sym)));
    worst.push(("divB", max_rel(&p.divb, &e.divb)));
    worst.push(("alphaB", max_rel(&p.alpha_b, &e.alpha_b)));
    // the switch is active: some α_B are clamped, others not
    assert!(
        e.alpha_b.iter().any(|&a| a > 0.01 && a < 0.99),
        "{label}: switch idle"
    );
    for (what, err) in worst {
        assert!(err < 1e-12, "{label}: {what} differs by {err:e}");
    }
}

#[test]
fn u12_standard_chi1_equals_eq15_minus_borve_term() {
    check(
        &perturbed_sim(|m| m.formalism = Formalism::Standard),
        "standard χ=1",
    );
}

#[test]
fn standard_chi0_equals_eq15() {
    check(
        &perturbed_sim(|m| {
            m.formalism = Formalism::Standard;
            m.chi = 0.0;
        }),
        "standard χ=0",
    );
}

#[test]
fn average_h_equals_eqs_22_23() {
    check(&perturbed_sim(|_| {}), "average-h");
}

#[test]
fn resistivity_v_cross_r_form() {
    check(
        &perturbed_sim(|m| m.resistivity_signal = ResistivitySignal::VCrossR),
        "|v×r| resistivity",
    );
}

/// U14: with χ = 0 every term is pairwise antisymmetric, so Σ m a = 0 to round-off; with
/// χ = 1 the Børve term leaves Σ m a = −Σ m B (∇·B)/ρ, which the test also checks.
#[test]
fn u14_momentum_with_and_without_the_borve_term() {
    for chi in [0.0, 1.0] {
        let (sim, _) = perturbed_sim(|m| {
            m.formalism = Formalism::Standard;
            m.chi = chi;
        });
        let p = &sim.parts;
        let mut total = [0.0f64; 3];
        let mut borve = [0.0f64; 3];
        let mut scale = 0.0f64;
        for i in 0..p.len() {
            for d in 0..3 {
                total[d] += p.mass[i] * p.acc[d][i];
                borve[d] += p.mass[i] * p.bfield[d][i] * p.divb_sym[i] / p.rho[i];
                scale += (p.mass[i] * p.acc[d][i]).abs();
            }
        }
        for d in 0..3 {
            let expect = -chi * borve[d];
            assert!(
                (total[d] - expect).abs() < 1e-14 * scale,
                "χ = {chi}: Σ m a_{d} = {:e}, expected {expect:e} (scale {scale:e})",
                total[d]
            );
        }
        if chi == 1.0 {
            assert!(borve.iter().any(|b| b.abs() > 1e-6 * scale));
        }
    }
}
