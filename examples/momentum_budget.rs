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
//! within spheres of growing radius about the most massive sink.

use std::path::PathBuf;

use lodestar::simulation::Simulation;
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
    let mut accelerations = Vec::new();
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
        let order = sim.parts.id.clone();
        let p = &sim.parts;
        accelerations.push((order, p.acc.clone(), p.pos.clone(), p.mass.clone()));
    }
    let s = &snap.parts.sinks;
    let Some(k) = (0..s.len()).max_by(|&a, &b| s.mass[a].total_cmp(&s.mass[b])) else {
        return Ok(());
    };
    let centre = [s.pos[0][k], s.pos[1][k], s.pos[2][k]];
    // the two evaluations sorted the particles alike (same positions); match them by id
    let (id1, acc1, pos, mass) = &accelerations[0];
    let (id0, acc0, _, _) = &accelerations[1];
    if id1 != id0 {
        return Err("the evaluations ordered the particles differently".into());
    }
    let au = AU_CM / snap.units.udist;
    println!("the Børve term's net force on the gas within r of the sink:");
    for r_au in [2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 1e9] {
        let r2 = (r_au * au) * (r_au * au);
        let mut f = [0.0; 3];
        let mut n = 0;
        for i in 0..id1.len() {
            let dx: Vec<f64> = (0..3).map(|d| pos[d][i] - centre[d]).collect();
            if dx.iter().map(|x| x * x).sum::<f64>() < r2 {
                n += 1;
                for d in 0..3 {
                    f[d] += mass[i] * (acc1[d][i] - acc0[d][i]);
                }
            }
        }
        println!(
            "  r < {r_au:>9.0} au: {n:>7} particles, ({:+.4e}, {:+.4e}, {:+.4e})",
            f[0], f[1], f[2]
        );
    }
    Ok(())
}
