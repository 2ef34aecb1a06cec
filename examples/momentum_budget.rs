//! The net force on a snapshot, split by its source: what makes the total linear momentum
//! drift. Every particle is evaluated at the snapshot's state three times: as the run was
//! set up, without the Børve correction (χ = 0, paper eq. 18), and without self-gravity as
//! well. SPH pressure, viscosity and the rest of the magnetic stress are antisymmetric in
//! each pair, so the last total is round-off unless pairs are treated unequally; the
//! differences are the Børve term's and the gravity tree's share.
//!
//!     cargo run --release --example momentum_budget -- SNAPSHOT [--threads N]
//!
//! Prints Σ m a (gas and sinks) for each, in code units (mass × velocity / time), beside
//! Σ m |a| for scale, and where the Børve term's net force comes from: its sum over the gas
//! within spheres of growing radius about the most massive sink (nearest periodic image).

use std::path::PathBuf;

use lodestar::analysis::outflow;
use lodestar::simulation::Simulation;
use lodestar::sinks::{dot, Separation};
use lodestar::snapshot;
use lodestar::units::AU_CM;

fn net_force(sim: &Simulation) -> ([f64; 3], f64) {
    let p = &sim.parts;
    let mut total = [0.0; 3];
    let mut scale = 0.0;
    for i in 0..p.len() {
        let a = [p.acc[0][i], p.acc[1][i], p.acc[2][i]];
        for d in 0..3 {
            total[d] += p.mass[i] * a[d];
        }
        scale += p.mass[i] * (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    }
    let s = &p.sinks;
    for (d, total) in total.iter_mut().enumerate() {
        *total += (0..s.len()).map(|k| s.mass[k] * s.acc[d][k]).sum::<f64>();
    }
    (total, scale)
}

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(
        args.next()
            .ok_or("usage: momentum_budget SNAPSHOT [--threads N]")?,
    );
    let mut threads = 0;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--threads" => threads = args.next().ok_or("--threads needs a number")?.parse()?,
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()?;
    let snap = snapshot::read(&path)?;
    println!(
        "{}: t = {:.6e}, {} particles, {} sinks",
        path.display(),
        snap.state.time,
        snap.parts.len(),
        snap.parts.sinks.len()
    );
    let cases: [(&str, Option<f64>, bool); 3] = [
        ("as run", None, true),
        ("chi = 0", Some(0.0), true),
        ("chi = 0, no self-gravity", Some(0.0), false),
    ];
    let mut evaluated = Vec::new();
    for (label, chi, gravity) in cases {
        let mut params = snap.params.clone();
        if let (Some(chi), Some(m)) = (chi, params.mhd.as_mut()) {
            m.chi = chi;
        }
        if !gravity {
            params.gravity = None;
        }
        let mut sim = Simulation::new(snap.parts.clone(), params, snap.state);
        sim.evaluate()?;
        let (f, scale) = net_force(&sim);
        println!(
            "{label:>26}: sum m a = ({:+.4e}, {:+.4e}, {:+.4e})   sum m|a| = {:.4e}",
            f[0], f[1], f[2], scale
        );
        evaluated.push(sim.parts);
    }
    // the Børve term's share: the first evaluation less the second, which sorted the
    // particles alike (the same positions)
    let (as_run, without) = (&evaluated[0], &evaluated[1]);
    if as_run.id != without.id {
        return Err("the evaluations ordered the particles differently".into());
    }
    let (centre, _) = outflow::centre(&snap.parts);
    let sep = Separation::hydro(&snap.params.domain);
    let r2: Vec<f64> = (0..as_run.len())
        .map(|i| {
            let d = sep.of([0, 1, 2].map(|k| as_run.pos[k][i]), centre);
            dot(d, d)
        })
        .collect();
    let au = AU_CM / snap.units.udist;
    println!("the Børve term's net force on the gas within r of the centre (the most massive sink, or the densest gas):");
    for r_au in [2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 1e9] {
        let inside: Vec<usize> = (0..r2.len())
            .filter(|&i| r2[i] < (r_au * au) * (r_au * au))
            .collect();
        let f = [0, 1, 2].map(|d| {
            inside
                .iter()
                .map(|&i| as_run.mass[i] * (as_run.acc[d][i] - without.acc[d][i]))
                .sum::<f64>()
        });
        println!(
            "  r < {r_au:>9.0} au: {:>7} particles, ({:+.4e}, {:+.4e}, {:+.4e})",
            inside.len(),
            f[0],
            f[1],
            f[2]
        );
    }
    Ok(())
}
