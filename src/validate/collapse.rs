//! `lodestar validate collapse`: tests.md P2 at reduced resolution, both formalisms. Each run
//! goes from the setup through sink formation, average-h to 1.05 t_ff (issue 6: carry on at
//! least that far where Phantom stops at 1.022), standard to 1.03; the checks are the sink's
//! formation time, the average-h outflow at 1.021 t_ff (its speeds and its balance across the
//! disc plane) and the standard form's explosion, by the largest speed away from the sink at
//! any snapshot. Both formalisms then run again without artificial resistivity to 1.10 t_ff,
//! by when the standard form's explosion has flung gas at its fastest at 1e4 particles
//! (docs/validation.md, P2) and average-h is quiet. Each run lives in `OUT/<formalism>/`
//! (`OUT/no-resistivity/<formalism>/` without resistivity: its setup, its newest snapshots,
//! `check.h5` at the check time for pictures, and `progress.ev`) and resumes from there after
//! an interruption.

use super::Report;
use crate::analysis::outflow::{outflow, Outflow, OutflowOptions};
use crate::error::{Error, Result};
use crate::evlog::{self, EvLog};
use crate::params::{Formalism, RunParams};
use crate::setup::collapse::{collapse, CollapseOptions, UNITS};
use crate::simulation::{newest_readable, Simulation};
use crate::snapshot::{self, snapshot_path};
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
    /// the largest speed away from the sink within 2000 au at any of the run's snapshots
    /// (every 0.005 t_ff) \[km/s\] (NaN if none): an explosion's peak, which passes as the
    /// flung gas slows
    pub v_away_peak: f64,
}

/// The artificial resistivity of a collapse run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Resistivity {
    /// the paper's: the Tricco & Price (2013) switch with the fast-speed signal (spec §6.2)
    Paper,
    /// none: α_B = 0 and no switch
    Off,
}

impl Resistivity {
    /// Sets the resistivity of `params` (a setup's, which has the paper's).
    pub fn apply(self, params: &mut RunParams) {
        if let (Resistivity::Off, Some(mhd)) = (self, params.mhd.as_mut()) {
            mhd.resistivity_switch = false;
            mhd.alpha_b = 0.0;
        }
    }

    /// The run folder of `formalism` under `out`.
    fn dir(self, out: &Path, formalism: Formalism) -> std::path::PathBuf {
        match self {
            Resistivity::Paper => out.join(formalism.name()),
            Resistivity::Off => out.join("no-resistivity").join(formalism.name()),
        }
    }
}

/// Interval between the snapshots a run keeps for its resume \[t_ff\].
const STEP_TFF: f64 = 0.005;
/// The run's progress, a row a snapshot (an `.ev` log): time, wall seconds and
/// particle-updates summed over every invocation that worked on it, ρ_max, the number of
/// sinks and the largest speed away from the sink ([`Outflow::v_max`]), in code units.
const PROGRESS: &str = "progress.ev";
const PROGRESS_COLUMNS: [&str; 6] = [
    "time",
    "wall_s",
    "particle_updates",
    "rhomax",
    "nsink",
    "vmax_away",
];
/// The snapshot at the check time, for the outflow figures and pictures.
const CHECK: &str = "check.h5";

/// One row of the progress log.
#[derive(Clone, Copy, Debug)]
struct Progress {
    time: f64,
    wall_seconds: f64,
    particle_updates: u64,
    rho_max: f64,
    n_sinks: usize,
    v_away_max: f64,
}

impl Progress {
    fn values(&self) -> [f64; PROGRESS_COLUMNS.len()] {
        [
            self.time,
            self.wall_seconds,
            self.particle_updates as f64,
            self.rho_max,
            self.n_sinks as f64,
            self.v_away_max,
        ]
    }

    fn from_values(v: &[f64; PROGRESS_COLUMNS.len()]) -> Self {
        Progress {
            time: v[0],
            wall_seconds: v[1],
            particle_updates: v[2] as u64,
            rho_max: v[3],
            n_sinks: v[4] as usize,
            v_away_max: v[5],
        }
    }

    /// The rows of the log at `path` (none if there is none), or an error naming a log with
    /// other columns (an older lodestar's) or a short row.
    fn read_log(path: &Path) -> Result<Vec<Self>> {
        if !path.exists() {
            return Ok(Vec::new());
        }
        let (names, rows) = evlog::read(path)?;
        if names != PROGRESS_COLUMNS {
            return Err(Error::Usage(format!(
                "{}: columns {names:?}, where this lodestar writes {PROGRESS_COLUMNS:?}; \
                 remove the run's folder to run it again",
                path.display()
            )));
        }
        rows.iter()
            .map(|v| {
                v.as_slice().try_into().map(Self::from_values).map_err(|_| {
                    Error::Usage(format!("{}: a row of {} values", path.display(), v.len()))
                })
            })
            .collect()
    }
}

/// What the run's outflow is measured with: speeds above 2 km/s away from the sink count as
/// outflow, within 2000 au of it, and the disc is the gas within 100 au.
fn outflow_options() -> OutflowOptions {
    let v_unit = UNITS.uvel() / 1e5;
    let l_unit = UNITS.udist / AU_CM;
    OutflowOptions {
        v_threshold: 2.0 / v_unit,
        disc_radius: 100.0 / l_unit,
        max_radius: 2000.0 / l_unit,
    }
}

/// Runs the collapse of `o` with `resistivity` to `t_end` t_ff in its folder under `out`
/// ([`Resistivity::dir`]), recording the outflow at `t_check` t_ff. Every 0.005 t_ff it
/// writes a snapshot (keeping the newest two and the setup's) and a row of `progress.ev`, so
/// that a validate run again after an interruption resumes from the newest
/// ([`super::set_up_or_keep`]), with the wall time and the work of every invocation summed;
/// a finished run is only read.
pub fn collapse_run(
    o: &CollapseOptions,
    resistivity: Resistivity,
    t_check: f64,
    t_end: f64,
    out: &Path,
) -> Result<CollapseRun> {
    let o = CollapseOptions {
        t_end_tff: t_end,
        dt_out_tff: STEP_TFF,
        ..*o
    };
    let (p, mut params, summary) = collapse(&o)?;
    resistivity.apply(&mut params);
    let t_ff = summary.t_ff;
    let rho_sink = params.sinks.map_or(f64::INFINITY, |s| s.rho_crit);
    let dir = resistivity.dir(out, o.formalism);
    let label = dir.strip_prefix(out).unwrap_or(&dir).display().to_string();
    let progress_path = dir.join(PROGRESS);
    let resume = super::set_up_or_keep(&dir, (p, params))?;
    let snaps = snapshot::list_snapshots(&dir)?;
    let (mut index, _, snap) = newest_readable(if resume { &snaps } else { &snaps[..1] })?;
    // a resumed log keeps the rows up to the snapshot (the run redoes the rest)
    let mut log = if resume {
        // an older lodestar's log is refused before it is cut
        Progress::read_log(&progress_path)?;
        EvLog::resume(&progress_path, &PROGRESS_COLUMNS, snap.state.time)?
    } else {
        EvLog::create(&progress_path, &PROGRESS_COLUMNS)?
    };
    let mut rows = Progress::read_log(&progress_path)?;
    let (wall_before, updates_before) = rows
        .last()
        .map_or((0.0, 0), |r| (r.wall_seconds, r.particle_updates));
    let mut sim = Simulation::new(snap.parts, snap.params, snap.state);
    let wall = Instant::now();
    let mut run = CollapseRun {
        formalism: o.formalism,
        t_sink: f64::NAN,
        wall_to_sink_density: f64::NAN,
        wall_seconds: 0.0,
        particle_updates: 0,
        t_reached: 0.0,
        failure: None,
        at_check: None,
        v_away_peak: f64::NAN,
    };
    let check_path = dir.join(CHECK);
    let options = outflow_options();
    let step = STEP_TFF * t_ff;
    let done = |t: f64, at: f64| t >= at * t_ff * (1.0 - 1e-12);
    while !done(sim.state.time, t_end) {
        let target = (sim.state.time + step).min(t_end * t_ff);
        let target = if !done(sim.state.time, t_check) && target > t_check * t_ff {
            t_check * t_ff
        } else {
            target
        };
        if let Err(e) = sim.advance_to(target) {
            run.failure = Some(e.to_string());
            break;
        }
        if done(sim.state.time, t_check) && !check_path.exists() {
            snapshot::write(&check_path, &sim.parts, &sim.state, &sim.params)?;
        }
        index += 1;
        snapshot::write(
            &snapshot_path(&dir, index),
            &sim.parts,
            &sim.state,
            &sim.params,
        )?;
        // the newest two are kept: the newer may be damaged if an interruption came with it
        if index > 2 {
            let stale = snapshot_path(&dir, index - 2);
            match std::fs::remove_file(&stale) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(Error::io(&stale, e))
                }
                _ => {}
            }
        }
        let row = Progress {
            time: sim.state.time,
            wall_seconds: wall_before + wall.elapsed().as_secs_f64(),
            particle_updates: updates_before + sim.counters.particle_updates,
            rho_max: sim.parts.rho.iter().copied().fold(0.0, f64::max),
            n_sinks: sim.parts.sinks.len(),
            v_away_max: outflow(&sim.parts, &sim.params.domain, &options).v_max,
        };
        // the row as the log holds it, so that a resumed run sums and compares the same
        let row = Progress::from_values(&row.values().map(evlog::printed));
        log.append_values(&[row.values().to_vec()])?;
        // a line every 0.05 t_ff and when the first sink forms, for runs of hours
        let sink_formed = rows.last().is_some_and(|r| r.n_sinks == 0) && row.n_sinks > 0;
        if index % 10 == 0 || sink_formed {
            println!(
                "{}: t = {:.3} t_ff, rho_max = {:.2e} g/cm^3, {} sinks, {:.0} s, {:.3e} particle-updates",
                label,
                row.time / t_ff,
                row.rho_max * UNITS.udens(),
                row.n_sinks,
                row.wall_seconds,
                row.particle_updates as f64
            );
        }
        rows.push(row);
    }
    run.wall_to_sink_density = rows
        .iter()
        .find(|r| r.rho_max >= rho_sink || r.n_sinks > 0)
        .map_or(f64::NAN, |r| r.wall_seconds);
    if let Some(&t) = sim.parts.sinks.t_form.first() {
        run.t_sink = t / t_ff;
    }
    let v_unit = UNITS.uvel() / 1e5;
    run.v_away_peak = v_unit * rows.iter().map(|r| r.v_away_max).fold(f64::NAN, f64::max);
    if check_path.exists() {
        let mut f = outflow(
            &snapshot::read(&check_path)?.parts,
            &sim.params.domain,
            &options,
        );
        for v in [&mut f.v_max, &mut f.v_above, &mut f.v_below, &mut f.v_p99] {
            *v *= v_unit;
        }
        run.at_check = Some(f);
    }
    run.t_reached = sim.state.time / t_ff;
    run.wall_seconds = wall_before + wall.elapsed().as_secs_f64();
    run.particle_updates = updates_before + sim.counters.particle_updates;
    Ok(run)
}

/// How far the average-h run goes with the paper's resistivity \[t_ff\].
const AVERAGE_H_END: f64 = 1.05;
/// When the runs without resistivity end \[t_ff\]: at 1e4 particles the standard form's
/// explosion begins between 1.05 and 1.08 t_ff, its fastest gas peaking 0.01–0.02 t_ff later
/// (docs/validation.md, P2).
const NO_RESISTIVITY_END: f64 = 1.10;

/// Both formalisms at `n_sphere` (r_acc = `r_acc_au`), with the paper's resistivity and
/// without, checked against tests.md P2.
pub fn validate(out: &Path, n_sphere: usize, r_acc_au: f64) -> Result<Report> {
    let mut r = Report::default();
    for (resistivity, formalism) in [
        (Resistivity::Paper, Formalism::AverageH),
        (Resistivity::Paper, Formalism::Standard),
        (Resistivity::Off, Formalism::AverageH),
        (Resistivity::Off, Formalism::Standard),
    ] {
        let o = CollapseOptions {
            n_sphere,
            r_acc_au,
            formalism,
            ..CollapseOptions::default()
        };
        let (t_check, t_end) = match (resistivity, formalism) {
            (Resistivity::Paper, Formalism::AverageH) => (1.021, AVERAGE_H_END),
            (Resistivity::Paper, Formalism::Standard) => (1.021, 1.03),
            (Resistivity::Off, _) => (NO_RESISTIVITY_END, NO_RESISTIVITY_END),
        };
        let run = collapse_run(&o, resistivity, t_check, t_end, out)?;
        let label = match resistivity {
            Resistivity::Paper => formalism.name().to_string(),
            Resistivity::Off => format!("{} without resistivity", formalism.name()),
        };
        println!(
            "{label}: sink at {:.4} t_ff, rho_max = rho_sink after {:.0} s, {:.3e} particle-updates in {:.0} s, reached {:.4} t_ff{}",
            run.t_sink,
            run.wall_to_sink_density,
            run.particle_updates as f64,
            run.wall_seconds,
            run.t_reached,
            run.failure.as_ref().map_or(String::new(), |e| format!(" (stopped: {e})"))
        );
        let from = r.checks.len();
        let name = |what: &str| format!("P2 {label}, N_sphere {n_sphere}: {what}");
        r.add(
            name("sink formation [t_ff]"),
            run.t_sink,
            "0.98–1.03",
            (0.98..=1.03).contains(&run.t_sink),
        );
        let at = |what: &str| name(&format!("{t_check} t_ff: {what}"));
        let peak_name = name(&format!(
            "largest |v| away from the sink to {t_end} t_ff [km/s] (within 2000 au, every {STEP_TFF} t_ff)"
        ));
        // average-h carries on, with either resistivity, where Phantom stops at 1.022 t_ff
        if formalism == Formalism::AverageH {
            r.add(
                name("reached [t_ff], no timestep collapse"),
                run.t_reached,
                format!("≥ {t_end}"),
                run.failure.is_none() && run.t_reached >= t_end - 1e-9,
            );
        }
        match (resistivity, formalism) {
            (Resistivity::Paper, Formalism::AverageH) => {
                if let Some(f) = &run.at_check {
                    r.add(
                        at("99th percentile |v| [km/s]"),
                        f.v_p99,
                        "< 10",
                        f.v_p99 < 10.0,
                    );
                    // no outflow on either side is no balance: NaN, and missed
                    let outflow_mass = f.mass_above + f.mass_below;
                    let balance = if outflow_mass > 0.0 {
                        (f.mass_above - f.mass_below).abs() / outflow_mass
                    } else {
                        f64::NAN
                    };
                    r.add(
                        at("outflow imbalance above/below (|v_z| > 2 km/s)"),
                        balance,
                        "≤ 0.3",
                        balance <= 0.3,
                    );
                    let peak = f.v_above.max(f.v_below);
                    r.add(
                        at("peak v_z [km/s]"),
                        peak,
                        "3–8",
                        (3.0..=8.0).contains(&peak),
                    );
                }
            }
            // the explosion: the paper's "over 40 km/s" (§4.2), or a run that cannot go on
            (_, Formalism::Standard) => {
                r.add(
                    peak_name,
                    run.v_away_peak,
                    "> 20, or a crash",
                    run.failure.is_some() || run.v_away_peak > 20.0,
                );
            }
            // without resistivity, average-h carries on with no explosion
            (Resistivity::Off, Formalism::AverageH) => {
                r.add(peak_name, run.v_away_peak, "< 10", run.v_away_peak < 10.0);
            }
        }
        print!("{}", r.tail(from).render());
    }
    Ok(r)
}
