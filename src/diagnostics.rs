//! Global sums for the evolution log: energies, momenta, extremes (spec equations.md §14).
//! Sums run over particles in index order, so they do not depend on the thread count.

use crate::eos::pressure_sound_speed;
use crate::magnetic::{cleaning_speed, psi_physical};
use crate::params::RunParams;
use crate::particles::Particles;

/// One row of `evolution.ev`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Totals {
    pub ekin: f64,
    pub etherm: f64,
    pub emag: f64,
    pub epot: f64,
    pub epsi: f64,
    pub etot: f64,
    pub momentum: [f64; 3],
    pub angular_momentum: [f64; 3],
    pub rho_max: f64,
    pub divb_mean: f64,
    pub divb_max: f64,
    pub v_max: f64,
    pub nsink: usize,
    pub msink_total: f64,
    pub maccreted_total: f64,
    pub dt_min: f64,
    pub n_active: usize,
}

/// h|∇·B|/|B| of particle i (0 where B = 0): the divergence-error measure of the log.
pub fn divb_error(p: &Particles, i: usize) -> f64 {
    let b = p.b2(i).sqrt();
    if b > 0.0 {
        p.h[i] * p.divb[i].abs() / b
    } else {
        0.0
    }
}

/// Totals of the gas: kinetic, thermal, magnetic, gravitational and cleaning energies,
/// momenta, extremes and the divergence error.
pub fn totals(p: &Particles, prm: &RunParams) -> Totals {
    let mut t = Totals {
        dt_min: f64::INFINITY,
        n_active: p.len(),
        ..Default::default()
    };
    for i in 0..p.len() {
        let m = p.mass[i];
        let v = [p.vel[0][i], p.vel[1][i], p.vel[2][i]];
        let x = [p.pos[0][i], p.pos[1][i], p.pos[2][i]];
        let v2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        t.ekin += 0.5 * m * v2;
        t.etherm += m * p.u[i];
        // E_grav = ½ Σ m Φ (spec §8); Φ is zero without self-gravity
        t.epot += 0.5 * m * p.gpot[i];
        for (p, v) in t.momentum.iter_mut().zip(v) {
            *p += m * v;
        }
        t.angular_momentum[0] += m * (x[1] * v[2] - x[2] * v[1]);
        t.angular_momentum[1] += m * (x[2] * v[0] - x[0] * v[2]);
        t.angular_momentum[2] += m * (x[0] * v[1] - x[1] * v[0]);
        t.rho_max = t.rho_max.max(p.rho[i]);
        t.v_max = t.v_max.max(v2.sqrt());
        if p.dt[i] > 0.0 {
            t.dt_min = t.dt_min.min(p.dt[i]);
        }
        if let (true, Some(mhd)) = (p.mhd, &prm.mhd) {
            let rho = p.rho[i];
            let b2 = p.b2(i);
            t.emag += 0.5 * m * b2 / rho;
            if mhd.cleaning {
                // E_ψ = Σ m ψ²/(2 ρ c_h²) (spec §7)
                let (_, c) = pressure_sound_speed(&prm.eos, rho, p.u[i]);
                let c_h = cleaning_speed(c, b2, rho, mhd);
                let psi = psi_physical(p.psi[i], c_h, mhd);
                if c_h > 0.0 {
                    t.epsi += 0.5 * m * psi * psi / (rho * c_h * c_h);
                }
            }
            let e = divb_error(p, i);
            t.divb_mean += e;
            t.divb_max = t.divb_max.max(e);
        }
    }
    let sk = &p.sinks;
    for s in 0..sk.len() {
        let (m, v) = (sk.mass[s], sk.velocity(s));
        t.ekin += 0.5 * m * v.iter().map(|c| c * c).sum::<f64>();
        // ½ Σ_gas m Φ counts half of each gas–sink pair; the sinks' ½ M Φ the other half
        t.epot += 0.5 * m * sk.gpot[s];
        for d in 0..3 {
            t.momentum[d] += m * v[d];
        }
        t.msink_total += m;
        t.maccreted_total += sk.m_accreted[s];
    }
    let l_sinks = sk.angular_momentum();
    for d in 0..3 {
        t.angular_momentum[d] += l_sinks[d];
    }
    t.nsink = sk.len();
    t.divb_mean /= p.len().max(1) as f64;
    if !t.dt_min.is_finite() {
        t.dt_min = 0.0;
    }
    t.etot = t.ekin + t.etherm + t.emag + t.epot + t.epsi;
    t
}

/// Largest component of the total momentum relative to Σ m|v|: the conservation measure of
/// the tests (0 to round-off for pairwise-antisymmetric forces).
pub fn relative_momentum(p: &Particles) -> f64 {
    let mut t = [0.0f64; 3];
    for i in 0..p.len() {
        for (t, v) in t.iter_mut().zip(&p.vel) {
            *t += p.mass[i] * v[i];
        }
    }
    let scale: f64 = (0..p.len())
        .map(|i| p.mass[i] * (0..3).map(|d| p.vel[d][i].powi(2)).sum::<f64>().sqrt())
        .sum();
    t.iter().fold(0.0f64, |m, v| m.max(v.abs())) / scale
}
