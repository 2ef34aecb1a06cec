//! Sink particles (Bate, Bonnell & Price 1995; spec equations.md §9): point masses that
//! feel and exert gravity, accrete every gas particle that enters their accretion radius,
//! and form from the densest gas once it passes the creation tests. Sinks carry no field
//! and no pressure. They are few, so every sum over them is direct.

use crate::eos::pressure_sound_speed;
use crate::params::{Domain, EosKind, GravityParams, RunParams, SinkParams};
use crate::particles::{Active, Particles};
use lodestar_kernels::cubic::{self, phi_and_dphi};
use lodestar_kernels::gravity::{point_pair, softened_pair, GravityAcc, SofteningSide};
/// a · b (one vector, or a batch of lanes): the pair loops' own
pub use lodestar_kernels::hydro::dot;
use lodestar_kernels::{min_image, Lane, Simd};
use rayon::prelude::*;

/// The sinks, as a structure of arrays.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sinks {
    pub id: Vec<u64>,
    pub mass: Vec<f64>,
    pub pos: [Vec<f64>; 3],
    pub vel: [Vec<f64>; 3],
    /// acceleration (the FSAL derivative of the velocity)
    pub acc: [Vec<f64>; 3],
    /// accretion radius
    pub r_acc: Vec<f64>,
    /// gravitational softening length (0: a point mass)
    pub h_soft: Vec<f64>,
    /// spin angular momentum: the orbital angular momentum of what it swallowed
    pub spin: [Vec<f64>; 3],
    /// mass accreted since formation (the formation clump included)
    pub m_accreted: Vec<f64>,
    /// formation time
    pub t_form: Vec<f64>,
    /// potential at the sink (gas and other sinks), for the energy
    pub gpot: Vec<f64>,
}

impl Sinks {
    pub fn len(&self) -> usize {
        self.id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    pub fn position(&self, s: usize) -> [f64; 3] {
        std::array::from_fn(|d| self.pos[d][s])
    }

    pub fn velocity(&self, s: usize) -> [f64; 3] {
        std::array::from_fn(|d| self.vel[d][s])
    }

    /// Adds a sink at rest-frame state with no spin.
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        id: u64,
        mass: f64,
        pos: [f64; 3],
        vel: [f64; 3],
        r_acc: f64,
        h_soft: f64,
        t_form: f64,
    ) {
        self.id.push(id);
        self.mass.push(mass);
        for d in 0..3 {
            self.pos[d].push(pos[d]);
            self.vel[d].push(vel[d]);
            self.acc[d].push(0.0);
            self.spin[d].push(0.0);
        }
        self.r_acc.push(r_acc);
        self.h_soft.push(h_soft);
        self.m_accreted.push(0.0);
        self.t_form.push(t_form);
        self.gpot.push(0.0);
    }

    /// Total angular momentum about the origin, orbital plus spin.
    pub fn angular_momentum(&self) -> [f64; 3] {
        let mut l = [0.0; 3];
        for s in 0..self.len() {
            let (x, v) = (self.position(s), self.velocity(s));
            let orbital = cross(x, v);
            for d in 0..3 {
                l[d] += self.mass[s] * orbital[d] + self.spin[d][s];
            }
        }
        l
    }
}

/// How separations from a sink are taken: to the nearest periodic image along each periodic
/// axis, or as the positions give them. Accretion and creation measure distances as the
/// hydrodynamics does ([`Separation::hydro`]); sink gravity as the gas's self-gravity does
/// ([`Separation::gravity`]), so that a sink pulls and is pulled like a gas particle.
#[derive(Clone, Copy, Debug)]
pub struct Separation {
    /// (L, 1/L) along the axes that wrap
    periods: [Option<(f64, f64)>; 3],
}

impl Separation {
    fn wrapping(domain: &Domain, wraps: bool) -> Self {
        Self {
            periods: crate::tree::periods(domain, wraps),
        }
    }

    /// The hydrodynamics' distances: nearest image in a periodic box.
    pub fn hydro(domain: &Domain) -> Self {
        Self::wrapping(domain, domain.periodic)
    }

    /// Gravity's distances: nearest image in a periodic box with `gravity.boundary =
    /// "minimum-image"` (spec §8), plain with "isolated"; the default boundary without
    /// self-gravity.
    pub fn gravity(domain: &Domain, gravity: Option<&GravityParams>) -> Self {
        let gravity = gravity.copied().unwrap_or_default();
        Self::wrapping(domain, crate::gravity::wraps(domain, &gravity))
    }

    /// a − b, a batch of lanes at a time.
    #[inline(always)]
    fn lanes<L: Lane>(&self, a: [L; 3], b: [L; 3]) -> [L; 3] {
        std::array::from_fn(|d| min_image(a[d] - b[d], self.periods[d]))
    }

    /// a − b.
    pub fn of(&self, a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        self.lanes(a, b)
    }
}

/// a × b.
pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// a − b.
pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Adds the pull of point masses m at separations d = r_target − r_source, softened with the
/// cubic-spline kernel of length `h_soft` (the softened pair with that h on both sides and no
/// grad-h term), or plain Newtonian for h_soft = 0: every sink–gas and sink–sink pair, on
/// either side, and in SIMD batches for the gas's pull on a sink.
#[inline(always)]
fn point_source<L: Lane>(d: [L; 3], m: L, h_soft: f64, acc: &mut GravityAcc<L>) {
    if h_soft > 0.0 {
        let side = SofteningSide {
            h_inv: L::splat(1.0 / h_soft),
            zeta_omega: L::splat(0.0),
        };
        softened_pair(d, m, &side, &side, acc);
    } else {
        point_pair(d, m, acc);
    }
}

/// Sink–gas and sink–sink gravity (spec §9: unsoftened, as sphNG, unless a sink has a
/// softening length, which then applies to its pairs). Adds to the active gas particles'
/// accelerations and potentials and sets the sinks' accelerations and potentials, with the
/// separations of `sep` ([`Separation::gravity`]). Sums over gas run in fixed chunks combined
/// in order, so they do not depend on the thread count.
pub fn sink_gravity(p: &mut Particles, active: Active, sep: Separation) {
    let ns = p.sinks.len();
    if ns == 0 {
        return;
    }
    let sinks = std::mem::take(&mut p.sinks);
    // gas feels every sink
    let [ax, ay, az] = &mut p.acc;
    ax.par_iter_mut()
        .zip(ay.par_iter_mut())
        .zip(az.par_iter_mut())
        .zip(p.gpot.par_iter_mut())
        .enumerate()
        .for_each(|(i, (((ax, ay), az), gpot))| {
            if !active.has(i) {
                return;
            }
            let x = [p.pos[0][i], p.pos[1][i], p.pos[2][i]];
            let mut pull = GravityAcc::<f64>::default();
            for s in 0..ns {
                let d = sep.of(x, sinks.position(s));
                point_source(d, sinks.mass[s], sinks.h_soft[s], &mut pull);
            }
            *ax += pull.acc[0];
            *ay += pull.acc[1];
            *az += pull.acc[2];
            *gpot += pull.phi;
        });
    // each sink feels the gas (in SIMD batches: every particle, every tick) and the other
    // sinks
    const CHUNK: usize = 4096;
    let mut sinks = sinks;
    for s in 0..ns {
        let xs = sinks.position(s);
        let xs_lanes = xs.map(Simd::splat);
        let hs = sinks.h_soft[s];
        let partial: Vec<([f64; 3], f64)> = (0..p.len())
            .into_par_iter()
            .step_by(CHUNK)
            .map(|start| {
                let end = (start + CHUNK).min(p.len());
                let batches = start + (end - start) / Simd::WIDTH * Simd::WIDTH;
                let mut batch = GravityAcc::<Simd>::default();
                for i in (start..batches).step_by(Simd::WIDTH) {
                    let x = std::array::from_fn(|k| Simd::load(&p.pos[k], i));
                    let d = sep.lanes(xs_lanes, x);
                    point_source(d, Simd::load(&p.mass, i), hs, &mut batch);
                }
                let mut rest = GravityAcc::<f64>::default();
                for i in batches..end {
                    let d = sep.of(xs, [p.pos[0][i], p.pos[1][i], p.pos[2][i]]);
                    point_source(d, p.mass[i], hs, &mut rest);
                }
                (
                    std::array::from_fn(|k| batch.acc[k].sum() + rest.acc[k]),
                    batch.phi.sum() + rest.phi,
                )
            })
            .collect();
        let mut pull = GravityAcc::<f64>::default();
        for (pa, pp) in partial {
            for k in 0..3 {
                pull.acc[k] += pa[k];
            }
            pull.phi += pp;
        }
        for t in (0..ns).filter(|&t| t != s) {
            let d = sep.of(xs, sinks.position(t));
            point_source(d, sinks.mass[t], hs.max(sinks.h_soft[t]), &mut pull);
        }
        for d in 0..3 {
            sinks.acc[d][s] = pull.acc[d];
        }
        sinks.gpot[s] = pull.phi;
    }
    p.sinks = sinks;
}

/// One accreted particle, as `accretion.ev` records it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Accretion {
    pub time: f64,
    pub sink_id: u64,
    pub particle_id: u64,
    pub mass: f64,
    /// position and velocity relative to the sink, before the merge
    pub dx: [f64; 3],
    pub dv: [f64; 3],
}

/// A point mass being merged into a sink.
#[derive(Clone, Copy, Debug)]
struct Body {
    mass: f64,
    pos: [f64; 3],
    vel: [f64; 3],
    acc: [f64; 3],
}

/// Gas particle i as a [`Body`], at its image nearest `centre` (the sink or the clump's
/// candidate it merges into).
fn gas_body(p: &Particles, i: usize, centre: [f64; 3], sep: Separation) -> Body {
    let rel = sep.of([p.pos[0][i], p.pos[1][i], p.pos[2][i]], centre);
    Body {
        mass: p.mass[i],
        pos: std::array::from_fn(|d| centre[d] + rel[d]),
        vel: [p.vel[0][i], p.vel[1][i], p.vel[2][i]],
        acc: [p.acc[0][i], p.acc[1][i], p.acc[2][i]],
    }
}

/// Merges bodies into sink `s`: mass, linear
/// momentum and angular momentum (orbital about the new centre of mass, into the spin) are
/// conserved; the acceleration is mass-weighted (Phantom `test_accretion`).
fn merge(sinks: &mut Sinks, s: usize, bodies: &[Body]) {
    let m0 = sinks.mass[s];
    let (x0, v0) = (sinks.position(s), sinks.velocity(s));
    let a0: [f64; 3] = std::array::from_fn(|d| sinks.acc[d][s]);
    let mut m = m0;
    let mut mx: [f64; 3] = std::array::from_fn(|d| m0 * x0[d]);
    let mut mv: [f64; 3] = std::array::from_fn(|d| m0 * v0[d]);
    let mut ma: [f64; 3] = std::array::from_fn(|d| m0 * a0[d]);
    for b in bodies {
        m += b.mass;
        for d in 0..3 {
            mx[d] += b.mass * b.pos[d];
            mv[d] += b.mass * b.vel[d];
            ma[d] += b.mass * b.acc[d];
        }
    }
    let x_new = mx.map(|c| c / m);
    let v_new = mv.map(|c| c / m);
    // spin += Σ m (x − x_new) × (v − v_new) over the old sink and every body
    let mut spin = [0.0; 3];
    for (mb, x, v) in
        std::iter::once((m0, x0, v0)).chain(bodies.iter().map(|b| (b.mass, b.pos, b.vel)))
    {
        let l = cross(sub(x, x_new), sub(v, v_new));
        for d in 0..3 {
            spin[d] += mb * l[d];
        }
    }
    sinks.mass[s] = m;
    sinks.m_accreted[s] += m - m0;
    for d in 0..3 {
        sinks.pos[d][s] = x_new[d];
        sinks.vel[d][s] = v_new[d];
        sinks.acc[d][s] = ma[d] / m;
        sinks.spin[d][s] += spin[d];
    }
}

/// Unconditional accretion (paper §3, sphNG `iphase = 1`): every gas particle closer than
/// r_acc to a sink (nearest image in a periodic box) is removed into the nearest such sink.
/// Returns what was accreted.
pub fn accrete(p: &mut Particles, domain: &Domain, time: f64) -> Vec<Accretion> {
    let ns = p.sinks.len();
    if ns == 0 {
        return Vec::new();
    }
    let sep = Separation::hydro(domain);
    let inside = inside_sinks(p, sep);
    if inside.is_empty() {
        return Vec::new();
    }
    let mut events = Vec::new();
    for s in 0..ns {
        let mut bodies = Vec::new();
        // in id order, so the merge does not depend on the particle order
        let mut mine: Vec<usize> = inside
            .iter()
            .filter(|&&(_, t)| t == s)
            .map(|&(i, _)| i)
            .collect();
        mine.sort_unstable_by_key(|&i| p.id[i]);
        let (xs, vs) = (p.sinks.position(s), p.sinks.velocity(s));
        for i in mine {
            let b = gas_body(p, i, xs, sep);
            bodies.push(b);
            events.push(Accretion {
                time,
                sink_id: p.sinks.id[s],
                particle_id: p.id[i],
                mass: b.mass,
                dx: sub(b.pos, xs),
                dv: sub(b.vel, vs),
            });
        }
        if !bodies.is_empty() {
            merge(&mut p.sinks, s, &bodies);
        }
    }
    let mut keep = vec![true; p.len()];
    for &(i, _) in &inside {
        keep[i] = false;
    }
    p.retain(&keep);
    events
}

/// Every gas particle inside a sink's accretion radius, with the nearest such sink, in
/// particle order. Runs on every tick over all the gas, so SIMD batches screen the
/// particles and only a batch with a lane inside is decided particle by particle.
fn inside_sinks(p: &Particles, sep: Separation) -> Vec<(usize, usize)> {
    let sinks = &p.sinks;
    let nearest = |i: usize| -> Option<usize> {
        let x = [p.pos[0][i], p.pos[1][i], p.pos[2][i]];
        (0..sinks.len())
            .map(|s| {
                let d = sep.of(x, sinks.position(s));
                (dot(d, d), s)
            })
            .filter(|&(r2, s)| r2 < sinks.r_acc[s] * sinks.r_acc[s])
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, s)| s)
    };
    // the screen's radius a little wider than r_acc, so that it never drops a lane the
    // exact test would keep
    let screen: Vec<([Simd; 3], Simd)> = (0..sinks.len())
        .map(|s| {
            let r = sinks.r_acc[s] * (1.0 + 1e-9);
            (sinks.position(s).map(Simd::splat), Simd::splat(r * r))
        })
        .collect();
    const CHUNK: usize = 4096;
    (0..p.len())
        .into_par_iter()
        .step_by(CHUNK)
        .flat_map_iter(|start| {
            let end = (start + CHUNK).min(p.len());
            let batches = start + (end - start) / Simd::WIDTH * Simd::WIDTH;
            let mut hits = Vec::new();
            let decide = |from: usize, to: usize, hits: &mut Vec<(usize, usize)>| {
                hits.extend((from..to).filter_map(|i| nearest(i).map(|s| (i, s))));
            };
            for i in (start..batches).step_by(Simd::WIDTH) {
                let x: [Simd; 3] = std::array::from_fn(|k| Simd::load(&p.pos[k], i));
                let near = screen.iter().any(|(xs, r2_acc)| {
                    let d = sep.lanes(x, *xs);
                    Simd::bitmask(dot(d, d).lt(*r2_acc)) != 0
                });
                if near {
                    decide(i, i + Simd::WIDTH, &mut hits);
                }
            }
            decide(batches, end, &mut hits);
            hits
        })
        .collect()
}

/// Why a candidate did not become a sink (spec §9 creation tests, in the order applied).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refusal {
    /// no gas denser than ρ_crit outside r_crit of every sink
    NoCandidate,
    /// h ≥ r_acc/2
    SmoothingLengthTooLarge,
    /// a neighbour is not active on this step
    NeighbourInactive,
    /// ∇·v > 0
    Expanding,
    /// ∇·a ≥ 0
    AccelerationDiverging,
    /// α = E_th/|E_grav| > 1/2
    TooHot,
    /// α + β > 1 with β = E_rot/|E_grav|
    TooMuchRotation,
    /// E_kin + E_th + E_grav ≥ 0
    Unbound,
}

/// What the creation tests measured for a candidate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ClumpEnergies {
    pub kinetic: f64,
    pub rotational: f64,
    pub thermal: f64,
    pub gravitational: f64,
    pub div_a: f64,
}

/// Specific thermal energy for the creation test: u for adiabatic gas, (3/2)P/ρ in
/// isothermal ranges and (P/ρ)/(Γ − 1) where the barotropic law stiffens (spec §9).
fn thermal_energy(prm: &RunParams, rho: f64, u: f64) -> f64 {
    let (pressure, c) = pressure_sound_speed(&prm.eos, rho, u);
    match prm.eos.kind {
        EosKind::Adiabatic => u,
        EosKind::Isothermal => 1.5 * pressure / rho,
        EosKind::Barotropic => {
            let gamma = c * c * rho / pressure.max(1e-300);
            if gamma > 1.0 + 1e-9 {
                pressure / rho / (gamma - 1.0)
            } else {
                1.5 * pressure / rho
            }
        }
    }
}

/// The creation tests for the densest eligible gas particle (spec §9, sphNG + Phantom),
/// given the latest derivatives. `active[i]` says whether particle i is on this step. On
/// success returns the candidate and its clump (the gas within r_acc of it).
pub fn creation_candidate(
    p: &Particles,
    prm: &RunParams,
    sp: &SinkParams,
    active: &dyn Fn(usize) -> bool,
) -> Result<(usize, Vec<usize>, ClumpEnergies), (Refusal, ClumpEnergies)> {
    let none = ClumpEnergies::default();
    let sep = Separation::hydro(&prm.domain);
    let x_of = |i: usize| [p.pos[0][i], p.pos[1][i], p.pos[2][i]];
    let far_from_sinks = |i: usize| {
        (0..p.sinks.len()).all(|s| {
            let d = sep.of(x_of(i), p.sinks.position(s));
            dot(d, d) >= sp.r_crit * sp.r_crit
        })
    };
    let cand = (0..p.len())
        .filter(|&i| p.rho[i] > sp.rho_crit && far_from_sinks(i))
        .max_by(|&a, &b| p.rho[a].total_cmp(&p.rho[b]).then(p.id[b].cmp(&p.id[a])))
        .ok_or((Refusal::NoCandidate, none))?;
    let forced = sp.f_crit_override > 0.0 && p.rho[cand] > sp.f_crit_override * sp.rho_crit;
    if 2.0 * p.h[cand] >= sp.r_acc && !forced {
        return Err((Refusal::SmoothingLengthTooLarge, none));
    }
    let xc = x_of(cand);
    let within = |i: usize, r: f64| {
        let d = sep.of(x_of(i), xc);
        dot(d, d) < r * r
    };
    let neighbours: Vec<usize> = (0..p.len())
        .filter(|&i| within(i, 2.0 * p.h[cand]))
        .collect();
    if !neighbours.iter().all(|&i| active(i)) {
        return Err((Refusal::NeighbourInactive, none));
    }
    let clump: Vec<usize> = (0..p.len()).filter(|&i| within(i, sp.r_acc)).collect();
    if forced {
        return Ok((cand, clump, none));
    }
    if p.divv[cand] > 0.0 {
        return Err((Refusal::Expanding, none));
    }
    let vc = [p.vel[0][cand], p.vel[1][cand], p.vel[2][cand]];
    let ac = [p.acc[0][cand], p.acc[1][cand], p.acc[2][cand]];
    let mut e = ClumpEnergies::default();
    // ∇·a ∝ Σ_b m_b (a_b − a_c)·∇_c W(h̄) over the clump (sphNG `divai`)
    for &b in clump.iter().filter(|&&b| b != cand) {
        let d = sep.of(xc, x_of(b));
        let r = dot(d, d).sqrt();
        let h_mean = 0.5 * (p.h[cand] + p.h[b]);
        let grad = cubic::dwdr(r, h_mean) / r;
        let da = [
            p.acc[0][b] - ac[0],
            p.acc[1][b] - ac[1],
            p.acc[2][b] - ac[2],
        ];
        e.div_a += p.mass[b] * grad * dot(da, d);
    }
    let mut rot = [0.0; 3];
    for &b in &clump {
        let dx = sep.of(x_of(b), xc);
        let dv = sub([p.vel[0][b], p.vel[1][b], p.vel[2][b]], vc);
        let m = p.mass[b];
        e.kinetic += 0.5 * m * dot(dv, dv);
        e.thermal += m * thermal_energy(prm, p.rho[b], p.u[b]);
        let l = cross(dx, dv);
        let perp = [
            dx[1] * dx[1] + dx[2] * dx[2],
            dx[0] * dx[0] + dx[2] * dx[2],
            dx[0] * dx[0] + dx[1] * dx[1],
        ];
        for k in 0..3 {
            if perp[k] > 0.0 {
                rot[k] += 0.5 * m * l[k] * l[k] / perp[k];
            }
        }
    }
    e.rotational = dot(rot, rot).sqrt();
    // E_grav = Σ over pairs m_i m_j φ(r_ij, h̄) (softened)
    for (k, &i) in clump.iter().enumerate() {
        for &j in &clump[k + 1..] {
            let d = sep.of(x_of(i), x_of(j));
            let h = 0.5 * (p.h[i] + p.h[j]);
            let (phi, _) = phi_and_dphi(dot(d, d).sqrt() / h);
            e.gravitational += p.mass[i] * p.mass[j] * phi / h;
        }
    }
    if e.div_a >= 0.0 {
        return Err((Refusal::AccelerationDiverging, e));
    }
    let egrav = e.gravitational.abs();
    let alpha = e.thermal / egrav;
    let beta = e.rotational / egrav;
    if alpha > 0.5 {
        return Err((Refusal::TooHot, e));
    }
    if alpha + beta > 1.0 {
        return Err((Refusal::TooMuchRotation, e));
    }
    if e.kinetic + e.thermal + e.gravitational >= 0.0 {
        return Err((Refusal::Unbound, e));
    }
    Ok((cand, clump, e))
}

/// Tries to form one sink from the densest eligible gas, of which the candidate and all its
/// neighbours must be `active` (at the end of their steps). On success the clump is merged
/// into a new sink (its B and ψ dropped with the particles) and its id is returned.
pub fn try_create(
    p: &mut Particles,
    prm: &RunParams,
    time: f64,
    active: Active,
) -> Result<u64, Refusal> {
    let Some(sp) = prm.sinks.filter(|s| s.create) else {
        return Err(Refusal::NoCandidate);
    };
    let (cand, clump, _) =
        creation_candidate(p, prm, &sp, &|i| active.has(i)).map_err(|(r, _)| r)?;
    let id = p.sinks.id.iter().max().map_or(0, |m| m + 1);
    let mut clump = clump;
    clump.sort_unstable_by_key(|&i| p.id[i]);
    // the clump's members at their images nearest the candidate, which lies inside r_acc
    // of each of them
    let (sep, xc) = (
        Separation::hydro(&prm.domain),
        [p.pos[0][cand], p.pos[1][cand], p.pos[2][cand]],
    );
    let bodies: Vec<Body> = clump.iter().map(|&i| gas_body(p, i, xc, sep)).collect();
    p.sinks
        .push(id, 0.0, [0.0; 3], [0.0; 3], sp.r_acc, sp.h_soft, time);
    let new = p.sinks.len() - 1;
    merge(&mut p.sinks, new, &bodies);
    let mut keep = vec![true; p.len()];
    for &i in &clump {
        keep[i] = false;
    }
    p.retain(&keep);
    Ok(id)
}
