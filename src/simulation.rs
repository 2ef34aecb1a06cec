//! The run: particles → tree → density → forces → integrator → output, with snapshots,
//! the evolution log and exact resumption from the newest complete snapshot.

use crate::density::{compute_density, DensityStats};
use crate::diagnostics::totals;
use crate::error::{Error, Result};
use crate::evlog::{EvLog, ACCRETION_COLUMNS, COLUMNS, SINK_COLUMNS};
use crate::force::{compute_forces, ForceStats, Thermo};
use crate::gravity::compute_gravity;
use crate::integrator::{initial_step, next_step, rkf_step};
use crate::magnetic::carry_psi_over;
use crate::morton;
use crate::neighbours::CandidateList;
use crate::params::{Domain, RunParams};
use crate::particles::{Active, Particles};
use crate::resources::ensure_simulation_fits;
use crate::sinks::{accrete, sink_gravity, try_create, Accretion, Separation};
use crate::snapshot::{self, list_snapshots, snapshot_path, IntegratorState};
use crate::tree::Tree;
use lodestar_kernels::Simd;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Which instantiation of the pair loops runs: the SIMD batches or the scalar reference.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelPath {
    Simd,
    Scalar,
}

/// Work counters of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Counters {
    /// derivative evaluations (density + force passes)
    pub evaluations: u64,
    /// particle-updates: one density + force evaluation of one particle
    pub particle_updates: u64,
    pub pairs: u64,
    pub density_seconds: f64,
    pub force_seconds: f64,
    pub gravity_seconds: f64,
    pub tree_seconds: f64,
}

pub struct Simulation {
    pub params: RunParams,
    pub parts: Particles,
    pub state: IntegratorState,
    pub kernels: KernelPath,
    pub counters: Counters,
    pub density_stats: DensityStats,
    /// particles accreted by sinks since the caller last drained this
    pub accretions: Vec<Accretion>,
    pub(crate) tree: Option<Tree>,
    /// the force pass's equation-of-state values, kept between passes
    pub(crate) thermo: Thermo,
    /// with block steps, a line on stdout at most this often from inside a block (a block
    /// near sink formation can take many minutes); None for silence
    pub progress_every: Option<Duration>,
}

/// What the passes of an evaluation use that lives as long as the simulation: the kernels
/// they run, the counters they add to and the force pass's values kept between passes.
pub(crate) struct Passes<'a> {
    pub kernels: KernelPath,
    pub counters: &'a mut Counters,
    pub thermo: &'a mut Thermo,
}

/// Density then forces of the `active` particles at the current state, with the tree
/// refreshed first; `predict` completes the state the force pass reads (see
/// [`compute_forces`]). Returns the density pass's statistics and its candidate lists.
pub(crate) fn evaluate(
    tree: &mut Tree,
    parts: &mut Particles,
    params: &RunParams,
    passes: Passes,
    active: Active,
    predict: impl FnOnce(&mut Particles, &[usize]),
) -> Result<(DensityStats, Vec<Option<CandidateList>>)> {
    let Passes {
        kernels,
        counters,
        thermo,
    } = passes;
    let t0 = Instant::now();
    let sink_sep = Separation::gravity(&params.domain, params.gravity.as_ref());
    if !active.any(0..parts.len()) {
        // a tick of the sinks' own step (it can be shorter than every gas step): they need
        // the pull of the gas where it now is, and no pass has anything to do
        sink_gravity(parts, active, sink_sep);
        counters.gravity_seconds += t0.elapsed().as_secs_f64();
        counters.evaluations += 1;
        return Ok((DensityStats::default(), vec![None; tree.groups.len()]));
    }
    tree.refresh(parts);
    let t1 = Instant::now();
    let domain = &params.domain;
    let soft = params.gravity.is_some();
    let (stats, lists) = match kernels {
        KernelPath::Simd => {
            compute_density::<Simd>(parts, tree, domain, &params.density, soft, active)?
        }
        KernelPath::Scalar => {
            compute_density::<f64>(parts, tree, domain, &params.density, soft, active)?
        }
    };
    tree.refresh_h(parts, active);
    let t3 = Instant::now();
    let fs: ForceStats = match kernels {
        KernelPath::Simd => {
            compute_forces::<Simd>(parts, tree, params, &lists, active, predict, thermo)
        }
        KernelPath::Scalar => {
            compute_forces::<f64>(parts, tree, params, &lists, active, predict, thermo)
        }
    };
    let t4 = Instant::now();
    if let Some(g) = &params.gravity {
        match kernels {
            KernelPath::Simd => compute_gravity::<Simd>(parts, tree, domain, g, active),
            KernelPath::Scalar => compute_gravity::<f64>(parts, tree, domain, g, active),
        };
    } else if !parts.sinks.is_empty() {
        // without self-gravity Φ is the sinks' alone, which sink_gravity adds
        for (i, phi) in parts.gpot.iter_mut().enumerate() {
            if active.has(i) {
                *phi = 0.0;
            }
        }
    }
    sink_gravity(parts, active, sink_sep);
    let t5 = Instant::now();
    counters.evaluations += 1;
    counters.particle_updates += active.count(parts.len()) as u64;
    counters.pairs += fs.pairs;
    counters.tree_seconds += (t1 - t0).as_secs_f64();
    counters.density_seconds += (t3 - t1).as_secs_f64();
    counters.force_seconds += (t4 - t3).as_secs_f64();
    counters.gravity_seconds += (t5 - t4).as_secs_f64();
    Ok((stats, lists))
}

impl Simulation {
    pub fn new(parts: Particles, params: RunParams, state: IntegratorState) -> Self {
        Simulation {
            params,
            parts,
            state,
            kernels: KernelPath::Simd,
            counters: Counters::default(),
            density_stats: DensityStats::default(),
            accretions: Vec::new(),
            tree: None,
            thermo: Thermo::default(),
            progress_every: None,
        }
    }

    /// Wraps positions into a periodic box, sorts the particles along the Morton curve and
    /// rebuilds the tree.
    pub fn reorder(&mut self) {
        self.sort(true);
    }

    /// Sorts the particles along the Morton curve (wrapping positions into a periodic box
    /// first if `wrap`) and rebuilds the tree. Returns the order applied: new index i holds
    /// old index order[i].
    pub(crate) fn sort(&mut self, wrap: bool) -> Vec<usize> {
        let t0 = Instant::now();
        let Domain {
            periodic, min, max, ..
        } = self.params.domain;
        if periodic && wrap {
            let size = self.params.domain.size();
            let sinks = &mut self.parts.sinks.pos;
            for d in 0..3 {
                // only what has left the box: the wrap's round-off would move the rest
                for x in self.parts.pos[d].iter_mut().chain(sinks[d].iter_mut()) {
                    if !(min[d]..max[d]).contains(x) {
                        *x = min[d] + (*x - min[d]).rem_euclid(size[d]);
                    }
                }
            }
        }
        let (lo, hi) = bounds(&self.parts, (periodic && wrap).then_some((min, max)));
        // one cube for the keys, so tree cells are cubes even in thin slabs
        let side = (0..3).map(|d| hi[d] - lo[d]).fold(1e-300, f64::max);
        let size = [side; 3];
        let (keys, order) = morton::sort_order(&self.parts.pos, &self.parts.id, lo, size);
        self.parts.permute(&order);
        self.tree = Some(Tree::build(&keys, &self.parts));
        self.counters.tree_seconds += t0.elapsed().as_secs_f64();
        order
    }

    /// The tree of the current particle order (built by [`Simulation::reorder`]).
    pub fn tree(&self) -> &Tree {
        self.tree.as_ref().expect("reorder() builds the tree")
    }

    /// Recomputes the densities (and smoothing lengths) alone, at the current state.
    pub fn density(&mut self) -> Result<()> {
        if self.tree.is_none() {
            self.reorder();
        }
        let tree = self.tree.as_mut().expect("tree built");
        tree.refresh(&self.parts);
        let (p, prm) = (&mut self.parts, &self.params);
        let (domain, dens, soft) = (&prm.domain, &prm.density, prm.gravity.is_some());
        let all = Active::All;
        self.density_stats = match self.kernels {
            KernelPath::Simd => compute_density::<Simd>(p, tree, domain, dens, soft, all)?.0,
            KernelPath::Scalar => compute_density::<f64>(p, tree, domain, dens, soft, all)?.0,
        };
        // the boxes' h_max must be those of the new h: gravity's opening rule reads them
        tree.refresh_h(p, all);
        Ok(())
    }

    /// Sets the evolved field variable B/ρ from the particles' B (as a setup gives it) at
    /// the converged densities, then evaluates once so that the resistivity switch α_B,
    /// which each force pass sets for the next evaluation, starts from the initial field
    /// (the derivatives of that evaluation are not kept).
    pub fn init_field(&mut self) -> Result<()> {
        self.density()?;
        let p = &mut self.parts;
        for d in 0..3 {
            for i in 0..p.len() {
                p.b_rho[d][i] = p.bfield[d][i] / p.rho[i];
            }
        }
        self.evaluate_active(Active::All)
    }

    /// Recomputes density and forces at the current state.
    pub fn evaluate(&mut self) -> Result<()> {
        self.evaluate_active(Active::All)?;
        self.state.have_derivatives = true;
        Ok(())
    }

    /// Recomputes density and forces of the `active` particles at the current state, the
    /// others serving as neighbours with the values they hold (a block step's evaluation).
    pub fn evaluate_active(&mut self, active: Active) -> Result<()> {
        if self.tree.is_none() {
            self.reorder();
        }
        let tree = self.tree.as_mut().expect("tree built");
        self.density_stats = evaluate(
            tree,
            &mut self.parts,
            &self.params,
            Passes {
                kernels: self.kernels,
                counters: &mut self.counters,
                thermo: &mut self.thermo,
            },
            active,
            |_, _| {},
        )?
        .0;
        Ok(())
    }

    /// One global RKF1(2) step of length `dt`.
    pub fn step(&mut self, dt: f64) -> Result<()> {
        if !self.state.have_derivatives {
            self.evaluate()?;
        }
        self.reorder();
        let tree = self.tree.as_mut().expect("tree built");
        let (params, kernels, counters) = (&self.params, self.kernels, &mut self.counters);
        let thermo = &mut self.thermo;
        let mut last_stats = DensityStats::default();
        let mut eval = |p: &mut Particles| {
            let passes = Passes {
                kernels,
                counters: &mut *counters,
                thermo: &mut *thermo,
            };
            last_stats = evaluate(tree, p, params, passes, Active::All, |_, _| {})?.0;
            Ok(())
        };
        let wanted = rkf_step(&mut self.parts, &self.params, dt, &mut eval)?;
        let dt_next = next_step(&self.params, dt, wanted, self.state.time + dt);
        // a step that no longer advances the time is a stalled run, not a slow one
        let floor = MIN_STEP_FRACTION * self.params.run.t_end.max(self.state.time);
        if dt_next.is_nan() || dt_next <= floor {
            return Err(Error::Physics(format!(
                "the timestep fell to {dt_next:.3e} at t = {:.6e} (below {floor:.1e}): {}",
                self.state.time + dt,
                stall_hint(&self.parts)
            )));
        }
        self.density_stats = last_stats;
        self.state.time += dt;
        self.state.step += 1;
        self.state.dt_next = dt_next;
        self.sink_events();
        Ok(())
    }

    /// End-of-step sink work (spec §9): unconditional accretion, then at most one new sink.
    /// Accreted particles leave their neighbours' derivatives as they were (the sink takes
    /// the mass-weighted acceleration, as Phantom does); a new sink is followed by a fresh
    /// evaluation before the next step.
    fn sink_events(&mut self) {
        let n = self.parts.len();
        let events = accrete(&mut self.parts, &self.params.domain, self.state.time);
        self.accretions.extend(events);
        if try_create(&mut self.parts, &self.params, self.state.time, Active::All).is_ok() {
            self.state.have_derivatives = false;
        }
        if self.parts.len() != n {
            self.tree = None;
        }
    }

    /// Steps until `target`, the last step shortened to land on it (no output).
    pub fn advance_to(&mut self, target: f64) -> Result<()> {
        let eps = 1e-12 * target.abs().max(1e-300);
        if !self.state.have_derivatives {
            self.evaluate()?;
        }
        while self.state.time < target - eps {
            self.advance_once(target)?;
        }
        Ok(())
    }

    /// One global step, or with block steps one block of up to dt_max, ending no later
    /// than `limit` and exactly on it when it reaches it. Returns the length advanced.
    pub fn advance_once(&mut self, limit: f64) -> Result<f64> {
        let eps = 1e-12 * limit.abs().max(1e-300);
        let t = self.state.time;
        let block = self.params.integrator.block_steps;
        let wanted = if block {
            self.params.integrator.dt_max
        } else {
            self.next_dt()
        };
        let dt = wanted.min(limit - t);
        if block {
            self.block(dt)?;
        } else {
            self.step(dt)?;
        }
        if t + dt >= limit - eps {
            self.state.time = limit;
        }
        Ok(dt)
    }

    /// The step the integrator asks for next.
    pub fn next_dt(&self) -> f64 {
        if self.state.dt_next > 0.0 {
            self.state.dt_next
        } else {
            initial_step(&self.parts, &self.params)
        }
    }
}

/// The smallest step a run may take, as a fraction of max(t_end, t).
const MIN_STEP_FRACTION: f64 = 1e-12;

/// The logs a run writes beside its snapshots (interface.md).
pub const EVOLUTION_LOG: &str = "evolution.ev";
pub const SINK_LOG: &str = "sinks.ev";
pub const ACCRETION_LOG: &str = "accretion.ev";

/// What most likely forces the step down: the closest pair of sinks, if any.
pub(crate) fn stall_hint(p: &Particles) -> String {
    let sk = &p.sinks;
    let mut closest: Option<(f64, u64, u64)> = None;
    for a in 0..sk.len() {
        for b in a + 1..sk.len() {
            let d: f64 = (0..3)
                .map(|k| (sk.pos[k][a] - sk.pos[k][b]).powi(2))
                .sum::<f64>()
                .sqrt();
            if closest.is_none_or(|c| d < c.0) {
                closest = Some((d, sk.id[a], sk.id[b]));
            }
        }
    }
    match closest {
        Some((d, a, b)) => format!(
            "sinks {a} and {b} are {d:.3e} apart (unsoftened point masses; raise sinks.r_crit or set sinks.h_soft); resume from the last snapshot after changing run.toml"
        ),
        None => "resume from the last snapshot with a smaller integrator.tol or dt_max".into(),
    }
}

/// Bounding box for the Morton keys: the periodic box, or the particles' extent.
fn bounds(p: &Particles, periodic: Option<([f64; 3], [f64; 3])>) -> ([f64; 3], [f64; 3]) {
    if let Some(b) = periodic {
        return b;
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for d in 0..3 {
        for &x in &p.pos[d] {
            lo[d] = lo[d].min(x);
            hi[d] = hi[d].max(x);
        }
    }
    (lo, hi)
}

/// What a finished run reports.
#[derive(Clone, Debug)]
pub struct RunSummary {
    pub snapshots: Vec<PathBuf>,
    pub steps: u64,
    pub time: f64,
    pub counters: Counters,
    pub wall_seconds: f64,
}

/// The newest of `snaps` that reads (`snaps` not empty). Snapshots are renamed into place only
/// when complete, so one that does not read was damaged later (a full disk, a bad copy): each
/// such newer one is moved aside to NAME.unreadable, with a warning, so that nothing is lost
/// and the resumed run writes its index afresh. With none readable, the newest's error.
pub(crate) fn newest_readable(
    snaps: &[(usize, PathBuf)],
) -> Result<(usize, PathBuf, snapshot::Snapshot)> {
    let mut damaged: Vec<(PathBuf, Error)> = Vec::new();
    for (i, path) in snaps.iter().rev() {
        match snapshot::read(path) {
            Ok(snap) => {
                for (bad, why) in damaged {
                    let aside = PathBuf::from(format!("{}.unreadable", bad.display()));
                    std::fs::rename(&bad, &aside).map_err(|e| Error::io(&bad, e))?;
                    eprintln!(
                        "warning: {why}; moved it to {} and resuming from {}",
                        aside.display(),
                        path.display()
                    );
                }
                return Ok((*i, path.clone(), snap));
            }
            // a snapshot too large for this machine is not damaged: nothing is moved
            Err(e @ Error::Memory(_)) => return Err(e),
            Err(e) => damaged.push((path.clone(), e)),
        }
    }
    // `snaps` is not empty, so neither is `damaged`; the first entry is the newest
    Err(damaged.swap_remove(0).1)
}

/// Evolves the run described by `param_path` (DIR/run.toml) from DIR's first snapshot, or
/// with `resume` from its newest readable one, writing snapshots and DIR/evolution.ev.
pub fn run(param_path: &Path, resume: bool, verbose: bool) -> Result<RunSummary> {
    let params = RunParams::load(param_path)?;
    let dir = param_path
        .parent()
        .map(|d| {
            if d.as_os_str().is_empty() {
                Path::new(".")
            } else {
                d
            }
        })
        .unwrap_or(Path::new("."));
    let snaps = list_snapshots(dir)?;
    let Some((first_index, _)) = snaps.first() else {
        return Err(Error::Usage(format!(
            "no snapshot in {}: run `lodestar setup` first",
            dir.display()
        )));
    };
    // a fresh run starts from the setup's snapshot alone
    let starts = if resume {
        &snaps[..]
    } else {
        if let Some((i, _)) = snaps.iter().find(|(i, _)| i > first_index) {
            return Err(Error::Usage(format!(
                "{} already holds snapshot {i:05} from an earlier run: use --resume to continue it, or set up a fresh directory",
                dir.display()
            )));
        }
        &snaps[..1]
    };
    let (start_index, start_path, snap) = newest_readable(starts)?;
    if snap.problem != params.run.problem {
        return Err(Error::Usage(format!(
            "{} is a `{}` snapshot but {} describes `{}`",
            start_path.display(),
            snap.problem,
            param_path.display(),
            params.run.problem
        )));
    }
    let open_log = |name: &str, columns: &'static [&'static str]| {
        let path = dir.join(name);
        if resume {
            EvLog::resume(&path, columns, snap.state.time)
        } else {
            EvLog::create(&path, columns)
        }
    };
    let mut log = open_log(EVOLUTION_LOG, &COLUMNS)?;
    let mut sink_log = open_log(SINK_LOG, &SINK_COLUMNS)?;
    let mut accretion_log = open_log(ACCRETION_LOG, &ACCRETION_COLUMNS)?;
    if snap.parts.mhd != params.mhd.is_some() {
        let has = |b: bool| if b { "has" } else { "has no" };
        return Err(Error::Usage(format!(
            "{} {} magnetic field but {} {} [mhd] section",
            start_path.display(),
            has(snap.parts.mhd),
            param_path.display(),
            has(params.mhd.is_some())
        )));
    }
    let (mut parts, mut state) = (snap.parts, snap.state);
    ensure_simulation_fits("running", parts.len())?;
    // A resume under changed physics: the stored derivatives are the old parameters', so
    // all are recomputed, and ψ carries over where its evolved form or c_h changed.
    let changed = snap.params.physics_differences(&params);
    if resume && !changed.is_empty() {
        if let (Some(old), Some(new)) = (&snap.params.mhd, &params.mhd) {
            carry_psi_over(&mut parts, (&snap.params.eos, old), (&params.eos, new));
        }
        state.have_derivatives = false;
        if verbose {
            println!(
                "{} differs from {} in {}: every derivative is recomputed at t = {:.6e}",
                param_path.display(),
                start_path.display(),
                changed.join(", "),
                state.time
            );
        }
    }
    let mut sim = Simulation::new(parts, params, state);
    sim.progress_every = verbose.then(|| Duration::from_secs(60));
    let wall = Instant::now();
    if !sim.state.have_derivatives {
        sim.evaluate()?;
    }
    let mut last_log = (sim.state.time, sink_masses(&sim.parts));
    if !resume {
        log.append(sim.state.time, &totals(&sim.parts, &sim.params))?;
        sink_log.append_values(&sink_rows(&sim.parts, sim.state.time, &last_log))?;
    }
    let prm = sim.params.run.clone();
    let eps = 1e-12 * prm.t_end.max(prm.dt_out);
    let mut index = start_index;
    let mut written = Vec::new();
    let mut next_log = next_multiple(sim.state.time, prm.dt_log, eps);
    while sim.state.time < prm.t_end - eps {
        let target = next_multiple(sim.state.time, prm.dt_out, eps).min(prm.t_end);
        let dt = sim.advance_once(target)?;
        let hits_output = sim.state.time >= target;
        accretion_log.append_values(&accretion_rows(&mut sim.accretions))?;
        if hits_output || prm.dt_log == 0.0 || sim.state.time >= next_log - eps {
            log.append(sim.state.time, &totals(&sim.parts, &sim.params))?;
            sink_log.append_values(&sink_rows(&sim.parts, sim.state.time, &last_log))?;
            last_log = (sim.state.time, sink_masses(&sim.parts));
            next_log = next_multiple(sim.state.time, prm.dt_log, eps);
        }
        if hits_output {
            index += 1;
            let path = snapshot_path(dir, index);
            snapshot::write(&path, &sim.parts, &sim.state, &sim.params)?;
            if verbose {
                // the work since this invocation began, so that a resumed run's throughput
                // can be read off its own output
                let seconds = wall.elapsed().as_secs_f64();
                let updates = sim.counters.particle_updates;
                println!(
                    "t = {:.6e}  step {:6}  dt = {:.3e}  -> {}  ({seconds:.1} s, {updates} particle-updates, {:.3e}/s)",
                    sim.state.time,
                    sim.state.step,
                    dt,
                    path.display(),
                    updates as f64 / seconds.max(1e-9),
                );
            }
            written.push(path);
        }
    }
    Ok(RunSummary {
        snapshots: written,
        steps: sim.state.step,
        time: sim.state.time,
        counters: sim.counters,
        wall_seconds: wall.elapsed().as_secs_f64(),
    })
}

/// Each sink's (id, mass).
fn sink_masses(p: &Particles) -> Vec<(u64, f64)> {
    p.sinks
        .id
        .iter()
        .cloned()
        .zip(p.sinks.mass.iter().cloned())
        .collect()
}

/// Rows of sinks.ev at `time`; the accretion rate is the mass gained since the last row
/// (`last`: its time and the masses then) over the time between.
fn sink_rows(p: &Particles, time: f64, last: &(f64, Vec<(u64, f64)>)) -> Vec<Vec<f64>> {
    let sk = &p.sinks;
    (0..sk.len())
        .map(|s| {
            let before = last.1.iter().find(|(id, _)| *id == sk.id[s]);
            let interval = time - last.0.max(sk.t_form[s]);
            let gained = sk.mass[s] - before.map_or(0.0, |b| b.1);
            let mdot = if interval > 0.0 {
                gained / interval
            } else {
                0.0
            };
            let mut row = vec![time, sk.id[s] as f64, sk.mass[s]];
            row.extend(sk.position(s));
            row.extend(sk.velocity(s));
            row.extend((0..3).map(|d| sk.spin[d][s]));
            row.extend([sk.m_accreted[s], mdot, sk.t_form[s]]);
            row
        })
        .collect()
}

/// Rows of accretion.ev for the pending events, which are drained.
fn accretion_rows(events: &mut Vec<Accretion>) -> Vec<Vec<f64>> {
    events
        .drain(..)
        .map(|e| {
            let mut row = vec![e.time, e.sink_id as f64, e.particle_id as f64, e.mass];
            row.extend(e.dx);
            row.extend(e.dv);
            row
        })
        .collect()
}

/// The first multiple of `interval` after `t` (by more than `eps`); infinity if interval is 0.
fn next_multiple(t: f64, interval: f64, eps: f64) -> f64 {
    if interval <= 0.0 {
        return f64::INFINITY;
    }
    let k = ((t + eps) / interval).floor() + 1.0;
    k * interval
}
