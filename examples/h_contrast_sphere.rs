//! A controlled test of the paper's §2.2 condition for the standard form's instability:
//! neighbours whose smoothing lengths differ many times over. A sphere of radius 0.35,
//! `CONTRAST` times denser than the medium around it (equal particle masses, so h differs
//! by CONTRAST^(1/3) across its surface), sits in pressure equilibrium (P = 1, each
//! particle isothermal at its own sound speed) in a uniform field at `THETA` degrees to z
//! (β = 1 in the medium), in the periodic box [−1, 1]³, without gravity or sinks.
//!
//!     cargo run --release --example h_contrast_sphere -- OUT FORMALISM CONTRAST NX THETA T_END [OMEGA]
//!     lodestar run OUT/run.toml
//!
//! NX is the medium's cubic lattice per side; the sphere's lattice is CONTRAST^(1/3) times
//! finer. With OMEGA the sphere spins about z at that angular velocity inside the medium at
//! rest, so that the neighbours of very different h also move past each other (and a field
//! at THETA ≠ 0 is wound up). The interface relaxes from the SPH density's smoothing at t = 0; an instability
//! shows as E_kin (evolution.ev, column 2) growing after that, not as the first transient.

use lodestar::params::{Domain, EosKind, Formalism};
use lodestar::particles::Particles;
use lodestar::setup::{combine_regions, cubic_lattice, mhd::mhd_params, write_setup};
use std::path::Path;

fn main() {
    if let Err(e) = run() {
        eprintln!("h_contrast_sphere: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (args, omega) = match &args[..] {
        [rest @ .., omega] if rest.len() == 6 => (rest, Some(omega)),
        _ => (&args[..], None),
    };
    let [out, formalism, contrast, nx, theta, t_end] = args else {
        return Err("usage: OUT FORMALISM CONTRAST NX THETA_DEG T_END [OMEGA]".into());
    };
    let number = |name: &str, s: &str| {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v >= 0.0)
            .ok_or(format!("{name}: not a non-negative number: {s}"))
    };
    let formalism: Formalism = formalism.parse()?;
    let (contrast, t_end) = (number("CONTRAST", contrast)?, number("T_END", t_end)?);
    let theta = number("THETA", theta)?.to_radians();
    let omega = omega.map_or(Ok(0.0), |w| number("OMEGA", w))?;
    let nx = nx
        .parse::<usize>()
        .ok()
        .filter(|&n| n >= 6)
        .ok_or("NX: a whole number ≥ 6 (2h must stay below half the box)")?;
    if contrast < 1.0 {
        return Err("CONTRAST: at least 1".into());
    }
    let domain = Domain {
        periodic: true,
        min: [-1.0; 3],
        max: [1.0; 3],
    };
    let dx = 2.0 / nx as f64;
    let (m, radius) = (dx.powi(3), 0.35);
    let lattice = |spacing: f64, half: f64| -> Result<Particles, String> {
        let mut p = Particles::default();
        cubic_lattice(&mut p, [-half; 3], [half; 3], spacing, m, |_| {
            ([0.0; 3], 0.0)
        })
        .map_err(|e| e.to_string())?;
        Ok(p)
    };
    let medium = lattice(dx, 1.0)?;
    let sphere = lattice(dx / contrast.cbrt(), 0.5)?;
    let b = [2f64.sqrt() * theta.sin(), 0.0, 2f64.sqrt() * theta.cos()];
    let in_sphere = |x: [f64; 3]| x.iter().map(|c| c * c).sum::<f64>() < radius * radius;
    // u = (3/2) P/ρ: isothermal P = (2/3) u ρ = 1 on both sides
    let p = combine_regions(&medium, &sphere, in_sphere, |x, inside| {
        if inside {
            ([-omega * x[1], omega * x[0], 0.0], 1.5 / contrast, b)
        } else {
            ([0.0; 3], 1.5, b)
        }
    });
    let mut params = mhd_params(
        "h-contrast-sphere",
        5.0 / 3.0,
        domain,
        t_end,
        t_end / 20.0,
        formalism,
    );
    params.eos.kind = EosKind::Isothermal;
    println!("{} particles -> {out}/run.toml", p.len());
    write_setup(Path::new(out), p, params, false).map_err(|e| e.to_string())
}
