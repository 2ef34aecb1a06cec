//! `lodestar validate collapse`: tests.md P2 at reduced resolution, both formalisms. Each run
//! goes from the setup through sink formation, average-h to 1.05 t_ff (issue 6: carry on at
//! least that far where Phantom stops at 1.022), standard to 1.03; the checks are the sink's
//! formation time, and at 1.021 t_ff the outflow: its speeds, its balance across the disc
//! plane, and the contrast between average-h and standard. A snapshot is written at the
//! check time into `OUT/<formalism>/` for pictures.

use super::Report;
use crate::analysis::outflow::{outflow, Outflow, OutflowOptions};
use crate::error::Result;
use crate::params::Formalism;
use crate::setup::collapse::{collapse, CollapseOptions, UNITS};
use crate::simulation::Simulation;
use crate::snapshot::{self, snapshot_path, IntegratorState};
use crate::units::AU_CM;
use std::path::Path;
use std::time::Instant;

/// What one collapse run showed.
#[derive(Clone, Debug)]
pub struct CollapseRun {
    pub formalism: Formalism,
    /// formation time of the first sink \[t_ff\] (NaN if none formed)
    pub t_sink: f64,
    /// wall time until ρ_max first reached the sink density, or a sink formed \[s\]
    pub wall_to_sink_density: f64,
    pub wall_seconds: f64,
    pub particle_updates: u64,
    /// the time the run reached \[t_ff\], and the error that stopped it early, if any
    pub t_reached: f64,
    pub failure: Option<String>,
    /// the outflow at the check time, in km/s and M_⊙ (None if the run stopped before)
    pub at_check: Option<Outflow>,
}

/// Runs the collapse of `o` to `t_end` t_ff, recording the outflow at `t_check` t_ff.
pub fn collapse_run(
    o: &CollapseOptions,
    t_check: f64,
    t_end: f64,
    out: &Path,
) -> Result<CollapseRun> {
    let wall = Instant::now();
    let (mut p, params, summary) = collapse(o)?;
    p.alpha.fill(params.viscosity.alpha);
    let t_ff = summary.t_ff;
    let rho_sink = params.sinks.map_or(f64::INFINITY, |s| s.rho_crit);
    let mut sim = Simulation::new(p, params, IntegratorState::START);
    sim.reorder();
    sim.init_field()?;
    let mut run = CollapseRun {
        formalism: o.formalism,
        t_sink: f64::NAN,
        wall_to_sink_density: f64::NAN,
        wall_seconds: 0.0,
        particle_updates: 0,
        t_reached: 0.0,
        failure: None,
        at_check: None,
    };
    let v_unit = UNITS.uvel() / 1e5;
    let l_unit = UNITS.udist / AU_CM;
    let opts = OutflowOptions {
        v_threshold: 2.0 / v_unit,
        disc_radius: 100.0 / l_unit,
        max_radius: 2000.0 / l_unit,
    };
    let step = 0.005 * t_ff;
    let mut checked = false;
    while sim.state.time < t_end * t_ff * (1.0 - 1e-12) {
        let target = (sim.state.time + step).min(t_end * t_ff);
        let target = if !checked && target > t_check * t_ff {
            t_check * t_ff
        } else {
            target
        };
        if let Err(e) = sim.advance_to(target) {
            run.failure = Some(e.to_string());
            break;
        }
        let rho_max = sim.parts.rho.iter().copied().fold(0.0, f64::max);
        if run.wall_to_sink_density.is_nan() && (rho_max >= rho_sink || !sim.parts.sinks.is_empty())
        {
            run.wall_to_sink_density = wall.elapsed().as_secs_f64();
        }
        if run.t_sink.is_nan() {
            if let Some(&t) = sim.parts.sinks.t_form.first() {
                run.t_sink = t / t_ff;
            }
        }
        if !checked && sim.state.time >= t_check * t_ff * (1.0 - 1e-12) {
            checked = true;
            let mut f = outflow(&sim.parts, &sim.params.domain, &opts);
            for v in [&mut f.v_max, &mut f.v_above, &mut f.v_below, &mut f.v_p99] {
                *v *= v_unit;
            }
            run.at_check = Some(f);
            let dir = out.join(o.formalism.name());
            std::fs::create_dir_all(&dir).map_err(|e| crate::Error::io(&dir, e))?;
            snapshot::write(&snapshot_path(&dir, 1), &sim.parts, &sim.state, &sim.params)?;
        }
    }
    run.t_reached = sim.state.time / t_ff;
    run.wall_seconds = wall.elapsed().as_secs_f64();
    run.particle_updates = sim.counters.particle_updates;
    Ok(run)
}

/// How far the average-h run goes \[t_ff\].
const AVERAGE_H_END: f64 = 1.05;

/// Both formalisms at `n_sphere` (r_acc = `r_acc_au`), checked against tests.md P2.
pub fn validate(out: &Path, n_sphere: usize, r_acc_au: f64) -> Result<Report> {
    let mut r = Report::default();
    let mut runs = Vec::new();
    for formalism in [Formalism::AverageH, Formalism::Standard] {
        let o = CollapseOptions {
            n_sphere,
            r_acc_au,
            formalism,
            ..CollapseOptions::default()
        };
        let t_end = match formalism {
            Formalism::AverageH => AVERAGE_H_END,
            Formalism::Standard => 1.03,
        };
        let run = collapse_run(&o, 1.021, t_end, out)?;
        println!(
            "{}: sink at {:.4} t_ff, rho_max = rho_sink after {:.0} s, {:.3e} particle-updates in {:.0} s, reached {:.4} t_ff{}",
            formalism.name(),
            run.t_sink,
            run.wall_to_sink_density,
            run.particle_updates as f64,
            run.wall_seconds,
            run.t_reached,
            run.failure.as_ref().map_or(String::new(), |e| format!(" (stopped: {e})"))
        );
        let from = r.checks.len();
        let name = |what: &str| format!("P2 {}, N_sphere {n_sphere}: {what}", formalism.name());
        r.add(
            name("sink formation [t_ff]"),
            run.t_sink,
            "0.98–1.03",
            (0.98..=1.03).contains(&run.t_sink),
        );
        if formalism == Formalism::AverageH {
            r.add(
                name("reached [t_ff], no timestep collapse"),
                run.t_reached,
                "≥ 1.05",
                run.failure.is_none() && run.t_reached >= AVERAGE_H_END - 1e-9,
            );
            if let Some(f) = &run.at_check {
                r.add(
                    name("1.021 t_ff: 99th percentile |v| [km/s]"),
                    f.v_p99,
                    "< 10",
                    f.v_p99 < 10.0,
                );
                let balance =
                    (f.mass_above - f.mass_below).abs() / (f.mass_above + f.mass_below).max(1e-300);
                r.add(
                    name("1.021 t_ff: outflow imbalance above/below (|v_z| > 2 km/s)"),
                    balance,
                    "≤ 0.3",
                    balance <= 0.3,
                );
                let peak = f.v_above.max(f.v_below);
                r.add(
                    name("1.021 t_ff: peak v_z [km/s]"),
                    peak,
                    "3–8",
                    (3.0..=8.0).contains(&peak),
                );
            }
        } else {
            let exploded =
                run.failure.is_some() || run.at_check.as_ref().is_some_and(|f| f.v_max > 20.0);
            r.add(
                name("max |v| at 1.021 t_ff [km/s] (or a crash)"),
                run.at_check.as_ref().map_or(f64::NAN, |f| f.v_max),
                "> 20, or a crash",
                exploded,
            );
        }
        print!("{}", r.tail(from).render());
        runs.push(run);
    }
    Ok(r)
}
