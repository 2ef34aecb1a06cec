//! Per-particle magnetic quantities: B = ρ (B/ρ) at the new densities, the signal and
//! cleaning speeds, ψ, and what the force pass derives from the field gradient ∂_j B^i
//! (spec §2, h_a only): the difference-form ∇·B (which the cleaning uses, spec §7), ∇×B
//! (the current density) and the Tricco & Price (2013) resistivity switch α_B.

use crate::eos::pressure_sound_speed;
use crate::params::{EosParams, MhdParams, PsiForm};
use crate::particles::Particles;
use rayon::prelude::*;

/// sqrt(c² + v_A²) = sqrt(c² + B²/ρ) (μ0 = 1): the fast speed across the field, the
/// signal speed of the switches and of the timestep (spec §6.1, §11).
pub fn magnetosonic_speed(c_sound: f64, b2: f64, rho: f64) -> f64 {
    (c_sound * c_sound + b2 / rho).sqrt()
}

/// The cleaning speed c_h = f_clean sqrt(c² + v_A²) (spec §7).
pub fn cleaning_speed(c_sound: f64, b2: f64, rho: f64, mhd: &MhdParams) -> f64 {
    mhd.f_clean * magnetosonic_speed(c_sound, b2, rho)
}

/// ψ itself from the evolved cleaning variable ψ/c_h or ψ (`mhd.psi_form`).
pub fn psi_physical(psi: f64, c_h: f64, mhd: &MhdParams) -> f64 {
    match mhd.psi_form {
        PsiForm::OverCh => c_h * psi,
        PsiForm::Psi => psi,
    }
}

/// ψ of particle i, whose sound speed is `c_sound`.
pub fn psi_of(p: &Particles, i: usize, c_sound: f64, mhd: &MhdParams) -> f64 {
    psi_physical(
        p.psi[i],
        cleaning_speed(c_sound, p.b2(i), p.rho[i], mhd),
        mhd,
    )
}

/// ψ of particle i, with its sound speed from the equation of state.
pub fn psi_under_eos(p: &Particles, i: usize, eos: &EosParams, mhd: &MhdParams) -> f64 {
    psi_of(p, i, pressure_sound_speed(eos, p.rho[i], p.u[i]).1, mhd)
}

/// Re-expresses every particle's evolved cleaning variable under `new` parameters (a run
/// resumed with another `mhd.psi_form`, `mhd.f_clean` or equation of state), so that ψ
/// itself carries over unchanged: ψ/c_h evolved under one c_h is a different ψ under
/// another. Reads B and ρ as they stand (a snapshot's).
pub fn carry_psi_over(
    p: &mut Particles,
    old: (&EosParams, &MhdParams),
    new: (&EosParams, &MhdParams),
) {
    for i in 0..p.len() {
        let psi = psi_under_eos(p, i, old.0, old.1);
        p.psi[i] = match new.1.psi_form {
            PsiForm::Psi => psi,
            PsiForm::OverCh => {
                let c_sound = pressure_sound_speed(new.0, p.rho[i], p.u[i]).1;
                let c_h = cleaning_speed(c_sound, p.b2(i), p.rho[i], new.1);
                if c_h > 0.0 {
                    psi / c_h
                } else {
                    0.0
                }
            }
        };
    }
}

/// Sets B = ρ (B/ρ) from the evolved B/ρ at the converged densities, before the force
/// pass: of the particles `only` (in order), or of every particle.
pub fn set_field(parts: &mut Particles, only: Option<&[usize]>) {
    for d in 0..3 {
        let (bfield, b_rho, rho) = (&mut parts.bfield[d], &parts.b_rho[d], &parts.rho);
        match only {
            None => bfield
                .par_iter_mut()
                .zip(b_rho)
                .zip(rho)
                .for_each(|((b, br), r)| *b = br * r),
            Some(only) => {
                for &i in only {
                    bfield[i] = b_rho[i] * rho[i];
                }
            }
        }
    }
}

/// What the field gradient of one particle gives: ∇·B, ∇×B and α_B.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FieldDerivatives {
    pub divb: f64,
    pub curlb: [f64; 3],
    pub alpha_b: f64,
}

impl FieldDerivatives {
    /// From `grad` = ∂_j B^i (row i, column j) of a particle with smoothing length `h`
    /// and field `b`. With `mhd.resistivity_switch`, α_B = clamp(h|∇B|/|B|, α_B,min,
    /// α_B,max) (Tricco & Price 2013, spec §6.2; |∇B| the Frobenius norm): set, not
    /// integrated, and used by the next evaluation's force pass, as in sphNG (its step
    /// sets the switch from the derivatives just computed); otherwise α_B = `mhd.alpha_b`.
    pub fn new(grad: &[[f64; 3]; 3], h: f64, b: [f64; 3], mhd: &MhdParams) -> Self {
        let grad_norm = grad.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
        let b_norm = b.iter().map(|x| x * x).sum::<f64>().sqrt();
        let alpha_b = if !mhd.resistivity_switch {
            mhd.alpha_b
        } else if b_norm > 0.0 {
            (h * grad_norm / b_norm).clamp(mhd.alpha_b_min, mhd.alpha_b_max)
        } else {
            mhd.alpha_b_min
        };
        let g = grad;
        Self {
            divb: g[0][0] + g[1][1] + g[2][2],
            curlb: [g[2][1] - g[1][2], g[0][2] - g[2][0], g[1][0] - g[0][1]],
            alpha_b,
        }
    }
}
