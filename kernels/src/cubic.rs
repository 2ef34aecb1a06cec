//! M4 cubic spline in 3D (spec equations.md §1; Monaghan 1985; paper §2.1) and the
//! Price & Monaghan (2007) softening kernel. All functions of q = r/h.

use crate::lane::Lane;
use core::f64::consts::PI;

/// Kernel support in units of h.
pub const RADIUS: f64 = 2.0;
/// 3D normalisation C = 1/π.
pub const NORM: f64 = 1.0 / PI;
/// Self-contribution f(0).
pub const F0: f64 = 1.0;
/// Softened self-potential Φk(0).
pub const PHI0: f64 = -7.0 / 5.0;
/// χ(0) = −Φk(0), the softening h-derivative self term.
pub const CHI0: f64 = 7.0 / 5.0;

/// f(q) and f'(q) (spec §1), zero for q ≥ 2. W = f/(πh³), ∂W/∂r = f'/(πh⁴).
#[inline(always)]
pub fn f_and_df<L: Lane>(q: L) -> (L, L) {
    let one = L::splat(1.0);
    let two = L::splat(2.0);
    let q2 = q * q;
    // inner branch 0 ≤ q < 1, in Horner form: 1 + q²(−3/2 + 3q/4), q(−3 + 9q/4)
    let f_in = q2.mul_add(q.mul_add(L::splat(0.75), L::splat(-1.5)), one);
    let df_in = q * q.mul_add(L::splat(2.25), L::splat(-3.0));
    // outer branch 1 ≤ q < 2
    let t = (two - q).max(L::splat(0.0));
    let t2 = t * t;
    let f_out = L::splat(0.25) * t2 * t;
    let df_out = L::splat(-0.75) * t2;
    let inner = q.lt(one);
    (
        L::select(inner, f_in, f_out),
        L::select(inner, df_in, df_out),
    )
}

/// 3f(q) + q f'(q), so that ∂W/∂h = −(3f + q f')/(πh⁴).
#[inline(always)]
pub fn dwdh_factor<L: Lane>(q: L) -> L {
    let (f, df) = f_and_df(q);
    L::splat(3.0) * f + q * df
}

/// Softened potential Φk(q) and its derivative Φk'(q) (Price & Monaghan 2007; spec §1).
#[inline(always)]
pub fn phi_and_dphi<L: Lane>(q: L) -> (L, L) {
    let one = L::splat(1.0);
    let two = L::splat(2.0);
    let q2 = q * q;
    let q3 = q2 * q;
    let q4 = q2 * q2;
    let q5 = q4 * q;
    let phi_in = L::splat(2.0 / 3.0) * q2 - L::splat(0.3) * q4 + L::splat(0.1) * q5 - L::splat(1.4);
    let dphi_in = L::splat(4.0 / 3.0) * q - L::splat(1.2) * q3 + L::splat(0.5) * q4;
    let qs = q.max(L::splat(1e-300));
    let inv_q = one / qs;
    let phi_mid = L::splat(4.0 / 3.0) * q2 - q3 + L::splat(0.3) * q4
        - L::splat(1.0 / 30.0) * q5
        - L::splat(1.6)
        + L::splat(1.0 / 15.0) * inv_q;
    let dphi_mid = L::splat(8.0 / 3.0) * q - L::splat(3.0) * q2 + L::splat(1.2) * q3
        - L::splat(1.0 / 6.0) * q4
        - L::splat(1.0 / 15.0) * inv_q * inv_q;
    let phi_out = -inv_q;
    let dphi_out = inv_q * inv_q;
    let inner = q.lt(one);
    let mid = q.lt(two);
    (
        L::select(inner, phi_in, L::select(mid, phi_mid, phi_out)),
        L::select(inner, dphi_in, L::select(mid, dphi_mid, dphi_out)),
    )
}

/// χ(q) = −Φk − qΦk', so that ∂φ/∂h = χ/h² (spec §1).
#[inline(always)]
pub fn chi<L: Lane>(q: L) -> L {
    let one = L::splat(1.0);
    let two = L::splat(2.0);
    let q2 = q * q;
    let q3 = q2 * q;
    let q4 = q2 * q2;
    let q5 = q4 * q;
    let chi_in = L::splat(-2.0) * q2 + L::splat(1.5) * q4 - L::splat(0.6) * q5 + L::splat(1.4);
    let chi_mid = L::splat(-4.0) * q2 + L::splat(4.0) * q3 - L::splat(1.5) * q4
        + L::splat(0.2) * q5
        + L::splat(1.6);
    L::select(
        q.lt(one),
        chi_in,
        L::select(q.lt(two), chi_mid, L::splat(0.0)),
    )
}

/// W(r, h) for one pair.
#[inline]
pub fn w(r: f64, h: f64) -> f64 {
    NORM * f_and_df(r / h).0 / (h * h * h)
}

/// ∂W/∂r(r, h) for one pair, F_ab(h) of the spec (≤ 0).
#[inline]
pub fn dwdr(r: f64, h: f64) -> f64 {
    let h2 = h * h;
    NORM * f_and_df(r / h).1 / (h2 * h2)
}

/// ∂W/∂h(r, h) at fixed r.
#[inline]
pub fn dwdh(r: f64, h: f64) -> f64 {
    let h2 = h * h;
    -NORM * dwdh_factor(r / h) / (h2 * h2)
}

#[cfg(test)]
mod tests {
    //! U1 of tests.md: kernel identities.
    use super::*;
    use crate::lane::Simd;

    fn fd<F: Fn(f64) -> f64>(f: F, q: f64) -> f64 {
        let e = 1e-6;
        (f(q + e) - f(q - e)) / (2.0 * e)
    }

    #[test]
    fn self_values() {
        assert_eq!(f_and_df(0.0).0, F0);
        assert_eq!(dwdh(0.0, 1.3), -3.0 / (PI * 1.3f64.powi(4)));
        assert_eq!(phi_and_dphi(0.0).0, PHI0);
        assert_eq!(chi(0.0), CHI0);
        assert_eq!(f_and_df(2.0).0, 0.0);
        assert_eq!(f_and_df(2.5).1, 0.0);
    }

    #[test]
    fn derivatives_match_finite_differences() {
        for i in 0..200 {
            // avoid the exact breakpoints where the one-sided second derivative jumps
            let q = (i as f64 + 0.5) * 2.0 / 200.0;
            let df = fd(|x| f_and_df(x).0, q);
            assert!((df - f_and_df(q).1).abs() < 2e-5, "f' at q={q}");
            let dphi = fd(|x| phi_and_dphi(x).0, q);
            assert!((dphi - phi_and_dphi(q).1).abs() < 2e-5, "Φk' at q={q}");
            let (phi, dphi) = phi_and_dphi(q);
            assert!((chi(q) + phi + q * dphi).abs() < 2e-7, "χ at q={q}");
        }
        // beyond the support the softened potential is Newtonian
        let (phi, dphi) = phi_and_dphi(2.7);
        assert!((phi + 1.0 / 2.7).abs() < 1e-15 && (dphi - 1.0 / 2.7f64.powi(2)).abs() < 1e-15);
    }

    #[test]
    fn continuity_at_breakpoints() {
        for q in [1.0f64, 2.0] {
            let (a, da) = phi_and_dphi(q - 1e-12);
            let (b, db) = phi_and_dphi(q + 1e-12);
            assert!((a - b).abs() < 1e-10 && (da - db).abs() < 1e-10);
            let (fa, dfa) = f_and_df(q - 1e-12);
            let (fb, dfb) = f_and_df(q + 1e-12);
            assert!((fa - fb).abs() < 1e-10 && (dfa - dfb).abs() < 1e-10);
        }
    }

    #[test]
    fn normalised() {
        // ∫ W d³r = 4π ∫ r² W dr with h = 1, by composite Simpson on [0, 2].
        let n = 20000;
        let dr = 2.0 / n as f64;
        let mut s = 0.0;
        for i in 0..=n {
            let r = i as f64 * dr;
            let wgt = if i == 0 || i == n {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            s += wgt * r * r * w(r, 1.0);
        }
        let integral = 4.0 * PI * s * dr / 3.0;
        assert!((integral - 1.0).abs() < 1e-6, "∫W = {integral}");
    }

    #[test]
    fn simd_equals_scalar() {
        let qs: Vec<f64> = (0..64).map(|i| i as f64 * 2.3 / 63.0).collect();
        for c in qs.chunks(Simd::WIDTH) {
            let v = <Simd as Lane>::load(c, 0);
            let (f, df) = f_and_df(v);
            let (p, dp) = phi_and_dphi(v);
            let x = chi(v);
            for (k, &q) in c.iter().enumerate() {
                assert_eq!(f.to_array()[k], f_and_df(q).0);
                assert_eq!(df.to_array()[k], f_and_df(q).1);
                assert_eq!(p.to_array()[k], phi_and_dphi(q).0);
                assert_eq!(dp.to_array()[k], phi_and_dphi(q).1);
                assert_eq!(x.to_array()[k], chi(q));
            }
        }
    }
}
