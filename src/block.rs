//! Individual block timesteps for the RKF1(2) scheme (Bate, Bonnell & Price 1995; sphNG;
//! spec equations.md §11). A block of length Δt_max is cut into 2^(MAX_BIN+1) ticks; a
//! particle in bin n steps 2^(MAX_BIN+1−n) ticks from a start that is a multiple of its step,
//! so every step ends on the block's end. A particle is active at the midpoint of its step
//! (the RKF predictor, k2) and at its end (y1, k3 = the next step's k1); only active
//! particles get new density and forces, the others are predicted to the tick from their
//! last derivatives. Steps shrink to the bin the criteria ask for at any step end and grow
//! by one bin when synchronised with the doubled step; no step is rejected. The neighbour
//! limiter (on by default; not in the paper) keeps every particle within a factor 4 of its
//! neighbours' steps, waking a particle early when a neighbour drops below that. Sinks
//! share one step at their own tolerance, never longer than the shortest gas step; they
//! accrete on every tick (a sink that gains mass ends its step there), and new sinks form
//! at the sinks' step ends.

use crate::eos::evolves_u;
use crate::error::{Error, Result};
use crate::integrator::{
    bin_of, bin_step, evolved, initial_particle_step, read_beyond_forces, sink_error_step,
    wanted_step, Bounds, F21, F22, MAX_BIN, U_SLOT,
};
use crate::neighbours::{mutual_candidates, CandidateList, Candidates, Reach, Reached};
use crate::params::{Domain, RunParams};
use crate::particles::{Active, Particles, Rearrangement, Removal, Reorder};
use crate::simulation::{evaluate, stall_hint, Passes, Simulation};
use crate::sinks::{accrete, try_create};
use crate::tree::Tree;
use bumpalo::Bump;
use lodestar_kernels::Simd;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::time::Instant;

/// Ticks in a block: the step of bin 0.
const BLOCK_TICKS: u64 = 1 << (MAX_BIN + 1);

/// Particles per chunk of [`GasSteps::predict`].
const PREDICT_CHUNK: usize = 1024;

/// Fewest particles ending a step per parallel task of the new-bin choice: a tick's few
/// (often a handful) are not worth waking a thread for.
const BOOKKEEPING_CHUNK: usize = 256;

/// Bins a particle may differ from its neighbours by under the limiter (a factor 2² = 4).
const LIMITER_BINS: u32 = 2;

/// The step of bin n in ticks.
fn ticks(bin: u32) -> u64 {
    BLOCK_TICKS >> bin
}

/// The bin after a step of bin `bin` that ended at `tick`, when the criteria ask for
/// `wanted` (spec §11): the bin of `wanted` if that is shorter than 0.97 of the step, one
/// bin longer if `wanted` allows twice the step and the tick is a multiple of it, else the
/// same; then deepened until the step divides the tick (after a step cut short).
fn next_bin(bin: u32, wanted: f64, tick: u64, length: f64) -> u32 {
    let step = bin_step(bin, length);
    let mut n = if wanted < 0.97 * step {
        bin_of(wanted, length).max(bin)
    } else if wanted >= 2.0 * step && bin > 0 && tick.is_multiple_of(ticks(bin - 1)) {
        bin - 1
    } else {
        bin
    };
    while n < MAX_BIN && !tick.is_multiple_of(ticks(n)) {
        n += 1;
    }
    debug_assert!(
        tick.is_multiple_of(ticks(n)),
        "a step ends off the bins' grid"
    );
    n
}

/// Where a particle or the sinks stand within their step.
#[derive(Clone, Copy, Debug)]
struct Phase {
    bin: u32,
    /// tick the step started at
    start: u64,
    /// whether the midpoint derivatives k2 are known
    has_k2: bool,
}

impl Phase {
    /// The tick of the next event: the midpoint, or the end once k2 is known.
    fn next_event(&self) -> u64 {
        let step = ticks(self.bin);
        self.start + if self.has_k2 { step } else { step / 2 }
    }

    /// Prediction weights at `tick` (time τ since the start, w1, w2 with y = y0 + τ (w1 k1 +
    /// w2 k2)) and the half step; at the end this is the RKF1(2) update, at the midpoint
    /// the predictor.
    fn weights(&self, tick: u64, unit: f64) -> (f64, f64, f64, f64) {
        let tau = self.elapsed(tick, unit);
        let half = (ticks(self.bin) / 2) as f64 * unit;
        if self.has_k2 {
            (tau, F21, F22, half)
        } else {
            (tau, 1.0, 0.0, half)
        }
    }

    /// Time τ since the start of the step at `tick`.
    fn elapsed(&self, tick: u64, unit: f64) -> f64 {
        (tick - self.start) as f64 * unit
    }
}

/// The gas state of the block scheme: each particle's phase and the start values and
/// derivatives of its current step, in the particle order (permuted and filtered with it).
struct GasSteps {
    id: Vec<u64>,
    phase: Vec<Phase>,
    x0: [Vec<f64>; 3],
    h0: Vec<f64>,
    /// ∇·v at the start and the midpoint (h is predicted with dh/dt = h ∇·v/3)
    divv: [Vec<f64>; 2],
    /// y0, k1, k2 and the rate of every evolved variable, in the integrator's order
    vars: Vec<[Vec<f64>; 4]>,
    /// The rates of the current phase of each step (before the midpoint, after it): a
    /// prediction is y0 + τ rate, the weights w1 k1 + w2 k2 of [`Phase::weights`] summed
    /// once per phase instead of on every tick (the same operations, so the same values).
    /// Positions: w1 v0 + w2 (v0 + half a1); ∇·v for h: w1 ∇·v0 + w2 ∇·v_mid.
    x_rate: [Vec<f64>; 3],
    divv_rate: Vec<f64>,
    bounds: Vec<Bounds>,
    /// the tick at which a particle the limiter woke ends its step early: the first
    /// multiple of the step of the bin it must reach, so that its next step starts on that
    /// bin's grid (waking at any tick would leave it only the bins that divide that tick,
    /// however deep, and the limiter would drag its neighbours after it)
    woken: Vec<Option<u64>>,
    schedule: Schedule,
}

/// Particles per bin and particles woken per wake tick, kept with the phases and wakes so
/// that a tick's next event and the deepest and shallowest bins need no pass over the
/// particles.
struct Schedule {
    occupancy: [usize; MAX_BIN as usize + 1],
    wakes: BTreeMap<u64, usize>,
}

impl Schedule {
    fn of(phase: &[Phase]) -> Self {
        let mut out = Schedule {
            occupancy: [0; MAX_BIN as usize + 1],
            wakes: BTreeMap::new(),
        };
        for ph in phase {
            out.occupancy[ph.bin as usize] += 1;
        }
        out
    }

    /// Counts a particle's move from bin `from` to `to` (`None`: it is gone).
    fn moved(&mut self, from: u32, to: Option<u32>) {
        self.occupancy[from as usize] -= 1;
        if let Some(to) = to {
            self.occupancy[to as usize] += 1;
        }
    }

    /// Counts a change of a particle's wake tick from `old` to `new`.
    fn rewoken(&mut self, old: Option<u64>, new: Option<u64>) {
        if old == new {
            return;
        }
        if let Some(old) = old {
            let count = self.wakes.get_mut(&old).expect("wake counted");
            *count -= 1;
            if *count == 0 {
                self.wakes.remove(&old);
            }
        }
        if let Some(new) = new {
            *self.wakes.entry(new).or_default() += 1;
        }
    }

    fn deepest(&self) -> u32 {
        self.occupancy.iter().rposition(|&c| c > 0).unwrap_or(0) as u32
    }

    fn shallowest(&self) -> u32 {
        self.occupancy
            .iter()
            .position(|&c| c > 0)
            .map_or(u32::MAX, |b| b as u32)
    }

    /// The first tick after `tick` at which a particle has an event (BLOCK_TICKS if there
    /// is none). A particle of bin n starts its step on a multiple of its step and has an
    /// event at each half, so at every multiple of ticks(n + 1): the deepest bin's come
    /// first, unless a wake comes before.
    fn next_event(&self, tick: u64) -> u64 {
        if self.occupancy.iter().all(|&c| c == 0) {
            return BLOCK_TICKS;
        }
        let half = ticks(self.deepest() + 1);
        let regular = (tick / half + 1) * half;
        self.wakes
            .keys()
            .next()
            .map_or(regular, |&w| w.min(regular))
    }
}

impl GasSteps {
    fn capture(p: &mut Particles, prm: &RunParams, phase: Vec<Phase>, unit: f64) -> Self {
        let (vars, bounds) = evolved(p, prm)
            .into_iter()
            .map(|(y, k, b)| ([y.clone(), k.clone(), vec![0.0; y.len()], k.clone()], b))
            .unzip();
        let n = p.len();
        let schedule = Schedule::of(&phase);
        let mut gas = GasSteps {
            id: p.id.clone(),
            phase,
            x0: p.pos.clone(),
            h0: p.h.clone(),
            divv: [p.divv.clone(), p.divv.clone()],
            vars,
            bounds,
            x_rate: std::array::from_fn(|_| vec![0.0; n]),
            divv_rate: vec![0.0; n],
            woken: vec![None; n],
            schedule,
        };
        gas.set_rates(&(0..n).collect::<Vec<_>>(), unit);
        gas
    }

    /// Moves particle i to `bin`.
    fn set_bin(&mut self, i: usize, bin: u32) {
        self.schedule.moved(self.phase[i].bin, Some(bin));
        self.phase[i].bin = bin;
    }

    /// Sets or clears the tick at which particle i ends its step early.
    fn set_wake(&mut self, i: usize, at: Option<u64>) {
        self.schedule.rewoken(self.woken[i], at);
        self.woken[i] = at;
    }

    /// Sets the rates of the particles `which` for the phase they are now in.
    fn set_rates(&mut self, which: &[usize], unit: f64) {
        for &i in which {
            let (_, w1, w2, half) = self.phase[i].weights(self.phase[i].start, unit);
            for d in 0..3 {
                let [v0, a1, ..] = &self.vars[d];
                let v_mid = v0[i] + half * a1[i];
                self.x_rate[d][i] = w1 * v0[i] + w2 * v_mid;
            }
            self.divv_rate[i] = w1 * self.divv[0][i] + w2 * self.divv[1][i];
            for [_, k1, k2, rate] in &mut self.vars {
                rate[i] = w1 * k1[i] + w2 * k2[i];
            }
        }
    }

    /// Every f64 array, for permuting and filtering.
    fn arrays_mut(&mut self) -> Vec<&mut Vec<f64>> {
        let mut out: Vec<&mut Vec<f64>> = self.x0.iter_mut().collect();
        out.push(&mut self.h0);
        out.extend(self.divv.iter_mut());
        out.extend(self.x_rate.iter_mut());
        out.push(&mut self.divv_rate);
        for v in &mut self.vars {
            out.extend(v.iter_mut());
        }
        out
    }

    fn permute(&mut self, order: &[usize]) {
        self.rearrange(&Reorder::new(order));
    }

    fn rearrange(&mut self, r: &impl Rearrangement) {
        r.apply(&mut self.id);
        r.apply(&mut self.phase);
        r.apply(&mut self.woken);
        self.arrays_mut().into_par_iter().for_each(|a| r.apply(a));
    }

    /// Drops the entries of particles no longer in `p` (accreted), whose order is kept, and
    /// returns which entries were kept (None if none was dropped).
    fn follow_removals(&mut self, p: &Particles) -> Option<Vec<bool>> {
        if self.id.len() == p.len() {
            return None;
        }
        let mut remaining = p.id.iter().peekable();
        let keep: Vec<bool> = self
            .id
            .iter()
            .map(|id| {
                let kept = remaining.peek() == Some(&id);
                if kept {
                    remaining.next();
                }
                kept
            })
            .collect();
        for i in (0..keep.len()).filter(|&i| !keep[i]) {
            self.schedule.moved(self.phase[i].bin, None);
            self.schedule.rewoken(self.woken[i], None);
        }
        self.rearrange(&Removal::new(&keep));
        Some(keep)
    }

    /// Predicts every particle to `tick`: x, h, ρ(h) and the evolved variables that passes
    /// other than the force pass read ([`read_beyond_forces`]; exactly the RKF1(2) predictor
    /// at a midpoint and update at an end); with `full` false only x and v, for a tick of
    /// the sinks alone (their pull and their accretion read nothing else, and every
    /// prediction starts afresh from the step's start values). The others wait for
    /// [`GasSteps::predict_for_forces`]. This touches every particle on every tick and is
    /// bound by memory traffic, so it works in chunks whose times τ stay in cache while
    /// each array of the chunk is predicted.
    fn predict(&self, p: &mut Particles, prm: &RunParams, tick: u64, unit: f64, full: bool) {
        let tau = |start: usize, len: usize| -> Vec<f64> {
            self.phase[start..start + len]
                .iter()
                .map(|ph| ph.elapsed(tick, unit))
                .collect()
        };
        let hfact = prm.density.hfact;
        let [x, y, z] = &mut p.pos;
        x.par_chunks_mut(PREDICT_CHUNK)
            .zip(y.par_chunks_mut(PREDICT_CHUNK))
            .zip(z.par_chunks_mut(PREDICT_CHUNK))
            .zip(p.h.par_chunks_mut(PREDICT_CHUNK))
            .zip(p.rho.par_chunks_mut(PREDICT_CHUNK))
            .enumerate()
            .for_each(|(c, ((((x, y), z), h), rho))| {
                let range = c * PREDICT_CHUNK..c * PREDICT_CHUNK + x.len();
                let tau = tau(range.start, x.len());
                for (d, xd) in [x, y, z].into_iter().enumerate() {
                    let (x0, rate) = (&self.x0[d][range.clone()], &self.x_rate[d][range.clone()]);
                    for ((xd, tau), (x0, rate)) in xd.iter_mut().zip(&tau).zip(x0.iter().zip(rate))
                    {
                        *xd = x0 + tau * rate;
                    }
                }
                if full {
                    let (h0, rate) = (&self.h0[range.clone()], &self.divv_rate[range.clone()]);
                    let mass = &p.mass[range.clone()];
                    for (((h, rho), tau), ((h0, rate), m)) in h
                        .iter_mut()
                        .zip(rho.iter_mut())
                        .zip(&tau)
                        .zip(h0.iter().zip(rate).zip(mass))
                    {
                        *h = h0 * (tau * rate / 3.0).exp();
                        *rho = m * (hfact / *h).powi(3);
                    }
                }
            });
        // the evolved variables (only the velocities on a sinks' tick), chunk by chunk
        let eager = if full {
            Self::eagerly_predicted(prm)
        } else {
            3
        };
        let n_chunks = p.len().div_ceil(PREDICT_CHUNK);
        let mut chunks: Vec<Vec<(usize, &mut [f64])>> = (0..n_chunks).map(|_| Vec::new()).collect();
        for (v, (y, _, _)) in evolved(p, prm).into_iter().enumerate().take(eager) {
            for (c, ys) in y.chunks_mut(PREDICT_CHUNK).enumerate() {
                chunks[c].push((v, ys));
            }
        }
        chunks.into_par_iter().enumerate().for_each(|(c, arrays)| {
            let Some(len) = arrays.first().map(|(_, ys)| ys.len()) else {
                return;
            };
            let range = c * PREDICT_CHUNK..c * PREDICT_CHUNK + len;
            let tau = tau(range.start, len);
            for (v, ys) in arrays {
                let [y0, _, _, rate] = &self.vars[v];
                let (y0, rate) = (&y0[range.clone()], &rate[range.clone()]);
                let values = ys.iter_mut().zip(&tau).zip(y0.iter().zip(rate));
                match self.bounds[v] {
                    Some((lo, hi)) => values.for_each(|((y, tau), (y0, rate))| {
                        *y = (y0 + tau * rate).clamp(lo, hi);
                    }),
                    None => values.for_each(|((y, tau), (y0, rate))| *y = y0 + tau * rate),
                }
            }
        });
    }

    /// How many of the [`evolved`] variables, from the first, [`GasSteps::predict`]
    /// predicts for every particle: [`read_beyond_forces`] (tests can ask for all of them,
    /// to hold the rest to the same bits).
    fn eagerly_predicted(prm: &RunParams) -> usize {
        #[cfg(test)]
        if tests::PREDICT_ALL.get() {
            return usize::MAX;
        }
        read_beyond_forces(prm)
    }

    /// Predicts to `tick` the evolved variables that [`GasSteps::predict`] left to the force
    /// pass, for the particles `needed` (its candidates, which hold every active particle):
    /// the same operations, so the same values as predicting them all.
    fn predict_for_forces(
        &self,
        p: &mut Particles,
        prm: &RunParams,
        tick: u64,
        unit: f64,
        needed: &[usize],
    ) {
        let tau: Vec<f64> = needed
            .par_iter()
            .map(|&i| self.phase[i].elapsed(tick, unit))
            .collect();
        let eager = Self::eagerly_predicted(prm);
        let lazy: Vec<_> = evolved(p, prm)
            .into_iter()
            .zip(&self.vars)
            .zip(&self.bounds)
            .skip(eager)
            .collect();
        lazy.into_par_iter()
            .for_each(|(((y, _, _), [y0, _, _, rate]), bounds)| {
                for (&i, tau) in needed.iter().zip(&tau) {
                    let value = y0[i] + tau * rate[i];
                    y[i] = match bounds {
                        Some((lo, hi)) => value.clamp(*lo, *hi),
                        None => value,
                    };
                }
            });
    }

    /// Keeps the current derivatives of the particles at their midpoint (indices `mids`)
    /// as k2.
    fn record_midpoints(&mut self, p: &mut Particles, prm: &RunParams, mids: &[usize], unit: f64) {
        for ((_, k, _), [_, _, k2, _]) in evolved(p, prm).into_iter().zip(&mut self.vars) {
            for &i in mids {
                k2[i] = k[i];
            }
        }
        for &i in mids {
            self.divv[1][i] = p.divv[i];
            self.phase[i].has_k2 = true;
        }
        self.set_rates(mids, unit);
    }

    /// Starts new steps at `tick` for the particles that ended one (indices `ends`): y0, k1
    /// from the current state and derivatives, in the bins already set.
    fn restart(
        &mut self,
        p: &mut Particles,
        prm: &RunParams,
        ends: &[usize],
        tick: u64,
        unit: f64,
    ) {
        for ((y, k, _), [y0, k1, ..]) in evolved(p, prm).into_iter().zip(&mut self.vars) {
            for &i in ends {
                y0[i] = y[i];
                k1[i] = k[i];
            }
        }
        for &i in ends {
            for d in 0..3 {
                self.x0[d][i] = p.pos[d][i];
            }
            self.h0[i] = p.h[i];
            self.divv[0][i] = p.divv[i];
            self.phase[i].start = tick;
            self.phase[i].has_k2 = false;
        }
        self.set_rates(ends, unit);
    }
}

/// The sinks' common step and the start values and derivatives of it.
struct SinkSteps {
    phase: Phase,
    x0: [Vec<f64>; 3],
    v0: [Vec<f64>; 3],
    a1: [Vec<f64>; 3],
    a2: [Vec<f64>; 3],
}

impl SinkSteps {
    fn capture(p: &Particles, phase: Phase) -> Self {
        let sk = &p.sinks;
        SinkSteps {
            phase,
            x0: sk.pos.clone(),
            v0: sk.vel.clone(),
            a1: sk.acc.clone(),
            a2: sk.acc.clone(),
        }
    }

    fn predict(&self, p: &mut Particles, tick: u64, unit: f64) {
        let (tau, w1, w2, half) = self.phase.weights(tick, unit);
        let sk = &mut p.sinks;
        for d in 0..3 {
            for j in 0..sk.len() {
                let v_mid = self.v0[d][j] + half * self.a1[d][j];
                sk.pos[d][j] = self.x0[d][j] + tau * (w1 * self.v0[d][j] + w2 * v_mid);
                sk.vel[d][j] = self.v0[d][j] + tau * (w1 * self.a1[d][j] + w2 * self.a2[d][j]);
            }
        }
    }
}

/// Particles per task of [`events`].
const EVENT_CHUNK: usize = 4096;

/// A tick's events: which particles are active, and, in order, the indices of those at a
/// midpoint and of those that end a step (its end, or its wake tick). One pass over the
/// particles, in chunks whose index lists are joined in order.
fn events(
    phase: &[Phase],
    woken: &[Option<u64>],
    tick: u64,
) -> (Vec<bool>, Vec<usize>, Vec<usize>) {
    let chunks: Vec<(Vec<bool>, Vec<usize>, Vec<usize>)> = phase
        .par_chunks(EVENT_CHUNK)
        .zip(woken.par_chunks(EVENT_CHUNK))
        .enumerate()
        .map(|(c, (phase, woken))| {
            let (mut mids, mut ends) = (Vec::new(), Vec::new());
            let active = (c * EVENT_CHUNK..)
                .zip(phase.iter().zip(woken))
                .map(|(i, (ph, &w))| {
                    let at_event = ph.next_event() == tick;
                    if w == Some(tick) || (at_event && ph.has_k2) {
                        ends.push(i);
                        true
                    } else if at_event {
                        mids.push(i);
                        true
                    } else {
                        false
                    }
                })
                .collect();
            (active, mids, ends)
        })
        .collect();
    let mut out = (Vec::with_capacity(phase.len()), Vec::new(), Vec::new());
    for (active, mids, ends) in chunks {
        out.0.extend(active);
        out.1.extend(mids);
        out.2.extend(ends);
    }
    out
}

impl Simulation {
    /// Advances by `length` with individual block steps, from a time at which every particle
    /// is synchronised (the start of a run, or the end of the previous block) to the next;
    /// bins are fractions of `length`. Sink accretion and creation happen inside.
    pub fn block(&mut self, length: f64) -> Result<()> {
        if !self.state.have_derivatives {
            self.evaluate()?;
        }
        self.sort(true);
        let n = self.parts.len();
        let unit = length / BLOCK_TICKS as f64;
        let t_start = self.state.time;
        let prm = self.params.clone();
        let bins: Vec<Phase> = (0..n)
            .map(|i| {
                let dt = if self.parts.dt[i] > 0.0 {
                    self.parts.dt[i]
                } else {
                    initial_particle_step(&self.parts, &prm, i)
                };
                Phase {
                    bin: bin_of(dt, length),
                    start: 0,
                    has_k2: false,
                }
            })
            .collect();
        let mut gas = GasSteps::capture(&mut self.parts, &prm, bins, unit);
        let sink_phase = |bin: u32| Phase {
            bin,
            start: 0,
            has_k2: false,
        };
        let sink_bin = if self.state.dt_next > 0.0 {
            bin_of(self.state.dt_next, length).max(gas.schedule.deepest())
        } else {
            gas.schedule.deepest()
        };
        let mut sinks = SinkSteps::capture(&self.parts, sink_phase(sink_bin));
        let mut tick = 0u64;
        let evolve_u = evolves_u(&prm.eos);
        let floor = bin_step(MAX_BIN, length);
        let mut last_report = Instant::now();
        while tick < BLOCK_TICKS {
            let gas_next = gas.schedule.next_event(tick);
            let have_sinks = !self.parts.sinks.is_empty();
            tick = if have_sinks {
                gas_next.min(sinks.phase.next_event())
            } else {
                gas_next
            };
            let time = t_start + tick as f64 * unit;
            let (active, mid_idx, end_idx) = events(&gas.phase, &gas.woken, tick);
            let gas_event = !mid_idx.is_empty() || !end_idx.is_empty();
            gas.predict(&mut self.parts, &prm, tick, unit, gas_event);
            sinks.predict(&mut self.parts, tick, unit);
            self.state.time = time;
            let tree = self.tree.as_mut().expect("tree built");
            let (stats, lists) = evaluate(
                tree,
                &mut self.parts,
                &prm,
                Passes {
                    kernels: self.kernels,
                    counters: &mut self.counters,
                    thermo: &mut self.thermo,
                },
                Active::Only(&active),
                |p, needed| gas.predict_for_forces(p, &prm, tick, unit, needed),
            )?;
            self.density_stats = stats;
            if self
                .progress_every
                .is_some_and(|every| last_report.elapsed() >= every)
            {
                last_report = Instant::now();
                let n_active = active.iter().filter(|&&a| a).count();
                let rho_max = self.parts.rho.iter().copied().fold(0.0, f64::max);
                println!(
                    "  t = {time:.6e}  in a block: {:.4} of it, step {}, {n_active} active, deepest bin {} (dt = {:.3e}), rho_max = {rho_max:.3e}",
                    tick as f64 / BLOCK_TICKS as f64,
                    self.state.step,
                    gas.schedule.deepest(),
                    bin_step(gas.schedule.deepest(), length),
                );
            }
            gas.record_midpoints(&mut self.parts, &prm, &mid_idx, unit);
            // new bins for the particles that ended a step
            let p = &self.parts;
            let new_bins: Vec<Result<u32>> = end_idx
                .par_iter()
                .with_min_len(BOOKKEEPING_CHUNK)
                .map(|&i| {
                    let ph = gas.phase[i];
                    let (tau, ..) = ph.weights(tick, unit);
                    let v0 = std::array::from_fn(|d| gas.vars[d][0][i]);
                    let a0 = std::array::from_fn(|d| gas.vars[d][1][i]);
                    let du0 = evolve_u.then(|| gas.vars[U_SLOT][1][i]);
                    let wanted = wanted_step(p, &prm, i, tau, v0, a0, du0);
                    if wanted.is_nan() || wanted < floor {
                        return Err(Error::Physics(format!(
                            "the timestep of particle {} fell to {wanted:.3e} at t = {time:.6e} (below {floor:.1e}): {}",
                            p.id[i],
                            stall_hint(p)
                        )));
                    }
                    Ok(next_bin(ph.bin, wanted, tick, length))
                })
                .collect();
            for (&i, bin) in end_idx.iter().zip(new_bins) {
                gas.set_bin(i, bin?);
                // a wake is spent once the particle has ended its step
                gas.set_wake(i, None);
            }
            let mut ends = vec![false; active.len()];
            for &i in &end_idx {
                ends[i] = true;
            }
            if prm.integrator.neighbour_limiter {
                let tree = self.tree.as_ref().expect("tree built");
                limit_steps(
                    tree,
                    &self.parts,
                    &prm.domain,
                    (&ends, &end_idx),
                    lists,
                    &mut gas,
                    tick,
                );
            }
            gas.restart(&mut self.parts, &prm, &end_idx, tick, unit);
            // the sinks: at their step's midpoint keep k2, at its end choose the next step,
            // accrete and try to form a new sink from gas at the end of its step
            let sink_mid = have_sinks && tick == sinks.phase.next_event() && !sinks.phase.has_k2;
            let sink_end = have_sinks && tick == sinks.phase.next_event() && sinks.phase.has_k2;
            if sink_mid {
                sinks.a2 = self.parts.sinks.acc.clone();
                sinks.phase.has_k2 = true;
            }
            let mut restart_sinks = None;
            let mut removed = false;
            if have_sinks {
                // accretion on every tick: gas inside r_acc goes at once, and a sink that
                // gains mass mid-step ends its step here (its next one starts from the
                // merged state)
                let (tau, ..) = sinks.phase.weights(tick, unit);
                let wanted = sink_error_step(&self.parts, &prm, &sinks.v0, &sinks.a1, tau);
                let events = accrete(&mut self.parts, &prm.domain, time);
                if sink_end || !events.is_empty() {
                    restart_sinks = Some(next_bin(sinks.phase.bin, wanted, tick, length));
                }
                self.accretions.extend(events);
                // the creation test below reads the flags of the particles left
                if let Some(keep) = gas.follow_removals(&self.parts) {
                    Removal::new(&keep).apply(&mut ends);
                    removed = true;
                }
            }
            if (!have_sinks || restart_sinks.is_some())
                && try_create(&mut self.parts, &prm, time, Active::Only(&ends)).is_ok()
            {
                restart_sinks.get_or_insert(0);
            }
            removed |= gas.follow_removals(&self.parts).is_some();
            if removed {
                let order = self.sort(false);
                gas.permute(&order);
            }
            if let Some(bin) = restart_sinks {
                // never longer than the shortest gas step, and a divisor of the tick
                let mut bin = bin.max(gas.schedule.deepest());
                while bin < MAX_BIN && !tick.is_multiple_of(ticks(bin)) {
                    bin += 1;
                }
                sinks = SinkSteps::capture(
                    &self.parts,
                    Phase {
                        bin,
                        start: tick,
                        has_k2: false,
                    },
                );
            }
            self.state.step += 1;
        }
        for (dt, ph) in self.parts.dt.iter_mut().zip(&gas.phase) {
            *dt = bin_step(ph.bin, length);
        }
        self.state.dt_next = if self.parts.sinks.is_empty() {
            0.0
        } else {
            bin_step(sinks.phase.bin, length)
        };
        self.state.time = t_start + length;
        self.state.have_derivatives = true;
        Ok(())
    }
}

/// The neighbours of a group's particles that end a step, in one allocation per group:
/// particle `a` of `owners` has `near[range]`.
#[derive(Default)]
struct GroupNeighbours {
    owners: Vec<(usize, std::ops::Range<usize>)>,
    near: Vec<usize>,
}

/// Passes of the limiter at most per tick: a chain of particles ending together can need
/// more than one to settle.
const LIMITER_PASSES: usize = 4;

/// The neighbour limiter: every particle that ended a step takes a bin no more than
/// [`LIMITER_BINS`] longer than any neighbour's (r < 2 max(h_a, h_b)), and wakes every
/// neighbour whose step is more than that longer than its own. The neighbours come from the
/// density pass's candidate lists of the tick (a fresh walk where it dropped them). Gather
/// per group, merged in group order, so the outcome does not depend on the thread count.
fn limit_steps(
    tree: &Tree,
    p: &Particles,
    domain: &Domain,
    (ends, end_idx): (&[bool], &[usize]),
    density_lists: Vec<Option<CandidateList>>,
    gas: &mut GasSteps,
    tick: u64,
) {
    if end_idx.is_empty() {
        return;
    }
    // only a particle more than LIMITER_BINS from the shallowest or the deepest bin can be
    // capped or wake a neighbour
    let (shallowest, deepest) = (gas.schedule.shallowest(), gas.schedule.deepest());
    let mut limited = vec![false; ends.len()];
    for &i in end_idx {
        let bin = gas.phase[i].bin;
        limited[i] = bin > shallowest + LIMITER_BINS || bin + LIMITER_BINS < deepest;
    }
    let limited = &limited[..];
    // the density pass's lists cover these pairs where it kept them
    let lists: Vec<Option<CandidateList>> = tree
        .groups
        .par_iter()
        .zip(density_lists)
        .map(|(&g, kept)| {
            let node = &tree.nodes[g];
            if !limited[node.start..node.end].iter().any(|&e| e) {
                return None;
            }
            kept.or_else(|| Some(mutual_candidates(tree, p, domain, g, Active::Only(limited))))
        })
        .collect();
    // the neighbours of every particle that ends a step, per group
    let neighbours: Vec<GroupNeighbours> = tree
        .groups
        .par_iter()
        .zip(&lists)
        .map_init(Bump::new, |bump, (&g, list)| {
            let mut out = GroupNeighbours::default();
            let Some(list) = list else {
                return out;
            };
            bump.reset();
            let node = &tree.nodes[g];
            let cands = Candidates::build(bump, list, tree, p, domain, g);
            let periods = cands.periods(domain, node.half(), 2.0 * node.hmax.max(cands.hmax()));
            let mut reached = Reached::new_in(bump, &cands);
            for a in (node.start..node.end).filter(|&a| limited[a]) {
                let xa = cands.relative(p, domain, a);
                cands.reach::<Simd>(xa, p.h[a], Reach::Mutual, &periods, &mut reached);
                let start = out.near.len();
                out.near.extend(reached.indices(&cands));
                out.owners.push((a, start..out.near.len()));
            }
            out
        })
        .collect();
    let each = || {
        neighbours
            .iter()
            .flat_map(|g| g.owners.iter().map(|(a, r)| (*a, &g.near[r.clone()])))
    };
    // caps to a fixed point (a chain of particles ending together can need several passes)
    for _ in 0..LIMITER_PASSES {
        let mut changed = false;
        for (a, near) in each() {
            let deepest = near.iter().map(|&b| gas.phase[b].bin).max().unwrap_or(0);
            let bin = gas.phase[a].bin.max(deepest.saturating_sub(LIMITER_BINS));
            changed |= bin != gas.phase[a].bin;
            gas.set_bin(a, bin);
        }
        if !changed {
            break;
        }
    }
    for (a, near) in each() {
        for &b in near {
            let target = gas.phase[a].bin.saturating_sub(LIMITER_BINS);
            if !ends[b] && gas.phase[b].bin < target {
                // the first tick after this one on the target bin's grid, if the step of b
                // does not end by then anyway
                let at = (tick / ticks(target) + 1) * ticks(target);
                let scheduled = gas.phase[b].start + ticks(gas.phase[b].bin);
                if at < scheduled {
                    gas.set_wake(b, Some(gas.woken[b].map_or(at, |t| t.min(at))));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::collapse::{collapse, CollapseOptions};
    use crate::snapshot::IntegratorState;
    use std::cell::Cell;

    thread_local! {
        /// Predict every evolved variable of every particle on every gas tick.
        pub(super) static PREDICT_ALL: Cell<bool> = const { Cell::new(false) };
    }

    /// A block of the magnetised collapse (field at 45°, so B has two components; cleaning,
    /// both switches) whose particles sit in several bins: predicting α, B/ρ and ψ only
    /// for the force pass's candidates gives every particle the same bits as predicting
    /// them all on every tick, so no other pass reads them of a particle that is not one.
    #[test]
    fn predicting_for_the_force_pass_alone_changes_no_bit() {
        let run = |predict_all: bool| {
            PREDICT_ALL.set(predict_all);
            let (mut parts, params, _) = collapse(&CollapseOptions {
                n_sphere: 2000,
                theta_deg: 45.0,
                dt_out_tff: 0.05,
                ..CollapseOptions::default()
            })
            .unwrap();
            parts.alpha.fill(params.viscosity.alpha);
            let mut sim = Simulation::new(parts, params, IntegratorState::START);
            sim.reorder();
            sim.init_field().unwrap();
            sim.evaluate().unwrap();
            let length = sim.params.integrator.dt_max;
            sim.block(length).unwrap();
            PREDICT_ALL.set(false);
            let bins: Vec<u32> = sim.parts.dt.iter().map(|&dt| bin_of(dt, length)).collect();
            let arrays: Vec<Vec<u64>> = sim
                .parts
                .arrays_mut()
                .into_iter()
                .map(|a| a.iter().map(|x| x.to_bits()).collect())
                .collect();
            (arrays, bins, sim.state.step)
        };
        let (lazy, bins, ticks) = run(false);
        let (all, _, _) = run(true);
        let (shallowest, deepest) = (bins.iter().min().unwrap(), bins.iter().max().unwrap());
        println!("{ticks} ticks, bins {shallowest} to {deepest}");
        assert!(
            deepest > shallowest,
            "every particle in one bin: nothing to show"
        );
        assert_eq!(lazy.len(), all.len());
        for (k, (a, b)) in lazy.iter().zip(&all).enumerate() {
            assert!(a == b, "array {k} of Particles::arrays_mut differs");
        }
    }

    #[test]
    fn next_bin_follows_the_sphng_rules() {
        let length = 1.0;
        let step = |n: u32| bin_step(n, length);
        // shrink at any step end, to the bin of the wanted step
        assert_eq!(next_bin(3, 0.3 * step(3), ticks(3), length), 5);
        // keep the bin between 0.97 and 2 steps
        assert_eq!(next_bin(3, 1.5 * step(3), ticks(3), length), 3);
        // grow one bin only where the tick is a multiple of the doubled step
        assert_eq!(next_bin(3, 8.0 * step(3), ticks(2), length), 2);
        assert_eq!(next_bin(3, 8.0 * step(3), 3 * ticks(3), length), 3);
        assert_eq!(next_bin(0, 8.0, 0, length), 0);
        // a step cut short (woken) deepens until its step divides the tick
        assert_eq!(next_bin(3, step(3), ticks(3) + ticks(6), length), 6);
    }

    /// Particles that change bins by the sphNG rules, are woken as the limiter wakes them
    /// and are removed now and then, through a block: at every tick the schedule's next
    /// event and deepest and shallowest bins are those of a pass over the particles.
    #[test]
    fn the_schedule_follows_the_particles_through_a_block() {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut random = move |n: u64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed % n
        };
        let length = 1.0;
        let mut phase: Vec<Phase> = (0..400)
            .map(|i| Phase {
                bin: 2 + i % 9,
                start: 0,
                has_k2: false,
            })
            .collect();
        let mut woken: Vec<Option<u64>> = vec![None; phase.len()];
        let mut schedule = Schedule::of(&phase);
        let (mut tick, mut ticks_seen, mut wakes_seen) = (0, 0, 0);
        while tick < BLOCK_TICKS {
            let scan = phase
                .iter()
                .zip(&woken)
                .map(|(ph, w)| w.map_or(ph.next_event(), |t| t.min(ph.next_event())))
                .min()
                .unwrap_or(BLOCK_TICKS);
            assert_eq!(schedule.next_event(tick), scan, "after tick {tick}");
            let deepest = phase.iter().map(|ph| ph.bin).max();
            let shallowest = phase.iter().map(|ph| ph.bin).min();
            assert_eq!(schedule.deepest(), deepest.unwrap_or(0));
            assert_eq!(schedule.shallowest(), shallowest.unwrap_or(u32::MAX));
            tick = scan;
            ticks_seen += 1;
            let (active, mids, ends) = events(&phase, &woken, tick);
            assert!(mids.iter().chain(&ends).all(|&i| active[i]));
            assert_eq!(
                mids.len() + ends.len(),
                active.iter().filter(|&&a| a).count()
            );
            for &i in &mids {
                phase[i].has_k2 = true;
            }
            for &i in &ends {
                // wanted steps from a tenth to three times the step, none below bin 16
                let step = bin_step(phase[i].bin, length);
                let factor = [0.1, 0.5, 1.0, 3.0][random(4) as usize];
                let wanted = (factor * step).max(bin_step(16, length));
                let bin = next_bin(phase[i].bin, wanted, tick, length);
                schedule.moved(phase[i].bin, Some(bin));
                schedule.rewoken(woken[i], None);
                phase[i] = Phase {
                    bin,
                    start: tick,
                    has_k2: false,
                };
                woken[i] = None;
            }
            // a neighbour of an end in a bin more than two shallower is woken
            if let Some(&a) = ends.first() {
                let b = random(phase.len() as u64) as usize;
                let target = phase[a].bin.saturating_sub(LIMITER_BINS);
                if !ends.contains(&b) && phase[b].bin < target {
                    let at = (tick / ticks(target) + 1) * ticks(target);
                    if at < phase[b].start + ticks(phase[b].bin) {
                        let wake = Some(woken[b].map_or(at, |t| t.min(at)));
                        schedule.rewoken(woken[b], wake);
                        woken[b] = wake;
                        wakes_seen += 1;
                    }
                }
            }
            // accretion, of a particle of the deepest bin (which can leave a wake before
            // any regular event)
            if random(400) == 0 {
                let deepest = phase.iter().map(|ph| ph.bin).max().unwrap_or(0);
                let Some(i) = phase.iter().position(|ph| ph.bin == deepest) else {
                    break;
                };
                schedule.moved(phase[i].bin, None);
                schedule.rewoken(woken[i], None);
                phase.remove(i);
                woken.remove(i);
            }
        }
        assert!(
            ticks_seen > 1000 && wakes_seen > 10,
            "{ticks_seen} ticks, {wakes_seen} wakes"
        );
        assert!(phase
            .iter()
            .all(|ph| ph.start + ticks(ph.bin) == BLOCK_TICKS || ph.start == BLOCK_TICKS));
    }

    /// A wake that comes before every regular event: the deep particle that woke its
    /// neighbour is accreted.
    #[test]
    fn a_wake_can_be_the_next_event() {
        let phase = |bin| Phase {
            bin,
            start: 0,
            has_k2: false,
        };
        let mut schedule = Schedule::of(&[phase(10), phase(4)]);
        assert_eq!(schedule.next_event(0), ticks(11));
        schedule.rewoken(None, Some(ticks(8)));
        schedule.moved(10, None);
        assert_eq!((schedule.deepest(), schedule.shallowest()), (4, 4));
        assert_eq!(schedule.next_event(0), ticks(8));
        // it ends there, on the grid of bin 8 at the coarsest
        schedule.moved(4, Some(8));
        schedule.rewoken(Some(ticks(8)), None);
        assert_eq!(schedule.next_event(ticks(8)), ticks(8) + ticks(9));
        schedule.moved(8, None);
        assert_eq!(schedule.next_event(ticks(8)), BLOCK_TICKS);
    }

    #[test]
    fn phases_step_through_midpoint_and_end() {
        let ph = Phase {
            bin: 4,
            start: 2 * ticks(4),
            has_k2: false,
        };
        assert_eq!(ph.next_event(), 2 * ticks(4) + ticks(5));
        let (tau, w1, w2, half) = ph.weights(ph.next_event(), 1.0 / BLOCK_TICKS as f64);
        assert_eq!((tau, w1, w2), (bin_step(5, 1.0), 1.0, 0.0));
        assert_eq!(half, bin_step(5, 1.0));
        let ph = Phase { has_k2: true, ..ph };
        assert_eq!(ph.next_event(), 3 * ticks(4));
        let (tau, w1, w2, _) = ph.weights(ph.next_event(), 1.0 / BLOCK_TICKS as f64);
        assert_eq!((tau, w1, w2), (bin_step(4, 1.0), F21, F22));
    }
}
