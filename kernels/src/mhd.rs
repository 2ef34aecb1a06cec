//! SPMHD pair terms (spec equations.md §4–7; μ0 = 1). One batch routine, [`mhd_pair`],
//! adds every magnetic term of a batch of pairs — magnetic pressure, the anisotropic force
//! with the Børve correction, induction, divergence cleaning, artificial resistivity, the
//! symmetric ∇·B and the field gradient — from the one [`PairKernel`] of the pair, so the
//! h̄_ab gradient of the average-h formalism is evaluated once and shared by the force and
//! the induction.

#![allow(clippy::needless_range_loop)] // vector components read best indexed

use crate::hydro::{dot, HydroSide, PairKernel};
use crate::lane::Lane;
use serde::{Deserialize, Serialize};

/// Which anisotropic-force and induction equations run (`mhd.formalism` in run.toml).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Formalism {
    /// paper eqs 21–23: ∇W(h̄_ab), h̄_ab = (h_a + h_b)/2, no Ω (the paper's method)
    AverageH,
    /// paper eqs 19–20 (χ = 1) or 15: ∇W(h_a), ∇W(h_b) with Ω
    Standard,
}

impl Formalism {
    pub fn name(self) -> &'static str {
        match self {
            Formalism::AverageH => "average-h",
            Formalism::Standard => "standard",
        }
    }
}

impl std::str::FromStr for Formalism {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "average-h" => Ok(Formalism::AverageH),
            "standard" => Ok(Formalism::Standard),
            _ => Err(format!("unknown formalism '{s}' (average-h or standard)")),
        }
    }
}

/// Signal speed of the artificial resistivity (spec §6.2; `mhd.resistivity_signal`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ResistivitySignal {
    /// The paper's (spec §6.2): ᾱ_B (v̄_s + 2|w_ab|) with the mean density ρ̄_ab
    Fast,
    /// Phantom's: |v_ab × r̂_ab| with each particle's own density
    VCrossR,
}

/// Settings of the magnetic terms, constant over a loop.
#[derive(Clone, Copy, Debug)]
pub struct MhdTerms {
    pub formalism: Formalism,
    /// Børve correction χ (paper eq. 18): 1 in the paper, 0 gives the conservative eq. 15
    pub chi: f64,
    pub resistivity: ResistivitySignal,
}

/// What the magnetic terms need to know of one particle of a pair.
#[derive(Clone, Copy)]
pub struct MhdSide<L> {
    /// B
    pub b: [L; 3],
    /// 1/(Ω ρ²): the h_a/h_b kernel terms
    pub omega_rho2_inv: L,
    /// 1/Ω
    pub omega_inv: L,
    /// the anisotropic and induction coefficient: 1/(Ω ρ²) (standard) or 1/ρ² (average-h)
    pub aniso: L,
    /// B²/(2 Ω ρ²), the magnetic pressure term
    pub pmag_term: L,
    /// ψ/(Ω ρ²), the cleaning term (ψ itself, not ψ/c_h)
    pub psi_term: L,
    /// c² + v_A², and 4c²/ρ, for the fast speed projected on r̂
    pub cw2: L,
    pub four_c2_rho_inv: L,
    pub rho: L,
    pub alpha_b: L,
}

impl<L: Lane> MhdSide<L> {
    /// The side of a particle from its hydrodynamic side, 1/ρ, the sound speed c, B, ψ
    /// (itself, not ψ/c_h) and α_B, formed per pair as [`HydroSide::new`] explains.
    #[inline(always)]
    pub fn new(
        hydro: &HydroSide<L>,
        rho_inv: L,
        c_sound: L,
        b: [L; 3],
        psi: L,
        alpha_b: L,
        formalism: Formalism,
    ) -> Self {
        let omega_rho2_inv = hydro.omega_rho_inv * rho_inv;
        let b2 = dot(b, b);
        let c2 = c_sound * c_sound;
        Self {
            b,
            omega_rho2_inv,
            omega_inv: hydro.omega_inv,
            aniso: match formalism {
                Formalism::AverageH => rho_inv * rho_inv,
                Formalism::Standard => omega_rho2_inv,
            },
            pmag_term: L::splat(0.5) * b2 * omega_rho2_inv,
            psi_term: psi * omega_rho2_inv,
            cw2: b2.mul_add(rho_inv, c2),
            four_c2_rho_inv: L::splat(4.0) * c2 * rho_inv,
            rho: hydro.rho,
            alpha_b,
        }
    }
}

/// Magnetic accumulators of particle a.
#[derive(Clone, Copy)]
pub struct MhdAcc<L> {
    /// magnetic force: isotropic plus anisotropic (with the Børve term)
    pub force: [L; 3],
    /// Σ m_b v_ab (B_a·r̂) G_a; times −(aniso)_a it is the ideal d(B/ρ)/dt (eqs 20/23)
    pub induction: [L; 3],
    /// cleaning and resistive parts of d(B/ρ)/dt, complete
    pub dbrho: [L; 3],
    /// resistive heating du/dt
    pub du: L,
    /// Σ m_b [(B_a·r̂)F_a/(Ω_aρ_a²) + (B_b·r̂)F_b/(Ω_bρ_b²)] = (∇·B/ρ)_sym (spec §4.3, D_a)
    pub div_b_sym: L,
    /// Σ m_b (B_a − B_b)^i r̂_j F_a, row i, column j: times −1/(Ω_a ρ_a) it is the field
    /// gradient ∂_j B^i_a with h_a (spec §2), whence ∇·B, ∇×B and the switch α_B
    pub grad_b: [[L; 3]; 3],
}

impl<L: Lane> Default for MhdAcc<L> {
    fn default() -> Self {
        let z = L::splat(0.0);
        Self {
            force: [z; 3],
            induction: [z; 3],
            dbrho: [z; 3],
            du: z,
            div_b_sym: z,
            grad_b: [[z; 3]; 3],
        }
    }
}

/// The fast magnetosonic speed of one side projected on r̂ (spec §6.1):
/// c_f² = ½[c² + v_A² + sqrt((c² + v_A²)² − 4c² (B·r̂)²/ρ)].
#[inline(always)]
pub fn fast_speed<L: Lane>(s: &MhdSide<L>, b_dot_rhat: L) -> L {
    let disc = s
        .cw2
        .mul_add(s.cw2, -(s.four_c2_rho_inv * b_dot_rhat * b_dot_rhat));
    (L::splat(0.5) * (s.cw2 + disc.max(L::splat(0.0)).sqrt())).sqrt()
}

/// Adds the magnetic terms of a batch of pairs. `dv` = v_a − v_b, `w` = v_ab·r̂, `v_sig` =
/// v̄_s = ½(c_f,a + c_f,b) (from [`fast_speed`], shared with the viscosity), `mb` the masses
/// (zero on padding lanes). `mb_force` is `mb` except on pairs that a sink separates, where
/// it is zero: they keep the induction and ∇·B but lose the magnetic force, the cleaning
/// and the resistivity (spec §9, sphNG `inosink`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn mhd_pair<L: Lane>(
    k: &PairKernel<L>,
    mb: L,
    mb_force: L,
    dv: [L; 3],
    w: L,
    v_sig: L,
    a: &MhdSide<L>,
    b: &MhdSide<L>,
    terms: &MhdTerms,
    acc: &mut MhdAcc<L>,
) {
    let half = L::splat(0.5);
    let ba_r = dot(a.b, k.rhat);
    let bb_r = dot(b.b, k.rhat);
    // ∇·B/ρ, symmetric (spec §4.3): always h_a, h_b with Ω
    let div_a = ba_r * a.omega_rho2_inv * k.grad_a;
    let div_b = bb_r * b.omega_rho2_inv * k.grad_b;
    acc.div_b_sym += mb * (div_a + div_b);
    // kernels of the anisotropic force and the induction (eqs 19–20 or 22–23)
    let (g_a, g_b) = match terms.formalism {
        Formalism::AverageH => (k.grad_mean, k.grad_mean),
        Formalism::Standard => (k.grad_a, k.grad_b),
    };
    // isotropic magnetic pressure (spec §4.1) and the cleaning gradient (spec §7), both
    // conjugate to the difference-form divergences, along r̂
    let f_iso = a.pmag_term.mul_add(k.grad_a, b.pmag_term * k.grad_b);
    let clean = a.psi_term.mul_add(k.grad_a, b.psi_term * k.grad_b);
    // anisotropic: Σ m_b [(1−χ) B_a (B_a·r̂) G_a c_a + (B_b − χ B_a)(B_b·r̂) G_b c_b]
    let chi = L::splat(terms.chi);
    let t_a = (L::splat(1.0) - chi) * ba_r * g_a * a.aniso;
    let t_b = bb_r * g_b * b.aniso;
    let along_ba = t_a - chi * t_b;
    for d in 0..3 {
        let f = b.b[d].mul_add(t_b, a.b[d] * along_ba) - f_iso * k.rhat[d];
        acc.force[d] = mb_force.mul_add(f, acc.force[d]);
        acc.induction[d] = (mb * ba_r * g_a).mul_add(dv[d], acc.induction[d]);
        acc.dbrho[d] = (-mb_force * clean).mul_add(k.rhat[d], acc.dbrho[d]);
    }
    // artificial resistivity (spec §6.2): d(B/ρ)_a += m_b η_ab (B_a − B_b),
    // du_a += −½ m_b η_ab |B_a − B_b|², with η_ab ≤ 0
    let eta = match terms.resistivity {
        ResistivitySignal::Fast => {
            // 1/ρ̄ as `hydro_pair` computes it, so that the two share one division
            let rho_mean_inv = L::splat(1.0) / (half * (a.rho + b.rho));
            let grad_mean = half * k.grad_a.mul_add(a.omega_inv, k.grad_b * b.omega_inv);
            half * (a.alpha_b + b.alpha_b)
                * (v_sig + L::splat(2.0) * w.abs())
                * grad_mean
                * (rho_mean_inv * rho_mean_inv)
        }
        ResistivitySignal::VCrossR => {
            let c = [
                dv[1].mul_add(k.rhat[2], -(dv[2] * k.rhat[1])),
                dv[2].mul_add(k.rhat[0], -(dv[0] * k.rhat[2])),
                dv[0].mul_add(k.rhat[1], -(dv[1] * k.rhat[0])),
            ];
            let v_sig_b = dot(c, c).sqrt();
            half * v_sig_b
                * (a.alpha_b * k.grad_a * a.omega_rho2_inv
                    + b.alpha_b * k.grad_b * b.omega_rho2_inv)
        }
    };
    let db = [a.b[0] - b.b[0], a.b[1] - b.b[1], a.b[2] - b.b[2]];
    let m_eta = mb_force * eta;
    for d in 0..3 {
        acc.dbrho[d] = m_eta.mul_add(db[d], acc.dbrho[d]);
    }
    acc.du = (-half * m_eta).mul_add(dot(db, db), acc.du);
    // the field gradient with h_a (spec §2), every pair (a sink between them included)
    let m_grad = mb * k.grad_a;
    for i in 0..3 {
        let s = m_grad * db[i];
        for j in 0..3 {
            acc.grad_b[i][j] = s.mul_add(k.rhat[j], acc.grad_b[i][j]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lane::Simd;

    fn side(seed: f64) -> MhdSide<f64> {
        MhdSide {
            b: [0.3 + seed, -0.7 * seed, 0.2],
            omega_rho2_inv: 0.9 + 0.1 * seed,
            omega_inv: 0.95 + 0.02 * seed,
            aniso: 1.1 - 0.05 * seed,
            pmag_term: 0.4 * seed,
            psi_term: 0.01 * seed,
            cw2: 1.5 + seed,
            four_c2_rho_inv: 2.0,
            rho: 1.0 + 0.3 * seed,
            alpha_b: 0.5 * seed,
        }
    }

    /// The SIMD batch gives what the scalar reference gives, lane by lane.
    #[test]
    fn simd_batch_equals_scalar_reference() {
        let n = Simd::WIDTH;
        let ds: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let t = i as f64;
                [0.1 + 0.05 * t, -0.2 + 0.03 * t, 0.07 * (t - 3.0)]
            })
            .collect();
        for formalism in [Formalism::AverageH, Formalism::Standard] {
            for resistivity in [ResistivitySignal::Fast, ResistivitySignal::VCrossR] {
                let terms = MhdTerms {
                    formalism,
                    chi: 1.0,
                    resistivity,
                };
                let (a, b) = (side(0.2), side(0.7));
                let dv = [0.1, -0.3, 0.2];
                let mut scalar = MhdAcc::<f64>::default();
                for d in &ds {
                    let k = PairKernel::new(*d, 1.0 / 0.3, 1.0 / 0.4, true);
                    let w = dot(dv, k.rhat);
                    let vs =
                        0.5 * (fast_speed(&a, dot(a.b, k.rhat)) + fast_speed(&b, dot(b.b, k.rhat)));
                    mhd_pair(&k, 0.01, 0.01, dv, w, vs, &a, &b, &terms, &mut scalar);
                }
                let load = |c: usize| Simd::load(&ds.iter().map(|d| d[c]).collect::<Vec<_>>(), 0);
                let spl = |s: &MhdSide<f64>| MhdSide::<Simd> {
                    b: s.b.map(Simd::splat),
                    omega_rho2_inv: Simd::splat(s.omega_rho2_inv),
                    omega_inv: Simd::splat(s.omega_inv),
                    aniso: Simd::splat(s.aniso),
                    pmag_term: Simd::splat(s.pmag_term),
                    psi_term: Simd::splat(s.psi_term),
                    cw2: Simd::splat(s.cw2),
                    four_c2_rho_inv: Simd::splat(s.four_c2_rho_inv),
                    rho: Simd::splat(s.rho),
                    alpha_b: Simd::splat(s.alpha_b),
                };
                let (sa, sb) = (spl(&a), spl(&b));
                let k = PairKernel::new(
                    [load(0), load(1), load(2)],
                    Simd::splat(1.0 / 0.3),
                    Simd::splat(1.0 / 0.4),
                    true,
                );
                let sdv = dv.map(Simd::splat);
                let w = dot(sdv, k.rhat);
                let vs = Simd::splat(0.5)
                    * (fast_speed(&sa, dot(sa.b, k.rhat)) + fast_speed(&sb, dot(sb.b, k.rhat)));
                let mut simd = MhdAcc::<Simd>::default();
                mhd_pair(
                    &k,
                    Simd::splat(0.01),
                    Simd::splat(0.01),
                    sdv,
                    w,
                    vs,
                    &sa,
                    &sb,
                    &terms,
                    &mut simd,
                );
                let close = |x: f64, y: Simd| {
                    let y = y.sum();
                    assert!((x - y).abs() <= 1e-13 * x.abs().max(1e-3), "{x} vs {y}");
                };
                for d in 0..3 {
                    close(scalar.force[d], simd.force[d]);
                    close(scalar.induction[d], simd.induction[d]);
                    close(scalar.dbrho[d], simd.dbrho[d]);
                }
                close(scalar.du, simd.du);
                close(scalar.div_b_sym, simd.div_b_sym);
                for i in 0..3 {
                    for j in 0..3 {
                        close(scalar.grad_b[i][j], simd.grad_b[i][j]);
                    }
                }
            }
        }
    }

    /// With B ∥ r̂ the projected fast speed is max(c, v_A); with B ⊥ r̂ it is sqrt(c² + v_A²).
    #[test]
    fn fast_speed_limits() {
        let (c2, rho, b) = (2.0f64, 1.5f64, 3.0f64);
        let va2 = b * b / rho;
        let s = MhdSide {
            b: [b, 0.0, 0.0],
            cw2: c2 + va2,
            four_c2_rho_inv: 4.0 * c2 / rho,
            ..side(0.0)
        };
        assert!((fast_speed(&s, b) - c2.max(va2).sqrt()).abs() < 1e-12);
        assert!((fast_speed(&s, 0.0) - (c2 + va2).sqrt()).abs() < 1e-12);
    }
}
