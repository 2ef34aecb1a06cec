//! Variable smoothing length: h and ρ solved together by Newton–Raphson with the Ω
//! (grad-h) term, bisection as the fallback (spec equations.md §2, paper eqs 10 and 16).
//! The same pass returns ∇·v and ∇×v with the converged h. Gather form: each particle
//! sums over b with r_ab < 2h_a and writes only its own slots.

use crate::error::{Error, Result};
use crate::neighbours::{find, CandidateList, Candidates, Reach, Reached, Search, SearchBox};
use crate::params::{DensityParams, Domain};
use crate::particles::{Active, Particles};
use crate::tree::Tree;
use bumpalo::Bump;
use lodestar_kernels::hydro::{DensityResult, DensitySums};
use lodestar_kernels::Lane;
use rayon::prelude::*;

/// Newton steps before the iteration falls back to bisection.
const NEWTON_MAX: usize = 30;
/// Total evaluations before the iteration is declared failed.
const ITER_MAX: usize = 200;
/// Candidate lists cover this factor beyond the current 2h (one Newton step may grow h by 1.2).
pub const REACH_MARGIN: f64 = 1.2;
/// A particle's own neighbour list covers this factor beyond 2h, so that the Newton steps
/// of a converging h reuse it.
const REACH_COMPACT: f64 = 1.05;

#[derive(Clone, Copy, Debug, Default)]
struct Converged {
    h: f64,
    rho: f64,
    omega: f64,
    divv: f64,
    curlv: [f64; 3],
    zeta: f64,
    neighbours: usize,
    iterations: usize,
    bisected: bool,
}

/// What the density pass did, for tests and logs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DensityStats {
    pub neighbours_min: usize,
    pub neighbours_max: usize,
    pub neighbours_mean: f64,
    /// most evaluations any particle needed
    pub iterations_max: usize,
    /// particles that needed the bisection fallback
    pub bisected: usize,
}

/// Iteration state of one particle.
#[derive(Clone, Copy)]
struct Solve {
    h: f64,
    /// bracket: g(lo) < 0 < g(hi), where g = ρ_sum − ρ_h
    lo: f64,
    hi: f64,
    iterations: usize,
    bisecting: bool,
    done: Option<Converged>,
}

/// Solves h–ρ for every active particle (starting from the current h) and stores h, ρ, Ω,
/// ∇·v, ∇×v, and with `softening` (self-gravity) the ζ term. Groups without an active
/// particle are skipped (no walk) and get no list.
/// Returns the statistics and, per group (in `tree.groups` order), the candidate list that
/// also covers the force pass's pairs while no h grew by more than [`REACH_MARGIN`].
pub fn compute_density<L: Lane>(
    parts: &mut Particles,
    tree: &Tree,
    domain: &Domain,
    prm: &DensityParams,
    softening: bool,
    active: Active,
) -> Result<(DensityStats, Vec<Option<CandidateList>>)> {
    let solved: Vec<(Vec<Converged>, Option<CandidateList>)> = {
        let parts = &*parts;
        tree.groups
            .par_iter()
            .map_init(Bump::new, |bump, &g| {
                let node = &tree.nodes[g];
                if !active.any(node.start..node.end) {
                    return Ok((Vec::new(), None));
                }
                bump.reset();
                // the ζ sums only where self-gravity needs them, decided at compile time
                if softening {
                    solve_group::<L, true>(bump, parts, tree, domain, prm, g, active)
                } else {
                    solve_group::<L, false>(bump, parts, tree, domain, prm, g, active)
                }
            })
            .collect::<Result<_>>()?
    };
    let mut stats = DensityStats {
        neighbours_min: usize::MAX,
        ..Default::default()
    };
    let mut neighbour_sum = 0usize;
    let mut grew_past_margin = false;
    let (groups, mut lists): (Vec<_>, Vec<_>) = solved.into_iter().unzip();
    for (&g, out) in tree.groups.iter().zip(&groups) {
        let node = &tree.nodes[g];
        for (i, c) in (node.start..node.end).zip(out) {
            if !active.has(i) {
                continue;
            }
            grew_past_margin |= c.h > REACH_MARGIN * parts.h[i];
            parts.h[i] = c.h;
            parts.rho[i] = c.rho;
            parts.omega[i] = c.omega;
            parts.divv[i] = c.divv;
            parts.zeta[i] = c.zeta;
            for d in 0..3 {
                parts.curlv[d][i] = c.curlv[d];
            }
            stats.neighbours_min = stats.neighbours_min.min(c.neighbours);
            stats.neighbours_max = stats.neighbours_max.max(c.neighbours);
            stats.iterations_max = stats.iterations_max.max(c.iterations);
            stats.bisected += usize::from(c.bisected);
            neighbour_sum += c.neighbours;
        }
    }
    if stats.neighbours_min == usize::MAX {
        stats.neighbours_min = 0;
    }
    stats.neighbours_mean = neighbour_sum as f64 / active.count(parts.len()).max(1) as f64;
    if grew_past_margin {
        lists.iter_mut().for_each(|l| *l = None);
    }
    Ok((stats, lists))
}

fn solve_group<L: Lane, const SOFTENING: bool>(
    bump: &Bump,
    parts: &Particles,
    tree: &Tree,
    domain: &Domain,
    prm: &DensityParams,
    group: usize,
    active: Active,
) -> Result<(Vec<Converged>, Option<CandidateList>)> {
    let node = &tree.nodes[group];
    let members = node.start..node.end;
    // inactive members start solved: they keep their (predicted) values
    let mut state: Vec<Solve> = members
        .clone()
        .map(|i| Solve {
            h: parts.h[i],
            lo: 0.0,
            hi: f64::INFINITY,
            iterations: 0,
            bisecting: false,
            done: (!active.has(i)).then(Converged::default),
        })
        .collect();
    let half_box = domain.size().map(|s| 0.5 * s);
    // the walks serve the active members alone
    let target = SearchBox::active(tree, parts, group, active);
    let mut first_walk = true;
    loop {
        let h_need = state
            .iter()
            .filter(|s| s.done.is_none())
            .map(|s| s.h)
            .fold(0.0f64, f64::max);
        if domain.periodic {
            // minimum image is exact while the kernel support 2h fits in half the box
            if (0..3).any(|d| 2.0 * h_need >= half_box[d]) {
                return Err(Error::Physics(format!(
                    "smoothing length {h_need:.4e} too large for the periodic box {:?} (2h must stay below half of each side): add particles or enlarge the box",
                    domain.size()
                )));
            }
        }
        // the first walk takes the force pass's pairs too (with the margin), so the list can
        // be kept for it; a walk for a smoothing length that grew beyond it is for this pass only
        let (list, radius) = if first_walk {
            let margin = Search::Mutual {
                margin: REACH_MARGIN,
            };
            let radius = 2.0 * REACH_MARGIN * target.hmax.max(h_need);
            (find(tree, parts, domain, target, margin), radius)
        } else {
            let radius = 2.0 * h_need * REACH_MARGIN;
            (
                find(tree, parts, domain, target, Search::Radius(radius)),
                radius,
            )
        };
        let cands = Candidates::build(bump, &list, tree, parts, domain, group);
        let periods = cands.periods(domain, node.half(), radius);
        let vel: [_; 3] = std::array::from_fn(|d| cands.field(bump, &parts.vel[d]));
        let mut reached = Reached::new_in(bump, &cands);
        let mut all_done = true;
        for (s, i) in state.iter_mut().zip(members.clone()) {
            if s.done.is_some() {
                continue;
            }
            let xa_rel = cands.relative(parts, domain, i);
            let va = [parts.vel[0][i], parts.vel[1][i], parts.vel[2][i]];
            // the neighbours within 2h·REACH_COMPACT, found again once h outgrows them
            let mut h_reached = 0.0;
            let mut sums_at = |h: f64| {
                if h > h_reached {
                    cands.reach::<L>(xa_rel, h, Reach::Own(REACH_COMPACT), &periods, &mut reached);
                    h_reached = h * REACH_COMPACT;
                }
                let h_inv = L::splat(1.0 / h);
                let (xa, va) = (xa_rel.map(L::splat), va.map(L::splat));
                let mut acc = DensitySums::<L>::default();
                for c in (0..reached.padded_len::<L>()).step_by(L::WIDTH) {
                    let (d, mb) = cands.separations(xa, &reached, c, &periods);
                    let dv = std::array::from_fn(|k| va[k] - reached.gather::<L>(vel[k], c));
                    let q = acc.add(d, dv, mb, h_inv);
                    if SOFTENING {
                        acc.add_softening(q, mb);
                    }
                }
                acc.finish(h)
            };
            while 2.0 * s.h <= radius {
                let res = sums_at(s.h);
                if let Some(c) = iterate(s, &res, parts.mass[i], prm)? {
                    s.done = Some(c);
                    break;
                }
                if s.iterations >= ITER_MAX {
                    return Err(Error::Physics(format!(
                        "h–ρ iteration failed to converge for particle id {} at ({:.4e}, {:.4e}, {:.4e}) after {ITER_MAX} evaluations (h = {:.4e}, bracket [{:.4e}, {:.4e}])",
                        parts.id[i], parts.pos[0][i], parts.pos[1][i], parts.pos[2][i], s.h, s.lo, s.hi
                    )));
                }
            }
            all_done &= s.done.is_some();
        }
        if all_done {
            let solved = state.into_iter().map(|s| s.done.expect("done")).collect();
            return Ok((solved, first_walk.then_some(list)));
        }
        first_walk = false;
    }
}

/// One Newton–Raphson (or bisection) update; returns the solution once converged.
fn iterate(
    s: &mut Solve,
    res: &DensityResult,
    mass: f64,
    prm: &DensityParams,
) -> Result<Option<Converged>> {
    s.iterations += 1;
    let h = s.h;
    let rho_h = mass * (prm.hfact / h).powi(3);
    let omega = 1.0 + h / (3.0 * rho_h) * res.drho_dh;
    let g = res.rho_sum - rho_h;
    if g < 0.0 {
        s.lo = s.lo.max(h);
    } else {
        s.hi = s.hi.min(h);
    }
    let newton_ok = !s.bisecting && omega > 0.0 && s.iterations <= NEWTON_MAX;
    let converged = if newton_ok {
        // spec §2: h_new = h + (ρ_h − ρ_sum) h / (3 ρ_h Ω), limited to [0.8h, 1.2h]
        let h_new = (h + (rho_h - res.rho_sum) * h / (3.0 * rho_h * omega)).clamp(0.8 * h, 1.2 * h);
        let done = ((h_new - h) / h).abs() < prm.tol;
        s.h = h_new;
        done
    } else {
        s.bisecting = true;
        s.h = if s.hi.is_finite() && s.lo > 0.0 {
            0.5 * (s.lo + s.hi)
        } else if g < 0.0 {
            1.25 * h
        } else {
            0.8 * h
        };
        (s.hi - s.lo) / h < prm.tol && omega > 0.0
    };
    if !converged {
        return Ok(None);
    }
    // ∇·v = −(1/Ωρ) Σ m v_ab·∇W; ∇×v = +(1/Ωρ) Σ m v_ab × ∇W, since ∂_j v_k ≈
    // −(1/Ωρ) Σ m (v_ab)_k ∂_j W (spec §2 prints the curl with the opposite sign)
    let scale = 1.0 / (omega * rho_h);
    Ok(Some(Converged {
        h,
        rho: rho_h,
        omega,
        divv: -scale * res.divv_sum,
        curlv: res.curlv_sum.map(|c| scale * c),
        // ζ = −(h/(3ρ)) Σ m_b χ(q)/h² (spec §2)
        zeta: -res.chi_sum / (3.0 * rho_h * h),
        neighbours: res.count,
        iterations: s.iterations,
        bisected: s.bisecting,
    }))
}
