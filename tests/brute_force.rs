//! The force pass against a direct O(N²) evaluation of the spec's equations (equations.md §3,
//! §6.1, §6.3) written out independently here: pressure, pdV, the sphNG viscosity with
//! per-particle α, and conductivity, on a perturbed periodic lattice with varying h.
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use lodestar_kernels::cubic::dwdr;

#[test]
fn force_pass_equals_direct_summation_of_the_spec_equations() {
    let nx = 10;
    let mut sim = lattice_sim(nx, 1.0, shearing_state, |p| p.viscosity.alpha = 0.7);
    perturb(&mut sim, nx);
    sim.evaluate().unwrap();
    let p = &sim.parts;
    let g = sim.params.eos.gamma;
    let size = sim.params.domain.size();
    let n = p.len();
    let pres: Vec<f64> = (0..n).map(|i| (g - 1.0) * p.rho[i] * p.u[i]).collect();
    let cs: Vec<f64> = (0..n).map(|i| (g * pres[i] / p.rho[i]).sqrt()).collect();
    let mut acc = vec![[0.0f64; 3]; n];
    let mut du = vec![0.0f64; n];
    for a in 0..n {
        for b in 0..n {
            if a == b {
                continue;
            }
            let d: [f64; 3] = std::array::from_fn(|k| {
                let x = p.pos[k][a] - p.pos[k][b];
                x - size[k] * (x / size[k]).round()
            });
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if r >= 2.0 * p.h[a].max(p.h[b]) {
                continue;
            }
            let rhat = d.map(|x| x / r);
            let (fa, fb) = (dwdr(r, p.h[a]), dwdr(r, p.h[b]));
            let w: f64 = (0..3).map(|k| (p.vel[k][a] - p.vel[k][b]) * rhat[k]).sum();
            let ta = pres[a] / (p.omega[a] * p.rho[a] * p.rho[a]);
            let tb = pres[b] / (p.omega[b] * p.rho[b] * p.rho[b]);
            let mb = p.mass[b];
            let mut f = ta * fa + tb * fb;
            du[a] += mb * ta * w * fa;
            let rho_mean = 0.5 * (p.rho[a] + p.rho[b]);
            let f_mean = 0.5 * (fa / p.omega[a] + fb / p.omega[b]);
            if w < 0.0 {
                let alpha = 0.5 * (p.alpha[a] + p.alpha[b]);
                let pi = alpha * w * (2.0 * w - 0.5 * (cs[a] + cs[b])) / rho_mean;
                f += pi * f_mean;
                du[a] += 0.5 * mb * pi * w * f_mean;
            }
            let vsig_u = ((pres[a] - pres[b]).abs() / rho_mean).sqrt();
            du[a] += mb
                * vsig_u
                * (p.u[a] - p.u[b])
                * 0.5
                * (fa / (p.omega[a] * p.rho[a]) + fb / (p.omega[b] * p.rho[b]));
            for k in 0..3 {
                acc[a][k] -= mb * f * rhat[k];
            }
        }
    }
    let scale_a = acc.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let scale_u = du.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut err_a = 0.0f64;
    let mut err_u = 0.0f64;
    for i in 0..n {
        for k in 0..3 {
            err_a = err_a.max((p.acc[k][i] - acc[i][k]).abs() / scale_a);
        }
        err_u = err_u.max((p.du[i] - du[i]).abs() / scale_u);
    }
    assert!(
        err_a < 1e-12 && err_u < 1e-12,
        "force {err_a:e}, du/dt {err_u:e}"
    );
}
