//! Global sums for the evolution log: energies, momenta, extremes (spec equations.md §14).
//! Sums run over particles in index order, so they do not depend on the thread count.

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

/// Totals of the gas (hydrodynamics only: no field, no gravity, no sinks yet).
pub fn totals(p: &Particles) -> Totals {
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
    }
    if !t.dt_min.is_finite() {
        t.dt_min = 0.0;
    }
    t.etot = t.ekin + t.etherm + t.emag + t.epot + t.epsi;
    t
}

/// Largest component of the total momentum relative to Σ m|v|: the conservation measure of
/// the tests (0 to round-off for pairwise-antisymmetric forces).
pub fn relative_momentum(p: &Particles) -> f64 {
    let t = totals(p);
    let scale: f64 = (0..p.len())
        .map(|i| p.mass[i] * (0..3).map(|d| p.vel[d][i].powi(2)).sum::<f64>().sqrt())
        .sum();
    t.momentum.iter().fold(0.0f64, |m, v| m.max(v.abs())) / scale
}
