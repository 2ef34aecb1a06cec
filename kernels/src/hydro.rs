//! SPH pair terms (spec equations.md §2, §3, §6.1, §6.3). Each function adds one batch of
//! pairs (a, b_1..b_W) to per-particle accumulators; `a` is broadcast across the lanes.
//! Kernel gradients are evaluated once per pair in [`PairKernel`] and shared by every term.

use crate::cubic::{chi, f_and_df, NORM};
use crate::lane::Lane;

/// Sums for the h–ρ iteration and the velocity derivatives of particle a, gathered with
/// its own h_a (spec §2). Divide by the normalisation in [`DensitySums::finish`].
#[derive(Clone, Copy)]
pub struct DensitySums<L> {
    /// Σ m_b f(q_ab)
    pub rho: L,
    /// Σ m_b (3f + q f')(q_ab)
    pub dwdh: L,
    /// Σ m_b (v_ab·r̂) f'(q_ab)
    pub divv: L,
    /// Σ m_b (v_ab × r̂) f'(q_ab)
    pub curlv: [L; 3],
    /// neighbour count: pairs with r < 2h_a (self included), one counter per lane
    pub count: L,
    /// Σ m_b χ(q_ab), the softening's h-derivative for the gravity ζ term (self-gravity only)
    pub chi: L,
}

impl<L: Lane> Default for DensitySums<L> {
    fn default() -> Self {
        let z = L::splat(0.0);
        Self {
            rho: z,
            dwdh: z,
            divv: z,
            curlv: [z; 3],
            count: z,
            chi: z,
        }
    }
}

/// The reduced, normalised sums for one particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DensityResult {
    /// ρ_sum(h) = Σ m_b W(r_ab, h)
    pub rho_sum: f64,
    /// ∂ρ_sum/∂h = Σ m_b ∂W/∂h
    pub drho_dh: f64,
    /// Σ m_b v_ab·∇_a W_ab(h), before the −1/(Ωρ) factor
    pub divv_sum: f64,
    /// Σ m_b v_ab × ∇_a W_ab(h), before the −1/(Ωρ) factor
    pub curlv_sum: [f64; 3],
    /// neighbours inside 2h, self included
    pub count: usize,
    /// Σ m_b χ(q_ab), so that ζ = −(h/(3ρ)) Σ m_b χ/h² (spec §2); 0 unless gathered
    pub chi_sum: f64,
}

impl<L: Lane> DensitySums<L> {
    /// Adds a batch of pairs: separations d = r_a − r_b, velocity differences v_ab, masses.
    /// Returns q = r/h for [`DensitySums::add_softening`].
    #[inline(always)]
    pub fn add(&mut self, d: [L; 3], dv: [L; 3], mb: L, h_inv: L) -> L {
        let r2 = dot(d, d);
        let r = r2.sqrt();
        let q = r * h_inv;
        let (f, df) = f_and_df(q);
        let rinv = L::splat(1.0) / r.max(L::splat(1e-300));
        let mdf_r = mb * df * rinv;
        self.rho = mb.mul_add(f, self.rho);
        self.dwdh = mb.mul_add(q.mul_add(df, L::splat(3.0) * f), self.dwdh);
        self.divv = mdf_r.mul_add(dot(dv, d), self.divv);
        self.curlv[0] = mdf_r.mul_add(dv[1].mul_add(d[2], -(dv[2] * d[1])), self.curlv[0]);
        self.curlv[1] = mdf_r.mul_add(dv[2].mul_add(d[0], -(dv[0] * d[2])), self.curlv[1]);
        self.curlv[2] = mdf_r.mul_add(dv[0].mul_add(d[1], -(dv[1] * d[0])), self.curlv[2]);
        // padding lanes carry no mass
        let inside = L::and(q.lt(L::splat(2.0)), mb.gt(L::splat(0.0)));
        self.count += L::select(inside, L::splat(1.0), L::splat(0.0));
        q
    }

    /// Adds the batch's Σ m_b χ(q) for self-gravity's ζ term (spec §2).
    #[inline(always)]
    pub fn add_softening(&mut self, q: L, mb: L) {
        self.chi = mb.mul_add(chi(q), self.chi);
    }

    /// Reduces the lanes and applies the kernel normalisation for smoothing length h.
    pub fn finish(&self, h: f64) -> DensityResult {
        let h3 = h * h * h;
        let h4 = h3 * h;
        DensityResult {
            rho_sum: NORM * self.rho.sum() / h3,
            drho_dh: -NORM * self.dwdh.sum() / h4,
            divv_sum: NORM * self.divv.sum() / h4,
            curlv_sum: [
                NORM * self.curlv[0].sum() / h4,
                NORM * self.curlv[1].sum() / h4,
                NORM * self.curlv[2].sum() / h4,
            ],
            count: self.count.sum() as usize,
            chi_sum: self.chi.sum(),
        }
    }
}

/// a·b of two 3-vectors, with fused multiply-adds.
#[inline(always)]
pub fn dot<L: Lane>(a: [L; 3], b: [L; 3]) -> L {
    a[0].mul_add(b[0], a[1].mul_add(b[1], a[2] * b[2]))
}

/// Geometry and kernel gradients of a batch of pairs, evaluated once and shared by every
/// force term: r̂_ab, F_ab(h_a), F_ab(h_b) and, for the average-h MHD terms, F_ab(h̄_ab)
/// (spec §1: ∇_a W_ab(h) = r̂ F_ab(h); paper eq. 21: h̄_ab = (h_a + h_b)/2).
#[derive(Clone, Copy)]
pub struct PairKernel<L> {
    pub rhat: [L; 3],
    pub r: L,
    /// F_ab(h_a) = f'(r/h_a)/(π h_a⁴), zero beyond 2h_a
    pub grad_a: L,
    /// F_ab(h_b)
    pub grad_b: L,
    /// F_ab(h̄_ab), zero beyond 2h̄_ab; zero unless asked for
    pub grad_mean: L,
}

impl<L: Lane> PairKernel<L> {
    /// `with_mean` also evaluates the h̄_ab gradient (average-h MHD, paper eqs 22–23).
    #[inline(always)]
    pub fn new(d: [L; 3], h_inv_a: L, h_inv_b: L, with_mean: bool) -> Self {
        let r2 = dot(d, d);
        let r = r2.sqrt();
        let rinv = L::splat(1.0) / r.max(L::splat(1e-300));
        let grad_mean = if with_mean {
            // 1/h̄ = 2/(h_a + h_b) = 2 h_a⁻¹ h_b⁻¹ / (h_a⁻¹ + h_b⁻¹)
            let h_mean_inv = L::splat(2.0) * h_inv_a * h_inv_b / (h_inv_a + h_inv_b);
            gradient(r, h_mean_inv)
        } else {
            L::splat(0.0)
        };
        Self {
            rhat: [d[0] * rinv, d[1] * rinv, d[2] * rinv],
            r,
            grad_a: gradient(r, h_inv_a),
            grad_b: gradient(r, h_inv_b),
            grad_mean,
        }
    }
}

/// F(r, h) = f'(r/h)/(π h⁴), taking 1/h.
#[inline(always)]
pub fn gradient<L: Lane>(r: L, h_inv: L) -> L {
    let h_inv2 = h_inv * h_inv;
    f_and_df(r * h_inv).1 * (L::splat(NORM) * h_inv2 * h_inv2)
}

/// What the hydrodynamic force needs to know of one particle of a pair.
#[derive(Clone, Copy)]
pub struct HydroSide<L> {
    /// P/(Ω ρ²), the grad-h pressure term
    pub p_term: L,
    /// 1/Ω
    pub omega_inv: L,
    /// 1/(Ω ρ), the conductivity's kernel factor
    pub omega_rho_inv: L,
    pub rho: L,
    pub pressure: L,
    /// viscosity parameter α
    pub alpha: L,
    pub u: L,
}

impl<L: Lane> HydroSide<L> {
    /// The side of a particle from ρ, 1/ρ, 1/Ω, P, α and u. The force pass gathers these
    /// for each neighbour and forms the products here: a few multiplications cost less than
    /// a gather each. The same expressions build the particle's own side, so that the pair
    /// terms stay antisymmetric to round-off.
    #[inline(always)]
    pub fn new(rho: L, rho_inv: L, omega_inv: L, pressure: L, alpha: L, u: L) -> Self {
        let omega_rho_inv = omega_inv * rho_inv;
        Self {
            p_term: pressure * omega_rho_inv * rho_inv,
            omega_inv,
            omega_rho_inv,
            rho,
            pressure,
            alpha,
            u,
        }
    }
}

/// Switches of the dissipation terms, constant over a loop.
#[derive(Clone, Copy, Debug)]
pub struct Dissipation {
    /// artificial conductivity α_u (0 switches it off)
    pub alpha_u: f64,
    /// conductivity signal speed |w_ab| (self-gravitating runs) instead of sqrt(|ΔP|/ρ̄)
    pub conductivity_vsig_w: bool,
}

/// Force accumulators of particle a.
#[derive(Clone, Copy)]
pub struct HydroAcc<L> {
    pub a: [L; 3],
    pub du: L,
}

impl<L: Lane> Default for HydroAcc<L> {
    fn default() -> Self {
        let z = L::splat(0.0);
        Self { a: [z; 3], du: z }
    }
}

/// Adds the grad-h pressure force and pdV work (spec §3), the sphNG-form artificial
/// viscosity (spec §6.1, "β = 2α") and the artificial conductivity (spec §6.3) of a batch.
/// `dv` = v_a − v_b, `w` = v_ab·r̂, `v_sig` = v̄_s (½(c_a + c_b), or the projected fast
/// speeds of [`crate::mhd::fast_speed`] in MHD). `mb_force` is `mb` except on pairs that a
/// sink separates, where it is zero: they keep the pdV work but lose the pressure force and
/// the viscosity (spec §9, sphNG `inosink`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn hydro_pair<L: Lane>(
    k: &PairKernel<L>,
    mb: L,
    mb_force: L,
    w: L,
    v_sig: L,
    a: &HydroSide<L>,
    b: &HydroSide<L>,
    diss: &Dissipation,
    acc: &mut HydroAcc<L>,
) {
    let zero = L::splat(0.0);
    let half = L::splat(0.5);
    // pressure: −Σ m_b [P_a/(Ω_aρ_a²) F_a + P_b/(Ω_bρ_b²) F_b] r̂
    let f_pressure = a.p_term.mul_add(k.grad_a, b.p_term * k.grad_b);
    // viscosity, w < 0 only: Π = ᾱ w (2w − v̄_s)/ρ̄, F̄ = ½ [F_a/Ω_a + F_b/Ω_b]
    let grad_mean = half * k.grad_a.mul_add(a.omega_inv, k.grad_b * b.omega_inv);
    // one division for 1/ρ̄, shared with the resistivity of `mhd_pair` (the same expression)
    let rho_mean_inv = L::splat(1.0) / (half * (a.rho + b.rho));
    let alpha_mean = half * (a.alpha + b.alpha);
    let pi_visc = L::select(
        w.lt(zero),
        alpha_mean * w * (L::splat(2.0) * w - v_sig) * rho_mean_inv,
        zero,
    );
    let f_total = mb_force * pi_visc.mul_add(grad_mean, f_pressure);
    for (acc_d, rhat_d) in acc.a.iter_mut().zip(k.rhat) {
        *acc_d = (-f_total).mul_add(rhat_d, *acc_d);
    }
    let mut du = w * (mb * a.p_term * k.grad_a + mb_force * half * pi_visc * grad_mean);
    if diss.alpha_u > 0.0 {
        let v_sig_u = if diss.conductivity_vsig_w {
            w.abs()
        } else {
            ((a.pressure - b.pressure).abs() * rho_mean_inv).sqrt()
        };
        let grad_rho = half
            * k.grad_a
                .mul_add(a.omega_rho_inv, k.grad_b * b.omega_rho_inv);
        du += mb * L::splat(diss.alpha_u) * v_sig_u * (a.u - b.u) * grad_rho;
    }
    acc.du += du;
}
