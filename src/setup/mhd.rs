//! MHD verification problems (tests.md §2, M1–M7), as thin periodic 3D slabs where the
//! problem is 1D or 2D, as Phantom sets them up. μ0 = 1, so a field of "B/sqrt(4π)" in
//! Gaussian units is entered as that number.

use super::{adiabatic_params, combine_regions, fill_lattice, shock_tube, Lattice, TubeState};
use crate::error::{Error, Result};
use crate::params::{Domain, Formalism, MhdParams, RunParams};
use crate::particles::Particles;
use std::f64::consts::PI;

/// Run parameters of an adiabatic MHD problem: the paper's MHD settings (average-h or
/// standard, χ = 1, cleaning σ = 0.8, TP13 switch α_B ∈ [0, 1]) and the Morris & Monaghan
/// viscosity switch α ∈ [0.1, 1] (paper §2.1), conductivity α_u = 1.
pub fn mhd_params(
    problem: &str,
    gamma: f64,
    domain: Domain,
    t_end: f64,
    dt_out: f64,
    formalism: Formalism,
) -> RunParams {
    let mut prm = adiabatic_params(problem, gamma, domain, t_end, dt_out);
    prm.viscosity.switch = true;
    prm.mhd = Some(MhdParams::paper(formalism));
    prm
}

#[allow(clippy::too_many_arguments)]
fn tube(
    problem: &str,
    left: TubeState,
    right: TubeState,
    gamma: f64,
    nx: usize,
    lattice: Lattice,
    t_end: f64,
    formalism: Formalism,
) -> Result<(Particles, RunParams)> {
    let (mut p, params) = shock_tube(
        problem,
        left,
        right,
        gamma,
        nx,
        12,
        lattice,
        t_end,
        t_end / 4.0,
    )?;
    p.enable_mhd();
    let mut prm = mhd_params(problem, gamma, params.domain, t_end, t_end / 4.0, formalism);
    // shock tubes: constant α = 1, as the references are computed (tests.md H1, M1)
    prm.viscosity.switch = false;
    Ok((p, prm))
}

/// Brio–Wu shock tube (tests.md M1, Ryu & Jones 5a): (ρ, P, B_y) = (1, 1, 1) | (0.125, 0.1,
/// −1), B_x = 0.75, γ = 2, t = 0.1.
pub fn briowu(
    nx: usize,
    lattice: Lattice,
    t_end: f64,
    formalism: Formalism,
) -> Result<(Particles, RunParams)> {
    let left = TubeState {
        rho: 1.0,
        pressure: 1.0,
        v: [0.0; 3],
        b: [0.75, 1.0, 0.0],
    };
    let right = TubeState {
        rho: 0.125,
        pressure: 0.1,
        v: [0.0; 3],
        b: [0.75, -1.0, 0.0],
    };
    tube("briowu", left, right, 2.0, nx, lattice, t_end, formalism)
}

/// Ryu & Jones (1995) test 2a, seven discontinuities (tests.md M2), γ = 5/3, t = 0.2.
pub fn ryu_jones_2a(
    nx: usize,
    lattice: Lattice,
    t_end: f64,
    formalism: Formalism,
) -> Result<(Particles, RunParams)> {
    let s = 1.0 / (4.0 * PI).sqrt();
    let left = TubeState {
        rho: 1.08,
        pressure: 0.95,
        v: [1.2, 0.01, 0.5],
        b: [2.0 * s, 3.6 * s, 2.0 * s],
    };
    let right = TubeState {
        rho: 1.0,
        pressure: 1.0,
        v: [0.0; 3],
        b: [2.0 * s, 4.0 * s, 2.0 * s],
    };
    tube(
        "ryu-jones-2a",
        left,
        right,
        5.0 / 3.0,
        nx,
        lattice,
        t_end,
        formalism,
    )
}

/// A thin periodic slab over [x0, x1] × [y0, y1] with `nx` close-packed particles along x
/// and `layers` layers in z; returns the spacing and the domain. The minimum image needs
/// 2h below half the thickness, so a slab whose density falls to a fraction f of its mean
/// needs about 5.3 f^(−1/3) layers.
fn slab(
    nx: usize,
    lattice: Lattice,
    layers: usize,
    x: (f64, f64),
    y: (f64, f64),
) -> Result<(f64, Domain)> {
    if nx < 8 {
        return Err(Error::param("--nx", format!("need at least 8, got {nx}")));
    }
    // `nx` sites along each row in x (Δx apart, or 2Δx/√3 on the bcc lattice)
    let dx = (x.1 - x.0) / (nx as f64 * lattice.along_row());
    let (_, layer) = lattice.row_layer();
    let wz = lattice.rows_for(layers, layer) as f64 * layer * dx;
    Ok((
        dx,
        Domain {
            periodic: true,
            min: [x.0, y.0, -0.5 * wz],
            max: [x.1, y.1, 0.5 * wz],
        },
    ))
}

/// Fills a slab at density ρ with a state per position: (v, u, B).
fn fill_slab(
    lattice: Lattice,
    domain: &Domain,
    dx: f64,
    rho: f64,
    state: impl Fn([f64; 3]) -> ([f64; 3], f64, [f64; 3]),
) -> Result<Particles> {
    let mut p = Particles::default();
    let m = rho * lattice.cell_volume() * dx.powi(3);
    fill_lattice(&mut p, lattice, domain.min, domain.max, dx, m, |x| {
        let (v, u, _) = state(x);
        (v, u)
    })?;
    // the lattice is stretched to fit the box: give each particle the exact mean density
    let volume: f64 = domain.size().iter().product();
    let m_exact = rho * volume / p.len() as f64;
    p.mass.fill(m_exact);
    p.enable_mhd();
    for i in 0..p.len() {
        let x = [p.pos[0][i], p.pos[1][i], p.pos[2][i]];
        let (_, _, b) = state(x);
        for d in 0..3 {
            p.bfield[d][i] = b[d];
        }
    }
    Ok(p)
}

/// Circularly polarised Alfvén wave along x (tests.md M3; Tóth 2000): ρ = 1, P = 0.1,
/// γ = 5/3, B_x = 1, v_⊥ = B_⊥ = 0.1 (sin 2πx, cos 2πx), wavelength 1, period 1. `nx`
/// sites per wavelength along each row (2nx planes on the bcc lattice); the wave travels
/// in −x.
pub fn alfven(
    nx: usize,
    lattice: Lattice,
    t_end: f64,
    formalism: Formalism,
) -> Result<(Particles, RunParams)> {
    // thin in y as well: 6 particles
    let (dx, mut domain) = slab(nx, lattice, 6, (0.0, 1.0), (0.0, 1.0))?;
    let (row, _) = lattice.row_layer();
    let rows = lattice.rows_for(6, row);
    domain.min[1] = -0.5 * rows as f64 * row * dx;
    domain.max[1] = 0.5 * rows as f64 * row * dx;
    let gamma = 5.0 / 3.0;
    let u = 0.1 / ((gamma - 1.0) * 1.0);
    let p = fill_slab(lattice, &domain, dx, 1.0, |x| {
        let (s, c) = (2.0 * PI * x[0]).sin_cos();
        let perp = [0.1 * s, 0.1 * c];
        ([0.0, perp[0], perp[1]], u, [1.0, perp[0], perp[1]])
    })?;
    let prm = mhd_params("alfven", gamma, domain, t_end, t_end / 4.0, formalism);
    Ok((p, prm))
}

/// Orszag–Tang vortex (tests.md M4) on the periodic unit square: ρ = 25/(36π),
/// P = 5/(12π), γ = 5/3, v = (−sin 2πy, sin 2πx), B = B0 (−sin 2πy, sin 4πx), B0 = 1/√4π.
pub fn orszag_tang(
    nx: usize,
    lattice: Lattice,
    t_end: f64,
    formalism: Formalism,
) -> Result<(Particles, RunParams)> {
    // ρ falls to 0.29 of its mean (tests.md M4)
    let (dx, domain) = slab(nx, lattice, 10, (0.0, 1.0), (0.0, 1.0))?;
    let gamma = 5.0 / 3.0;
    let rho = 25.0 / (36.0 * PI);
    let u = 5.0 / (12.0 * PI) / ((gamma - 1.0) * rho);
    let b0 = 1.0 / (4.0 * PI).sqrt();
    let tau = 2.0 * PI;
    let p = fill_slab(lattice, &domain, dx, rho, |x| {
        let v = [-(tau * x[1]).sin(), (tau * x[0]).sin(), 0.0];
        let b = [-b0 * (tau * x[1]).sin(), b0 * (2.0 * tau * x[0]).sin(), 0.0];
        (v, u, b)
    })?;
    let prm = mhd_params("orszag-tang", gamma, domain, t_end, t_end / 4.0, formalism);
    Ok((p, prm))
}

/// Current-loop advection (tests.md M5; Gardiner & Stone 2005) on [−1, 1] × [−½, ½]:
/// ρ = 1, P = 1, γ = 5/3, v = (2, 1), A_z = A0 (R − r) for r < R, A0 = 1e−3, R = 0.3.
pub fn current_loop(
    nx: usize,
    lattice: Lattice,
    t_end: f64,
    formalism: Formalism,
) -> Result<(Particles, RunParams)> {
    let (dx, domain) = slab(nx, lattice, 6, (-1.0, 1.0), (-0.5, 0.5))?;
    let gamma = 5.0 / 3.0;
    let u = 1.0 / ((gamma - 1.0) * 1.0);
    let (a0, r0) = (1e-3, 0.3);
    let p = fill_slab(lattice, &domain, dx, 1.0, |x| {
        let r = x[0].hypot(x[1]);
        let b = if r < r0 && r > 0.0 {
            [-a0 * x[1] / r, a0 * x[0] / r, 0.0]
        } else {
            [0.0; 3]
        };
        ([2.0, 1.0, 0.0], u, b)
    })?;
    let prm = mhd_params("current-loop", gamma, domain, t_end, t_end / 4.0, formalism);
    Ok((p, prm))
}

/// Magnetic rotor (tests.md M6; Balsara & Spicer 1999): [−½, ½]², a disc r < 0.1 of ρ = 10
/// spinning at ω = 20 in ρ = 1 at rest, P = 1, B_x = 5/√4π, γ = 1.4. The disc is a lattice
/// twice as fine (with 10/8 of the ambient mass per particle), cut at r = 0.1.
pub fn rotor(
    nx: usize,
    lattice: Lattice,
    t_end: f64,
    formalism: Formalism,
) -> Result<(Particles, RunParams)> {
    let (dx, domain) = slab(nx, lattice, 8, (-0.5, 0.5), (-0.5, 0.5))?;
    let gamma = 1.4;
    let (r0, omega) = (0.1, 20.0);
    let bx = 5.0 / (4.0 * PI).sqrt();
    let ambient = fill_slab(lattice, &domain, dx, 1.0, |_| {
        ([0.0; 3], 0.0, [bx, 0.0, 0.0])
    })?;
    let disc = fill_slab(lattice, &domain, 0.5 * dx, 10.0, |_| {
        ([0.0; 3], 0.0, [bx, 0.0, 0.0])
    })?;
    let in_disc = |x: [f64; 3]| x[0].hypot(x[1]) < r0;
    let p = combine_regions(&ambient, &disc, in_disc, |x, inside| {
        let rho = if inside { 10.0 } else { 1.0 };
        let v = if inside {
            [-omega * x[1], omega * x[0], 0.0]
        } else {
            [0.0; 3]
        };
        (v, 1.0 / ((gamma - 1.0) * rho), [bx, 0.0, 0.0])
    });
    let prm = mhd_params("rotor", gamma, domain, t_end, t_end / 4.0, formalism);
    Ok((p, prm))
}

/// Divergence-cleaning test (tests.md M7; Tricco & Price 2012) on [−½, 1.5]²: ρ = 1, P = 6,
/// γ = 5/3, v = (1, 1) (or at rest), B_z = 1/√4π and a non-solenoidal blob
/// B_x = [(r/r0)⁸ − 2(r/r0)⁴ + 1]/√4π for r < r0 = 1/√8 about (½, ½).
pub fn divb_blob(
    nx: usize,
    lattice: Lattice,
    t_end: f64,
    moving: bool,
    formalism: Formalism,
) -> Result<(Particles, RunParams)> {
    let (dx, domain) = slab(nx, lattice, 6, (-0.5, 1.5), (-0.5, 1.5))?;
    let gamma = 5.0 / 3.0;
    let u = 6.0 / ((gamma - 1.0) * 1.0);
    let s = 1.0 / (4.0 * PI).sqrt();
    let r0 = 1.0 / 8f64.sqrt();
    let v = if moving { [1.0, 1.0, 0.0] } else { [0.0; 3] };
    let p = fill_slab(lattice, &domain, dx, 1.0, |x| {
        let r = (x[0] - 0.5).hypot(x[1] - 0.5) / r0;
        let bx = if r < 1.0 {
            s * (r.powi(8) - 2.0 * r.powi(4) + 1.0)
        } else {
            0.0
        };
        (v, u, [bx, 0.0, s])
    })?;
    let prm = mhd_params("divb-blob", gamma, domain, t_end, t_end / 4.0, formalism);
    Ok((p, prm))
}
