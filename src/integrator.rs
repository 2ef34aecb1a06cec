//! The second-order Runge–Kutta–Fehlberg scheme RKF1(2) of sphNG (spec equations.md §11),
//! with first-same-as-last derivatives and sphNG's timestep criteria: the global step here,
//! the step bins and the criteria shared with the individual block steps of `block`.

use crate::eos::{evolves_u, pressure_sound_speed};
use crate::error::Result;
use crate::magnetic::magnetosonic_speed;
use crate::params::RunParams;
use crate::particles::Particles;
use rayon::prelude::*;

/// Fehlberg coefficients (sphNG `step_P.F`).
pub(crate) const F21: f64 = 1.0 / 256.0;
pub(crate) const F22: f64 = 255.0 / 256.0;
const E1: f64 = 1.0 / 512.0;

/// Clamp of an evolved variable after every update (α to [α_min, α_max]).
pub(crate) type Bounds = Option<(f64, f64)>;

/// The variables the integrator evolves besides the positions, each with its derivative
/// (spec §11: v, u when evolved, α with the switch, B/ρ and ψ in MHD), in a fixed order.
/// Where u sits in the [`evolved`] list when it is evolved: after the three velocities.
pub(crate) const U_SLOT: usize = 3;

/// How many of the [`evolved`] variables, from the first, a pass other than the force pass
/// reads of particles that are not active: v (the density pass's ∇·v and curl v, the sinks)
/// and u when evolved (the sinks' creation test). The rest (α, B/ρ, ψ) only the force pass
/// reads, of its candidates, so block steps predict them for those alone.
pub(crate) fn read_beyond_forces(prm: &RunParams) -> usize {
    U_SLOT + usize::from(evolves_u(&prm.eos))
}

pub(crate) fn evolved<'p>(
    p: &'p mut Particles,
    prm: &RunParams,
) -> Vec<(&'p mut Vec<f64>, &'p Vec<f64>, Bounds)> {
    let Particles {
        vel,
        acc,
        u,
        du,
        alpha,
        dalpha,
        b_rho,
        dbrho,
        psi,
        dpsi,
        ..
    } = p;
    let mut out: Vec<(&mut Vec<f64>, &Vec<f64>, Bounds)> = Vec::with_capacity(9);
    for (v, a) in vel.iter_mut().zip(acc.iter()) {
        out.push((v, a, None));
    }
    if evolves_u(&prm.eos) {
        debug_assert_eq!(out.len(), U_SLOT);
        out.push((u, du, None));
    }
    if prm.viscosity.switch {
        let v = prm.viscosity;
        out.push((alpha, dalpha, Some((v.alpha_min, v.alpha_max))));
    }
    if let Some(mhd) = &prm.mhd {
        for (b, db) in b_rho.iter_mut().zip(dbrho.iter()) {
            out.push((b, db, None));
        }
        if mhd.cleaning {
            out.push((psi, dpsi, None));
        }
    }
    out
}

/// The state y0 and its derivative k1 at the start of a step.
struct StepStart {
    pos: [Vec<f64>; 3],
    h: Vec<f64>,
    divv: Vec<f64>,
    /// y0 and k1 of every [`evolved`] variable, in its order
    y0: Vec<(Vec<f64>, Vec<f64>)>,
    /// the sinks' positions, velocities and accelerations
    sinks: [[Vec<f64>; 3]; 3],
}

impl StepStart {
    fn save(p: &mut Particles, prm: &RunParams) -> Self {
        StepStart {
            pos: p.pos.clone(),
            h: p.h.clone(),
            divv: p.divv.clone(),
            y0: evolved(p, prm)
                .into_iter()
                .map(|(y, k, _)| (y.clone(), k.clone()))
                .collect(),
            sinks: [
                p.sinks.pos.clone(),
                p.sinks.vel.clone(),
                p.sinks.acc.clone(),
            ],
        }
    }
}

/// Sets y = y0 + dt (w1 k1 + w2 k), positions x = x0 + dt (w1 v0 + w2 v) where `k`/`v` are the
/// derivatives currently held by the particles (w1 = 0.5, w2 = 0 is the predictor). The
/// smoothing lengths get the same step of dh/dt = h ∇·v / 3 as the starting guess of the
/// next density iteration (as sphNG predicts h), which then converges in fewer evaluations.
fn advance(p: &mut Particles, s: &StepStart, prm: &RunParams, dt: f64, w1: f64, w2: f64) {
    let divv_now = &p.divv;
    p.h.par_iter_mut()
        .zip(&s.h)
        .zip(&s.divv)
        .zip(divv_now)
        .for_each(|(((h, h0), d0), d)| *h = h0 * (dt * (w1 * d0 + w2 * d) / 3.0).exp());
    for d in 0..3 {
        let (pos, vel) = (&mut p.pos[d], &p.vel[d]);
        pos.par_iter_mut()
            .zip(&s.pos[d])
            .zip(&s.y0[d].0)
            .zip(vel)
            .for_each(|(((x, x0), v0), v)| *x = x0 + dt * (w1 * v0 + w2 * v));
    }
    let [x0, v0, a0] = &s.sinks;
    let sk = &mut p.sinks;
    for d in 0..3 {
        for j in 0..sk.len() {
            sk.pos[d][j] = x0[d][j] + dt * (w1 * v0[d][j] + w2 * sk.vel[d][j]);
            sk.vel[d][j] = v0[d][j] + dt * (w1 * a0[d][j] + w2 * sk.acc[d][j]);
        }
    }
    for ((y, k, bounds), (y0, k1)) in evolved(p, prm).into_iter().zip(&s.y0) {
        let (lo, hi) = bounds.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
        y.par_iter_mut()
            .zip(y0)
            .zip(k1)
            .zip(k)
            .for_each(|(((y, y0), k1), k)| *y = (y0 + dt * (w1 * k1 + w2 * k)).clamp(lo, hi));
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
    let s = StepStart::save(p, prm);
    // predictor y* = y0 + dt/2 k1
    advance(p, &s, prm, dt, 0.5, 0.0);
    evaluate(p)?;
    // y1 = y0 + dt (k1/256 + 255 k2/256)
    advance(p, &s, prm, dt, F21, F22);
    evaluate(p)?;
    let evolve_u = evolves_u(&prm.eos);
    p.dt = (0..p.len())
        .into_par_iter()
        .map(|i| {
            let v0 = std::array::from_fn(|d| s.y0[d].0[i]);
            let a0 = std::array::from_fn(|d| s.y0[d].1[i]);
            let du0 = evolve_u.then(|| s.y0[U_SLOT].1[i]);
            wanted_step(p, prm, i, dt, v0, a0, du0)
        })
        .collect();
    let dt_min = p.dt.par_iter().cloned().reduce(|| f64::INFINITY, f64::min);
    Ok(dt_min.min(sink_step(p, prm, &s, dt)))
}

/// The step from the error control after a step of `dt` whose error measure (the largest
/// |Δv| or |Δa|) is `err`: dt sqrt(tol/ε) with ε = dt err/512 (spec §11).
fn error_step(dt: f64, err: f64, tol: f64) -> f64 {
    let eps = E1 * dt * err;
    if eps > 0.0 {
        dt * (tol / eps).sqrt()
    } else {
        f64::INFINITY
    }
}

/// The step the criteria of spec §11 ask of particle i after a step of `dt` that started
/// from velocity `v0` with derivatives `a0` (and `du0` where u is evolved) and ended at the
/// particle's current state: error control, force and Courant.
pub(crate) fn wanted_step(
    p: &Particles,
    prm: &RunParams,
    i: usize,
    dt: f64,
    v0: [f64; 3],
    a0: [f64; 3],
    du0: Option<f64>,
) -> f64 {
    // ε = dt/512 max(|v0 − v1|, |k1_v − k3_v|, |k1_u − k3_u|)
    let mut err = 0.0f64;
    let (mut a0_sq, mut a1_sq) = (0.0f64, 0.0f64);
    for d in 0..3 {
        err = err
            .max((v0[d] - p.vel[d][i]).abs())
            .max((a0[d] - p.acc[d][i]).abs());
        a0_sq += a0[d] * a0[d];
        a1_sq += p.acc[d][i] * p.acc[d][i];
    }
    if let Some(du0) = du0 {
        err = err.max((du0 - p.du[i]).abs());
    }
    let ip = prm.integrator;
    let a_max = a0_sq.max(a1_sq).sqrt();
    let dt_force = if a_max > 0.0 {
        ip.c_force * (p.h[i] / a_max).sqrt()
    } else {
        f64::INFINITY
    };
    error_step(dt, err, ip.tol)
        .min(dt_force)
        .min(courant(p, prm, i))
}

/// The deepest step bin: steps down to dt_max/2^40, 1e-12 of dt_max, the stall floor.
pub const MAX_BIN: u32 = 40;

/// The bin of a step (spec §11): the smallest n with dt_max/2^n ≤ dt, i.e. the longest bin
/// step that does not exceed dt; 0 for dt ≥ dt_max, [`MAX_BIN`] for dt too small (or 0).
pub fn bin_of(dt: f64, dt_max: f64) -> u32 {
    if dt >= dt_max {
        return 0;
    }
    if dt.is_nan() || dt <= 0.0 {
        return MAX_BIN;
    }
    let n = (dt_max / dt).log2().ceil().clamp(0.0, MAX_BIN as f64) as u32;
    // guard the rounding of log2 next to powers of two
    if n > 0 && bin_step(n - 1, dt_max) <= dt {
        n - 1
    } else {
        n
    }
}

/// The step of bin n: dt_max/2^n.
pub fn bin_step(n: u32, dt_max: f64) -> f64 {
    dt_max / (1u64 << n.min(MAX_BIN)) as f64
}

/// The next step from the criteria's `wanted` after a step of `dt` that ended at `t`:
/// without bins, min(wanted, 2 dt, dt_max); with sphNG's bins (spec §11), the largest bin
/// step ≤ wanted when wanted < 0.97 dt, twice dt when wanted ≥ 2 dt and t is a multiple of
/// 2 dt, else dt again.
pub fn next_step(prm: &RunParams, dt: f64, wanted: f64, t: f64) -> f64 {
    let dt_max = prm.integrator.dt_max;
    if !prm.integrator.step_bins {
        return wanted.min(2.0 * dt).min(dt_max);
    }
    let dt = bin_step(bin_of(dt, dt_max), dt_max);
    if wanted < 0.97 * dt {
        bin_step(bin_of(wanted, dt_max), dt_max)
    } else if wanted >= 2.0 * dt && dt < dt_max && synchronised(t, 2.0 * dt) {
        2.0 * dt
    } else {
        dt
    }
}

/// Whether t is a whole multiple of `step` (to round-off).
fn synchronised(t: f64, step: f64) -> bool {
    let k = (t / step).round();
    (t - k * step).abs() <= 1e-9 * step
}

/// The sinks' step from the same error estimate at their own tolerance (sphNG: 1e-9).
fn sink_step(p: &Particles, prm: &RunParams, s: &StepStart, dt: f64) -> f64 {
    let [_, v0, a0] = &s.sinks;
    sink_error_step(p, prm, v0, a0, dt)
}

/// The sinks' step after a step of `dt` from velocities `v0` and accelerations `a0` to
/// their current state, at the sink tolerance; infinite without sinks.
pub(crate) fn sink_error_step(
    p: &Particles,
    prm: &RunParams,
    v0: &[Vec<f64>; 3],
    a0: &[Vec<f64>; 3],
    dt: f64,
) -> f64 {
    let Some(sp) = &prm.sinks else {
        return f64::INFINITY;
    };
    let sk = &p.sinks;
    (0..sk.len())
        .map(|j| {
            let err = (0..3).fold(0.0f64, |e, d| {
                e.max((v0[d][j] - sk.vel[d][j]).abs())
                    .max((a0[d][j] - sk.acc[d][j]).abs())
            });
            error_step(dt, err, sp.tol)
        })
        .fold(f64::INFINITY, f64::min)
}

/// sphNG's Courant criterion (spec §11), with the MHD and cleaning speeds:
/// Δt_C = C h / [h|∇·v| + c_f f + 1.2 (α̂ c_f + 2α h|∇·v| if ∇·v < 0)],
/// c_f = sqrt(c² + v_A²), α̂ = max(α, α_B), f = max(f_clean, 1) with cleaning (a cleaning
/// speed below c_f does not relax the step), else 1.
pub fn courant(p: &Particles, prm: &RunParams, i: usize) -> f64 {
    let (_, c) = pressure_sound_speed(&prm.eos, p.rho[i], p.u[i]);
    let (c_f, alpha_hat, clean) = match (&prm.mhd, p.mhd) {
        (Some(m), true) => {
            let f = if m.cleaning { m.f_clean.max(1.0) } else { 1.0 };
            let c_f = magnetosonic_speed(c, p.b2(i), p.rho[i]);
            (c_f, p.alpha[i].max(p.alpha_b[i]), f)
        }
        _ => (c, p.alpha[i], 1.0),
    };
    let h = p.h[i];
    let hdivv = h * p.divv[i].abs();
    let alpha = p.alpha[i];
    let compress = if p.divv[i] < 0.0 {
        alpha_hat * c_f + 2.0 * alpha * hdivv
    } else {
        0.0
    };
    let denom = hdivv + c_f * clean + 1.2 * compress;
    if denom > 0.0 {
        prm.integrator.c_courant * h / denom
    } else {
        f64::INFINITY
    }
}

/// Fraction of the Courant and force criteria taken for the first step, which has no error
/// estimate yet; error control then doubles it step by step.
const FIRST_STEP_FRACTION: f64 = 1.0 / 16.0;

/// The first step of particle i, before any error estimate exists: a fraction of its
/// Courant and force criteria, capped by `integrator.dt_initial` when set and by `dt_max`.
pub(crate) fn initial_particle_step(p: &Particles, prm: &RunParams, i: usize) -> f64 {
    let ip = prm.integrator;
    let a = (0..3).map(|d| p.acc[d][i].powi(2)).sum::<f64>().sqrt();
    let dt_force = if a > 0.0 {
        ip.c_force * (p.h[i] / a).sqrt()
    } else {
        f64::INFINITY
    };
    let dt = dt_force.min(courant(p, prm, i)) * FIRST_STEP_FRACTION;
    let dt = if ip.dt_initial > 0.0 {
        dt.min(ip.dt_initial)
    } else {
        dt
    };
    dt.min(ip.dt_max)
}

/// The first global step: the shortest first step of any particle (`dt_initial`, or
/// `dt_max`, without gas).
pub fn initial_step(p: &Particles, prm: &RunParams) -> f64 {
    let ip = prm.integrator;
    let no_gas = if ip.dt_initial > 0.0 {
        ip.dt_initial.min(ip.dt_max)
    } else {
        ip.dt_max
    };
    let dt = (0..p.len())
        .into_par_iter()
        .map(|i| initial_particle_step(p, prm, i))
        .reduce(|| no_gas, f64::min);
    if ip.step_bins {
        bin_step(bin_of(dt, ip.dt_max), ip.dt_max)
    } else {
        dt
    }
}

#[cfg(test)]
mod tests {
    //! U10 of tests.md.
    use super::*;

    #[test]
    fn u10_bins_of_the_block_steps() {
        let dt_max = 2.0 * std::f64::consts::PI / 16.0;
        for n in 0..MAX_BIN {
            assert_eq!(bin_of(bin_step(n, dt_max), dt_max), n);
            // anything between two bin steps falls in the longer bin below it
            assert_eq!(bin_of(0.75 * bin_step(n, dt_max), dt_max), n + 1);
        }
        assert_eq!(bin_of(1e300, dt_max), 0);
        assert_eq!(bin_of(0.0, dt_max), MAX_BIN);
        assert_eq!(bin_of(1e-300, dt_max), MAX_BIN);
        // another dt_max keeps the step's fraction of it
        for n in 0..20 {
            let frac = bin_step(n, dt_max) / dt_max;
            assert_eq!(bin_of(frac * 3.0, 3.0), n);
        }
    }
}
