//! The second-order Runge–Kutta–Fehlberg scheme RKF1(2) of sphNG (spec equations.md §11),
//! with first-same-as-last derivatives and sphNG's timestep criteria. Steps are global for
//! now; each particle's own step is kept in `Particles::dt` so block steps slot in.

use crate::eos::{evolves_u, pressure_sound_speed};
use crate::error::Result;
use crate::params::RunParams;
use crate::particles::Particles;
use rayon::prelude::*;

/// Fehlberg coefficients (sphNG `step_P.F`).
const F21: f64 = 1.0 / 256.0;
const F22: f64 = 255.0 / 256.0;
const E1: f64 = 1.0 / 512.0;

/// The evolved state y0 and its derivative k1 at the start of a step.
struct StepStart {
    pos: [Vec<f64>; 3],
    vel: [Vec<f64>; 3],
    u: Vec<f64>,
    alpha: Vec<f64>,
    acc: [Vec<f64>; 3],
    du: Vec<f64>,
    dalpha: Vec<f64>,
    h: Vec<f64>,
    divv: Vec<f64>,
}

impl StepStart {
    fn save(p: &Particles) -> Self {
        StepStart {
            pos: p.pos.clone(),
            vel: p.vel.clone(),
            u: p.u.clone(),
            alpha: p.alpha.clone(),
            acc: p.acc.clone(),
            du: p.du.clone(),
            dalpha: p.dalpha.clone(),
            h: p.h.clone(),
            divv: p.divv.clone(),
        }
    }
}

/// Sets y = y0 + dt (w1 k1 + w2 k), positions x = x0 + dt (w1 v0 + w2 v) where `k`/`v` are the
/// derivatives currently held by the particles (w1 = 0.5, w2 = 0 is the predictor). The
/// smoothing lengths get the same step of dh/dt = h ∇·v / 3 as the starting guess of the
/// next density iteration (as sphNG predicts h), which then converges in fewer evaluations.
fn advance(p: &mut Particles, s: &StepStart, prm: &RunParams, dt: f64, w1: f64, w2: f64) {
    let v_now = p.vel.clone();
    let divv_now = &p.divv;
    p.h.par_iter_mut()
        .zip(&s.h)
        .zip(&s.divv)
        .zip(divv_now)
        .for_each(|(((h, h0), d0), d)| *h = h0 * (dt * (w1 * d0 + w2 * d) / 3.0).exp());
    for d in 0..3 {
        p.pos[d]
            .par_iter_mut()
            .zip(&s.pos[d])
            .zip(&s.vel[d])
            .zip(&v_now[d])
            .for_each(|(((x, x0), v0), v)| *x = x0 + dt * (w1 * v0 + w2 * v));
        let acc_now = &p.acc[d];
        p.vel[d]
            .par_iter_mut()
            .zip(&s.vel[d])
            .zip(&s.acc[d])
            .zip(acc_now)
            .for_each(|(((v, v0), a0), a)| *v = v0 + dt * (w1 * a0 + w2 * a));
    }
    if evolves_u(&prm.eos) {
        let du_now = &p.du;
        p.u.par_iter_mut()
            .zip(&s.u)
            .zip(&s.du)
            .zip(du_now)
            .for_each(|(((u, u0), k1), k)| *u = u0 + dt * (w1 * k1 + w2 * k));
    }
    if prm.viscosity.switch {
        let (lo, hi) = (prm.viscosity.alpha_min, prm.viscosity.alpha_max);
        let da_now = &p.dalpha;
        p.alpha
            .par_iter_mut()
            .zip(&s.alpha)
            .zip(&s.dalpha)
            .zip(da_now)
            .for_each(|(((a, a0), k1), k)| *a = (a0 + dt * (w1 * k1 + w2 * k)).clamp(lo, hi));
    }
}

/// One RKF1(2) step of length `dt`. `evaluate` recomputes every derivative at the particles'
/// current state (density and forces). On entry the particles hold k1 = f(y0); on exit they
/// hold y1 and k3 = f(y1), the k1 of the next step. Returns the next step's length.
pub fn rkf_step(
    p: &mut Particles,
    prm: &RunParams,
    dt: f64,
    evaluate: &mut dyn FnMut(&mut Particles) -> Result<()>,
) -> Result<f64> {
    let s = StepStart::save(p);
    // predictor y* = y0 + dt/2 k1
    advance(p, &s, prm, dt, 0.5, 0.0);
    evaluate(p)?;
    // y1 = y0 + dt (k1/256 + 255 k2/256)
    advance(p, &s, prm, dt, F21, F22);
    evaluate(p)?;
    // error ε = dt/512 max(|v0 − v1|, |k1_v − k3_v|, |k1_u − k3_u|) (spec §11)
    let evolve_u = evolves_u(&prm.eos);
    let ip = prm.integrator;
    p.dt = (0..p.len())
        .into_par_iter()
        .map(|i| {
            let mut err = 0.0f64;
            let mut a0 = 0.0f64;
            let mut a1 = 0.0f64;
            for d in 0..3 {
                err = err
                    .max((s.vel[d][i] - p.vel[d][i]).abs())
                    .max((s.acc[d][i] - p.acc[d][i]).abs());
                a0 += s.acc[d][i] * s.acc[d][i];
                a1 += p.acc[d][i] * p.acc[d][i];
            }
            if evolve_u {
                err = err.max((s.du[i] - p.du[i]).abs());
            }
            let eps = E1 * dt * err;
            let dt_err = if eps > 0.0 {
                dt * (ip.tol / eps).sqrt()
            } else {
                f64::INFINITY
            };
            let a_max = a0.max(a1).sqrt();
            let dt_force = if a_max > 0.0 {
                ip.c_force * (p.h[i] / a_max).sqrt()
            } else {
                f64::INFINITY
            };
            dt_err.min(dt_force).min(courant(p, prm, i))
        })
        .collect();
    let dt_min = p.dt.par_iter().cloned().reduce(|| f64::INFINITY, f64::min);
    Ok(dt_min.min(2.0 * dt).min(ip.dt_max))
}

/// sphNG's Courant criterion (spec §11):
/// Δt_C = C h / [h|∇·v| + c_f + 1.2 (α c_f + 2α h|∇·v| if ∇·v < 0)].
pub fn courant(p: &Particles, prm: &RunParams, i: usize) -> f64 {
    let (_, c) = pressure_sound_speed(&prm.eos, p.rho[i], p.u[i]);
    let h = p.h[i];
    let hdivv = h * p.divv[i].abs();
    let alpha = p.alpha[i];
    let compress = if p.divv[i] < 0.0 {
        alpha * c + 2.0 * alpha * hdivv
    } else {
        0.0
    };
    let denom = hdivv + c + 1.2 * compress;
    if denom > 0.0 {
        prm.integrator.c_courant * h / denom
    } else {
        f64::INFINITY
    }
}

/// Fraction of the Courant and force criteria taken for the first step, which has no error
/// estimate yet; error control then doubles it step by step.
const FIRST_STEP_FRACTION: f64 = 1.0 / 16.0;

/// The first step, before any error estimate exists: a fraction of the Courant and force
/// criteria at y0, capped by `integrator.dt_initial` when set and by `dt_max`.
pub fn initial_step(p: &Particles, prm: &RunParams) -> f64 {
    let ip = prm.integrator;
    let dt = (0..p.len())
        .into_par_iter()
        .map(|i| {
            let a = (0..3).map(|d| p.acc[d][i].powi(2)).sum::<f64>().sqrt();
            let dt_force = if a > 0.0 {
                ip.c_force * (p.h[i] / a).sqrt()
            } else {
                f64::INFINITY
            };
            dt_force.min(courant(p, prm, i))
        })
        .reduce(|| f64::INFINITY, f64::min)
        * FIRST_STEP_FRACTION;
    let dt = if ip.dt_initial > 0.0 {
        dt.min(ip.dt_initial)
    } else {
        dt
    };
    dt.min(ip.dt_max)
}
