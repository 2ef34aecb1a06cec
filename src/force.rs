//! The force pass: grad-h pressure force and pdV work, artificial viscosity and
//! conductivity (spec equations.md §3, §6.1, §6.3), and the Morris & Monaghan (1997)
//! switch. Gather form over r_ab < 2 max(h_a, h_b): each particle sums every pair itself,
//! so the pairwise terms are antisymmetric to round-off and no thread writes another's slot.

use crate::eos::{evolves_u, pressure_sound_speed};
use crate::neighbours::{gather, CandidateList, Candidates, Search};
use crate::params::{Domain, RunParams};
use crate::particles::Particles;
use crate::tree::Tree;
use bumpalo::Bump;
use lodestar_kernels::hydro::{hydro_pair, Dissipation, HydroAcc, HydroSide, PairKernel};
use lodestar_kernels::{min_image, Lane};
use rayon::prelude::*;

/// Per-particle equation-of-state values every pair needs, computed once per evaluation.
struct Thermo {
    pressure: Vec<f64>,
    c_sound: Vec<f64>,
    p_term: Vec<f64>,
    omega_inv: Vec<f64>,
    h_inv: Vec<f64>,
}

fn thermo(parts: &Particles, prm: &RunParams) -> Thermo {
    let per_particle = |g: &(dyn Fn(usize) -> f64 + Sync)| -> Vec<f64> {
        (0..parts.len()).into_par_iter().map(g).collect()
    };
    let eos = |i: usize| pressure_sound_speed(&prm.eos, parts.rho[i], parts.u[i]);
    let pressure = per_particle(&|i| eos(i).0);
    Thermo {
        c_sound: per_particle(&|i| eos(i).1),
        p_term: per_particle(&|i| pressure[i] / (parts.omega[i] * parts.rho[i] * parts.rho[i])),
        omega_inv: per_particle(&|i| 1.0 / parts.omega[i]),
        h_inv: per_particle(&|i| 1.0 / parts.h[i]),
        pressure,
    }
}

/// Force-pass results of one particle: dv/dt and du/dt.
type ForceOut = ([f64; 3], f64);

/// Counts of one force pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct ForceStats {
    /// candidate pairs evaluated (the work of the pass)
    pub pairs: u64,
}

/// Computes dv/dt, du/dt and dα/dt of every particle, given the density pass and the
/// candidate lists it kept (per group; `None` walks the tree again).
pub fn compute_forces<L: Lane>(
    parts: &mut Particles,
    tree: &Tree,
    domain: &Domain,
    prm: &RunParams,
    lists: &[Option<CandidateList>],
) -> ForceStats {
    let th = thermo(parts, prm);
    let diss = Dissipation {
        alpha_u: if evolves_u(&prm.eos) {
            prm.conductivity.alpha_u
        } else {
            0.0
        },
        conductivity_vsig_w: false,
    };
    let groups: Vec<(Vec<ForceOut>, u64)> = {
        let parts = &*parts;
        tree.groups
            .par_iter()
            .zip(lists)
            .map_init(Bump::new, |bump, (&g, list)| {
                bump.reset();
                let cands = match list {
                    Some(list) => Candidates::build(bump, list, tree, parts, domain, g),
                    None => gather(bump, tree, parts, domain, g, Search::Mutual { margin: 1.0 }),
                };
                force_group::<L>(bump, &cands, parts, &th, tree, domain, &diss, g)
            })
            .collect()
    };
    let mut stats = ForceStats::default();
    let evolve_u = evolves_u(&prm.eos);
    for (&g, (out, pairs)) in tree.groups.iter().zip(&groups) {
        stats.pairs += pairs;
        let node = &tree.nodes[g];
        for (i, (a, du)) in (node.start..node.end).zip(out) {
            for (acc, a) in parts.acc.iter_mut().zip(a) {
                acc[i] = *a;
            }
            parts.du[i] = if evolve_u { *du } else { 0.0 };
        }
    }
    let v = prm.viscosity;
    parts.dalpha = (0..parts.len())
        .into_par_iter()
        .map(|i| {
            if v.switch {
                // Morris & Monaghan (1997), sphNG form (spec §6.1): τ = h / (0.2 v_s)
                let tau = parts.h[i] / (0.2 * th.c_sound[i]).max(1e-300);
                -(parts.alpha[i] - v.alpha_min) / tau + (-parts.divv[i]).max(0.0)
            } else {
                0.0
            }
        })
        .collect();
    stats
}

#[allow(clippy::too_many_arguments)]
fn force_group<'b, L: Lane>(
    bump: &'b Bump,
    cands: &Candidates<'b>,
    parts: &Particles,
    th: &Thermo,
    tree: &Tree,
    domain: &Domain,
    diss: &Dissipation,
    group: usize,
) -> (Vec<ForceOut>, u64) {
    let node = &tree.nodes[group];
    let periods = cands.periods(domain, node.half(), 2.0 * node.hmax.max(cands.hmax()));
    let mass = cands.masses(bump, &parts.mass);
    let vel: [_; 3] = std::array::from_fn(|d| cands.field(bump, &parts.vel[d]));
    let h_inv = cands.field(bump, &th.h_inv);
    let p_term = cands.field(bump, &th.p_term);
    let omega_inv = cands.field(bump, &th.omega_inv);
    let rho = cands.field(bump, &parts.rho);
    let pressure = cands.field(bump, &th.pressure);
    let c_sig = cands.field(bump, &th.c_sound);
    let alpha = cands.field(bump, &parts.alpha);
    let u = cands.field(bump, &parts.u);
    let out = (node.start..node.end)
        .map(|i| {
            let xa_rel = cands.relative(parts, domain, i);
            let xa = xa_rel.map(L::splat);
            let a_side = HydroSide {
                v: std::array::from_fn(|d| L::splat(parts.vel[d][i])),
                h_inv: L::splat(th.h_inv[i]),
                p_term: L::splat(th.p_term[i]),
                omega_inv: L::splat(th.omega_inv[i]),
                rho: L::splat(parts.rho[i]),
                pressure: L::splat(th.pressure[i]),
                c_sig: L::splat(th.c_sound[i]),
                alpha: L::splat(parts.alpha[i]),
                u: L::splat(parts.u[i]),
            };
            let mut acc = HydroAcc::<L>::default();
            let h_a = parts.h[i];
            cands.for_each_reachable(xa_rel, h_a, true, &periods, |ch| {
                for c in (ch.start..ch.end).step_by(L::WIDTH) {
                    let d = std::array::from_fn(|k| {
                        min_image(xa[k] - L::load(&cands.pos[k], c), periods[k])
                    });
                    let b_side = HydroSide {
                        v: std::array::from_fn(|k| L::load(vel[k], c)),
                        h_inv: L::load(h_inv, c),
                        p_term: L::load(p_term, c),
                        omega_inv: L::load(omega_inv, c),
                        rho: L::load(rho, c),
                        pressure: L::load(pressure, c),
                        c_sig: L::load(c_sig, c),
                        alpha: L::load(alpha, c),
                        u: L::load(u, c),
                    };
                    let k = PairKernel::new(d, a_side.h_inv, b_side.h_inv);
                    hydro_pair(&k, L::load(mass, c), &a_side, &b_side, diss, &mut acc);
                }
            });
            (acc.a.map(|x| x.sum()), acc.du.sum())
        })
        .collect();
    (out, (cands.len() * (node.end - node.start)) as u64)
}
