//! Units. Inside the code G = 1 and μ0 = 1 (spec equations.md §12); a run fixes its length
//! and mass units, and everything else follows. Physical units appear only at the edges
//! (setup options, snapshot headers, pictures).

use serde::{Deserialize, Serialize};

/// Gravitational constant \[cm³ g⁻¹ s⁻²\] (Phantom's value).
pub const G_CGS: f64 = 6.672041e-8;
/// Solar mass \[g\] (Phantom's value).
pub const SOLAR_MASS_G: f64 = 1.9891e33;
/// Julian-ish year used by Phantom \[s\].
pub const YEAR_S: f64 = 3.1556926e7;
/// Astronomical unit \[cm\].
pub const AU_CM: f64 = 1.496e13;

/// Code units of one run: lengths in `udist` cm, masses in `umass` g, and G = μ0 = 1.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Units {
    /// length unit \[cm\]
    pub udist: f64,
    /// mass unit \[g\]
    pub umass: f64,
}

impl Units {
    /// Dimensionless units for the verification problems (G = 1 in any units).
    pub const DIMENSIONLESS: Units = Units {
        udist: 1.0,
        umass: 1.0,
    };

    /// Whether these are the verification problems' dimensionless units (pictures and
    /// diagnostics then stay in code units rather than au, years and km/s).
    pub fn is_dimensionless(&self) -> bool {
        *self == Units::DIMENSIONLESS
    }

    /// Time unit with G = 1 \[s\]: sqrt(udist³ / (G umass)).
    pub fn utime(&self) -> f64 {
        (self.udist.powi(3) / (G_CGS * self.umass)).sqrt()
    }

    /// Magnetic field unit \[G\] such that μ0 = 1: sqrt(4π umass / udist) / utime.
    pub fn umagfd(&self) -> f64 {
        (4.0 * std::f64::consts::PI * self.umass / self.udist).sqrt() / self.utime()
    }

    /// Density unit \[g cm⁻³\].
    pub fn udens(&self) -> f64 {
        self.umass / self.udist.powi(3)
    }

    /// Velocity unit \[cm s⁻¹\].
    pub fn uvel(&self) -> f64 {
        self.udist / self.utime()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collapse_units_match_spec() {
        // spec §12: udist = 1e16 cm, umass = 1 M_sun
        let u = Units {
            udist: 1e16,
            umass: SOLAR_MASS_G,
        };
        assert!((u.utime() / 8.680e10 - 1.0).abs() < 1e-3);
        assert!((u.uvel() / 1.1520e5 - 1.0).abs() < 1e-3);
        assert!((u.udens() / 1.9891e-15 - 1.0).abs() < 1e-4);
        assert!((u.umagfd() / 1.8213e-2 - 1.0).abs() < 1e-3);
    }
}
