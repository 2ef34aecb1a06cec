//! Equations of state (spec equations.md §3, §10). Isothermal and barotropic runs keep a
//! per-particle isothermal constant c_s0² = (2/3) u (sphNG's convention, so a warm external
//! medium is just particles with a larger u).

use crate::params::{EosKind, EosParams};

/// Pressure and sound speed at density `rho` for specific energy `u`.
#[inline]
pub fn pressure_sound_speed(eos: &EosParams, rho: f64, u: f64) -> (f64, f64) {
    match eos.kind {
        EosKind::Adiabatic => {
            let p = (eos.gamma - 1.0) * rho * u;
            (p, (eos.gamma * p / rho).sqrt())
        }
        EosKind::Isothermal => {
            let cs2 = 2.0 / 3.0 * u;
            (cs2 * rho, cs2.sqrt())
        }
        EosKind::Barotropic => {
            let cs2 = 2.0 / 3.0 * u;
            let (p, gamma) = barotropic(cs2, rho, eos.rho_c1, eos.rho_c2);
            (p, (gamma * p / rho).sqrt())
        }
    }
}

/// Paper eq. (26): P(ρ) and the local exponent Γ (1, 7/5, 11/10) used in c² = Γ P/ρ.
#[inline]
pub fn barotropic(cs2: f64, rho: f64, rho_c1: f64, rho_c2: f64) -> (f64, f64) {
    if rho <= rho_c1 {
        (cs2 * rho, 1.0)
    } else if rho <= rho_c2 {
        (cs2 * rho_c1 * (rho / rho_c1).powf(1.4), 1.4)
    } else {
        (
            cs2 * rho_c1 * (rho_c2 / rho_c1).powf(1.4) * (rho / rho_c2).powf(1.1),
            1.1,
        )
    }
}

/// Whether u is evolved by the energy equation.
pub fn evolves_u(eos: &EosParams) -> bool {
    eos.kind == EosKind::Adiabatic
}

/// Phantom's `ieos` code for the snapshot header.
pub fn ieos(eos: &EosParams) -> i32 {
    match eos.kind {
        EosKind::Isothermal => 1,
        EosKind::Adiabatic => 2,
        EosKind::Barotropic => 8,
    }
}

#[cfg(test)]
mod tests {
    //! U13 of tests.md.
    use super::*;
    use crate::units::{Units, SOLAR_MASS_G};

    #[test]
    fn barotropic_is_continuous_with_the_paper_exponents() {
        let units = Units {
            udist: 1e16,
            umass: SOLAR_MASS_G,
        };
        let rho_c1 = 1e-14 / units.udens();
        let rho_c2 = 1e-10 / units.udens();
        assert!((rho_c1 / 5.027 - 1.0).abs() < 1e-3);
        assert!((rho_c2 / 5.027e4 - 1.0).abs() < 1e-3);
        let cs2 = 0.19097f64.powi(2);
        for rc in [rho_c1, rho_c2] {
            let below = barotropic(cs2, rc * (1.0 - 1e-15), rho_c1, rho_c2).0;
            let above = barotropic(cs2, rc * (1.0 + 1e-15), rho_c1, rho_c2).0;
            assert!(((above - below) / below).abs() < 1e-12);
        }
        assert_eq!(barotropic(cs2, 0.5 * rho_c1, rho_c1, rho_c2).1, 1.0);
        assert_eq!(barotropic(cs2, 2.0 * rho_c1, rho_c1, rho_c2).1, 1.4);
        assert_eq!(barotropic(cs2, 2.0 * rho_c2, rho_c1, rho_c2).1, 1.1);
        // the exponent really is Γ: d ln P / d ln ρ
        for rho in [0.3 * rho_c1, 30.0 * rho_c1, 30.0 * rho_c2] {
            let (p1, g) = barotropic(cs2, rho, rho_c1, rho_c2);
            let (p2, _) = barotropic(cs2, rho * (1.0 + 1e-6), rho_c1, rho_c2);
            let slope = (p2 / p1).ln() / (1.0 + 1e-6f64).ln();
            assert!((slope - g).abs() < 1e-6);
        }
        let eos = EosParams {
            kind: EosKind::Barotropic,
            gamma: 1.0,
            rho_c1,
            rho_c2,
        };
        let (p, c) = pressure_sound_speed(&eos, 2.0 * rho_c2, 1.5 * cs2);
        assert!((c * c - 1.1 * p / (2.0 * rho_c2)).abs() < 1e-14);
    }
}
