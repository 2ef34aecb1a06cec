//! Exact solution of the 1D Riemann problem for an ideal gas (Toro 2009, ch. 4), used to
//! score the Sod shock tube (tests.md H1).

#[derive(Clone, Copy, Debug)]
pub struct State {
    pub rho: f64,
    pub v: f64,
    pub p: f64,
}

/// The solved star region of a Riemann problem.
#[derive(Clone, Copy, Debug)]
pub struct Riemann {
    pub left: State,
    pub right: State,
    pub gamma: f64,
    /// pressure and velocity between the two non-linear waves
    pub p_star: f64,
    pub v_star: f64,
}

fn sound(s: &State, g: f64) -> f64 {
    (g * s.p / s.rho).sqrt()
}

/// f_K(p) and its derivative (Toro eqs 4.6–4.7).
fn wave_function(p: f64, s: &State, g: f64) -> (f64, f64) {
    let c = sound(s, g);
    if p > s.p {
        let a = 2.0 / ((g + 1.0) * s.rho);
        let b = (g - 1.0) / (g + 1.0) * s.p;
        let sq = (a / (p + b)).sqrt();
        ((p - s.p) * sq, sq * (1.0 - 0.5 * (p - s.p) / (p + b)))
    } else {
        let e = (g - 1.0) / (2.0 * g);
        let f = 2.0 * c / (g - 1.0) * ((p / s.p).powf(e) - 1.0);
        (f, (p / s.p).powf(-(g + 1.0) / (2.0 * g)) / (s.rho * c))
    }
}

impl Riemann {
    pub fn solve(left: State, right: State, gamma: f64) -> Riemann {
        let mut p = 0.5 * (left.p + right.p);
        for _ in 0..100 {
            let (fl, dl) = wave_function(p, &left, gamma);
            let (fr, dr) = wave_function(p, &right, gamma);
            let step = (fl + fr + right.v - left.v) / (dl + dr);
            let p_new = (p - step).max(1e-12 * p);
            let done = (p_new - p).abs() < 1e-14 * p;
            p = p_new;
            if done {
                break;
            }
        }
        let (fl, _) = wave_function(p, &left, gamma);
        let (fr, _) = wave_function(p, &right, gamma);
        Riemann {
            left,
            right,
            gamma,
            p_star: p,
            v_star: 0.5 * (left.v + right.v) + 0.5 * (fr - fl),
        }
    }

    /// The state at similarity coordinate ξ = (x − x0)/t (Toro §4.5).
    pub fn sample(&self, xi: f64) -> State {
        let g = self.gamma;
        let (s, sign) = if xi <= self.v_star {
            (self.left, 1.0)
        } else {
            (self.right, -1.0)
        };
        // work in the frame where the wave of interest is a left wave (mirror the right side)
        let (vs, x) = (sign * self.v_star, sign * xi);
        let v = sign * s.v;
        let c = sound(&s, g);
        let ps = self.p_star;
        let out = if ps > s.p {
            let shock = v - c * ((g + 1.0) / (2.0 * g) * ps / s.p + (g - 1.0) / (2.0 * g)).sqrt();
            if x < shock {
                State {
                    rho: s.rho,
                    v,
                    p: s.p,
                }
            } else {
                let r = ps / s.p;
                let gm = (g - 1.0) / (g + 1.0);
                State {
                    rho: s.rho * (r + gm) / (gm * r + 1.0),
                    v: vs,
                    p: ps,
                }
            }
        } else {
            let head = v - c;
            let cs = c * (ps / s.p).powf((g - 1.0) / (2.0 * g));
            let tail = vs - cs;
            if x < head {
                State {
                    rho: s.rho,
                    v,
                    p: s.p,
                }
            } else if x > tail {
                State {
                    rho: s.rho * (ps / s.p).powf(1.0 / g),
                    v: vs,
                    p: ps,
                }
            } else {
                let k = 2.0 / (g + 1.0) + (g - 1.0) / ((g + 1.0) * c) * (v - x);
                State {
                    rho: s.rho * k.powf(2.0 / (g - 1.0)),
                    v: 2.0 / (g + 1.0) * (c + (g - 1.0) / 2.0 * v + x),
                    p: s.p * k.powf(2.0 * g / (g - 1.0)),
                }
            }
        };
        State {
            v: sign * out.v,
            ..out
        }
    }

    /// Shock speed into the right state (the right wave is a shock for Sod).
    pub fn right_shock_speed(&self) -> f64 {
        let g = self.gamma;
        let s = self.right;
        s.v + sound(&s, g)
            * ((g + 1.0) / (2.0 * g) * self.p_star / s.p + (g - 1.0) / (2.0 * g)).sqrt()
    }
}

/// Sod's problem (tests.md H1).
pub fn sod(gamma: f64) -> Riemann {
    Riemann::solve(
        State {
            rho: 1.0,
            v: 0.0,
            p: 1.0,
        },
        State {
            rho: 0.125,
            v: 0.0,
            p: 0.1,
        },
        gamma,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_tabulated_star_states() {
        // tests.md H1 [computed], checked against Toro
        for (g, p, u, rl, rr, shock) in [
            (1.4, 0.30313, 0.92745, 0.42632, 0.26557, 1.75216),
            (5.0 / 3.0, 0.29395, 0.84119, 0.47969, 0.22981, 1.84447),
        ] {
            let r = sod(g);
            assert!((r.p_star - p).abs() < 1e-5, "p* {}", r.p_star);
            assert!((r.v_star - u).abs() < 1e-5);
            assert!((r.sample(u - 1e-3).rho - rl).abs() < 1e-5);
            assert!(
                (r.sample(u + 1e-3).rho - rr).abs() < 1e-5,
                "rho*R {}",
                r.sample(u + 1e-3).rho
            );
            assert!((r.right_shock_speed() - shock).abs() < 1e-5);
        }
        let r = sod(5.0 / 3.0);
        assert_eq!(r.sample(-5.0).rho, 1.0);
        assert_eq!(r.sample(5.0).p, 0.1);
    }
}
