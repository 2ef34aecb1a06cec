//! The force pass: grad-h pressure force and pdV work, artificial viscosity and
//! conductivity (spec equations.md §3, §6.1, §6.3), the Morris & Monaghan (1997) switch,
//! and in MHD runs every magnetic term (§4–7: Lorentz force with the Børve correction,
//! induction in either formalism, cleaning, resistivity) and dψ/dt. Gather form over
//! r_ab < 2 max(h_a, h_b): each particle sums every pair itself, so the pairwise terms are
//! antisymmetric to round-off and no thread writes another's slot.

use crate::eos::{evolves_u, pressure_sound_speed};
use crate::magnetic::{cleaning_speed, magnetosonic_speed, psi_of};
use crate::neighbours::{map_groups, CandidateList, Candidates, Reach, Reached};
use crate::params::{Domain, Formalism, MhdParams, PsiForm, RunParams};
use crate::particles::{Active, Particles};
use crate::tree::{wrap, Tree};
use bumpalo::Bump;
use lodestar_kernels::hydro::{dot, hydro_pair, Dissipation, HydroAcc, HydroSide, PairKernel};
use lodestar_kernels::mhd::{fast_speed, mhd_pair, MhdAcc, MhdSide, MhdTerms};
use lodestar_kernels::Lane;
use rayon::prelude::*;

/// Per-particle equation-of-state values every pair needs, computed once per evaluation.
struct Thermo {
    pressure: Vec<f64>,
    c_sound: Vec<f64>,
    p_term: Vec<f64>,
    omega_inv: Vec<f64>,
    omega_rho_inv: Vec<f64>,
    h_inv: Vec<f64>,
}

fn per_particle(n: usize, g: &(dyn Fn(usize) -> f64 + Sync)) -> Vec<f64> {
    (0..n).into_par_iter().map(g).collect()
}

fn thermo(parts: &Particles, prm: &RunParams) -> Thermo {
    let n = parts.len();
    let (pressure, c_sound): (Vec<f64>, Vec<f64>) = (0..n)
        .into_par_iter()
        .map(|i| pressure_sound_speed(&prm.eos, parts.rho[i], parts.u[i]))
        .unzip();
    Thermo {
        c_sound,
        p_term: per_particle(n, &|i| {
            pressure[i] / (parts.omega[i] * parts.rho[i] * parts.rho[i])
        }),
        omega_inv: per_particle(n, &|i| 1.0 / parts.omega[i]),
        omega_rho_inv: per_particle(n, &|i| 1.0 / (parts.omega[i] * parts.rho[i])),
        h_inv: per_particle(n, &|i| 1.0 / parts.h[i]),
        pressure,
    }
}

/// Per-particle magnetic values every pair needs (the fields of [`MhdSide`]).
struct Magnetic {
    omega_rho2_inv: Vec<f64>,
    aniso: Vec<f64>,
    pmag_term: Vec<f64>,
    psi_term: Vec<f64>,
    cw2: Vec<f64>,
    four_c2_rho_inv: Vec<f64>,
}

fn magnetic(parts: &Particles, th: &Thermo, mhd: &MhdParams) -> Magnetic {
    let n = parts.len();
    let rho2 = |i: usize| parts.rho[i] * parts.rho[i];
    let omega_rho2_inv = per_particle(n, &|i| th.omega_inv[i] / rho2(i));
    Magnetic {
        aniso: match mhd.formalism {
            Formalism::AverageH => per_particle(n, &|i| 1.0 / rho2(i)),
            Formalism::Standard => omega_rho2_inv.clone(),
        },
        pmag_term: per_particle(n, &|i| 0.5 * parts.b2(i) * omega_rho2_inv[i]),
        psi_term: per_particle(n, &|i| {
            if mhd.cleaning {
                psi_of(parts, i, th.c_sound[i], mhd) * omega_rho2_inv[i]
            } else {
                0.0
            }
        }),
        cw2: per_particle(n, &|i| {
            magnetosonic_speed(th.c_sound[i], parts.b2(i), parts.rho[i]).powi(2)
        }),
        four_c2_rho_inv: per_particle(n, &|i| 4.0 * th.c_sound[i].powi(2) / parts.rho[i]),
        omega_rho2_inv,
    }
}

/// Force-pass results of one particle.
#[derive(Clone, Copy, Default)]
struct ForceOut {
    acc: [f64; 3],
    du: f64,
    dbrho: [f64; 3],
    divb_sym: f64,
}

/// Counts of one force pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct ForceStats {
    /// pair lanes evaluated: the neighbours of each particle with r_ab < 2 max(h_a, h_b),
    /// padded to whole SIMD batches (the work of the pass)
    pub pairs: u64,
}

/// Computes dv/dt, du/dt, dα/dt and, in MHD runs, d(B/ρ)/dt, dψ/dt and the symmetric ∇·B
/// of every particle, given the density (and field) passes and the candidate lists they
/// kept (per group; `None` walks the tree again).
pub fn compute_forces<L: Lane>(
    parts: &mut Particles,
    tree: &Tree,
    domain: &Domain,
    prm: &RunParams,
    lists: &[Option<CandidateList>],
    active: Active,
) -> ForceStats {
    let th = thermo(parts, prm);
    let mag = prm.mhd.as_ref().map(|m| (magnetic(parts, &th, m), m));
    let diss = Dissipation {
        alpha_u: if evolves_u(&prm.eos) {
            prm.conductivity.alpha_u
        } else {
            0.0
        },
        conductivity_vsig_w: false,
    };
    let groups: Vec<Option<(Vec<ForceOut>, u64)>> = {
        let parts = &*parts;
        let mag = mag.as_ref().map(|(m, p)| {
            let terms = MhdTerms {
                formalism: p.formalism,
                chi: p.chi,
                resistivity: p.resistivity_signal,
            };
            (m, terms)
        });
        let ctx = GroupCtx {
            parts,
            th: &th,
            mag: mag.as_ref().map(|(m, t)| (*m, t)),
            tree,
            domain,
            diss: &diss,
            active,
        };
        // the sink rule's per-pair test only in runs with sinks, decided at compile time
        map_groups(tree, parts, domain, lists, active, |bump, cands, g| {
            if parts.sinks.is_empty() {
                force_group::<L, false>(bump, cands, &ctx, g)
            } else {
                force_group::<L, true>(bump, cands, &ctx, g)
            }
        })
    };
    let mut stats = ForceStats::default();
    let evolve_u = evolves_u(&prm.eos);
    for (&g, result) in tree.groups.iter().zip(&groups) {
        let Some((out, pairs)) = result else { continue };
        stats.pairs += pairs;
        let node = &tree.nodes[g];
        for (i, o) in (node.start..node.end).zip(out) {
            if !active.has(i) {
                continue;
            }
            for d in 0..3 {
                parts.acc[d][i] = o.acc[d];
            }
            parts.du[i] = if evolve_u { o.du } else { 0.0 };
            if parts.mhd {
                for d in 0..3 {
                    parts.dbrho[d][i] = o.dbrho[d];
                }
                parts.divb_sym[i] = o.divb_sym;
            }
        }
    }
    let v = prm.viscosity;
    // sqrt(c² + v_A²), which is c without a field
    let signal_speed = |i: usize| magnetosonic_speed(th.c_sound[i], parts.b2(i), parts.rho[i]);
    parts.dalpha = per_particle(parts.len(), &|i| {
        if !active.has(i) {
            parts.dalpha[i]
        } else if v.switch {
            // Morris & Monaghan (1997), sphNG form (spec §6.1): τ = h / (0.2 v_s)
            let tau = parts.h[i] / (0.2 * signal_speed(i)).max(1e-300);
            -(parts.alpha[i] - v.alpha_min) / tau + (-parts.divv[i]).max(0.0)
        } else {
            0.0
        }
    });
    if let Some(mhd) = &prm.mhd {
        parts.dpsi = per_particle(parts.len(), &|i| {
            if !active.has(i) {
                return parts.dpsi[i];
            }
            if !mhd.cleaning {
                return 0.0;
            }
            // Tricco & Price (2012), spec §7; c_h varies, so the ψ/c_h form is the default
            let c_h = cleaning_speed(th.c_sound[i], parts.b2(i), parts.rho[i], mhd);
            let psi = parts.psi[i];
            let source = match mhd.psi_form {
                PsiForm::OverCh => c_h,
                PsiForm::Psi => c_h * c_h,
            };
            -source * parts.divb[i]
                - mhd.sigma_clean * c_h * psi / parts.h[i]
                - 0.5 * psi * parts.divv[i]
        });
    }
    stats
}

/// What every group of the force pass reads.
struct GroupCtx<'a> {
    parts: &'a Particles,
    th: &'a Thermo,
    mag: Option<(&'a Magnetic, &'a MhdTerms)>,
    tree: &'a Tree,
    domain: &'a Domain,
    diss: &'a Dissipation,
    active: Active<'a>,
}

fn force_group<'b, L: Lane, const SINKS: bool>(
    bump: &'b Bump,
    cands: &Candidates<'b>,
    ctx: &GroupCtx,
    group: usize,
) -> (Vec<ForceOut>, u64) {
    let GroupCtx {
        parts,
        th,
        mag,
        tree,
        domain,
        diss,
        active,
    } = *ctx;
    let node = &tree.nodes[group];
    let periods = cands.periods(domain, node.half(), 2.0 * node.hmax.max(cands.hmax()));
    let field = |src: &[f64]| cands.field(bump, src);
    let vel: [_; 3] = std::array::from_fn(|d| field(&parts.vel[d]));
    let h_inv = field(&th.h_inv);
    let hydro = HydroSide {
        p_term: field(&th.p_term),
        omega_inv: field(&th.omega_inv),
        omega_rho_inv: field(&th.omega_rho_inv),
        rho: field(&parts.rho),
        pressure: field(&th.pressure),
        alpha: field(&parts.alpha),
        u: field(&parts.u),
    };
    let c_sound = field(&th.c_sound);
    let magnetic = mag.map(|(m, terms)| {
        let side = MhdSide {
            b: std::array::from_fn(|d| field(&parts.bfield[d])),
            omega_rho2_inv: field(&m.omega_rho2_inv),
            omega_inv: hydro.omega_inv,
            aniso: field(&m.aniso),
            pmag_term: field(&m.pmag_term),
            psi_term: field(&m.psi_term),
            cw2: field(&m.cw2),
            four_c2_rho_inv: field(&m.four_c2_rho_inv),
            rho: hydro.rho,
            alpha_b: field(&parts.alpha_b),
        };
        (side, m, terms)
    });
    let mut reached = Reached::new_in(bump, cands);
    let with_mean = matches!(mag, Some((_, t)) if t.formalism == Formalism::AverageH);
    let mut lanes = 0u64;
    // sinks relative to the group centre (nearest image), for the rule that a sink between
    // two particles switches off their forces (spec §9)
    let size = domain.size();
    let sinks_rel: Vec<[f64; 3]> = (0..parts.sinks.len())
        .map(|s| {
            let x = parts.sinks.position(s);
            std::array::from_fn(|d| wrap(x[d] - cands.centre[d], size[d], domain.periodic))
        })
        .collect();
    let reach_cands = 2.0 * cands.hmax();
    let out = (node.start..node.end)
        .map(|i| {
            if !active.has(i) {
                return ForceOut::default();
            }
            let xa_rel = cands.relative(parts, domain, i);
            let va: [L; 3] = std::array::from_fn(|d| L::splat(parts.vel[d][i]));
            let h_inv_a = L::splat(th.h_inv[i]);
            let a_side = HydroSide {
                p_term: L::splat(th.p_term[i]),
                omega_inv: L::splat(th.omega_inv[i]),
                omega_rho_inv: L::splat(th.omega_rho_inv[i]),
                rho: L::splat(parts.rho[i]),
                pressure: L::splat(th.pressure[i]),
                alpha: L::splat(parts.alpha[i]),
                u: L::splat(parts.u[i]),
            };
            let c_a = L::splat(th.c_sound[i]);
            let a_mag = magnetic.as_ref().map(|(_, m, _)| MhdSide {
                b: std::array::from_fn(|d| L::splat(parts.bfield[d][i])),
                omega_rho2_inv: L::splat(m.omega_rho2_inv[i]),
                omega_inv: a_side.omega_inv,
                aniso: L::splat(m.aniso[i]),
                pmag_term: L::splat(m.pmag_term[i]),
                psi_term: L::splat(m.psi_term[i]),
                cw2: L::splat(m.cw2[i]),
                four_c2_rho_inv: L::splat(m.four_c2_rho_inv[i]),
                rho: a_side.rho,
                alpha_b: L::splat(parts.alpha_b[i]),
            });
            let mut acc = HydroAcc::<L>::default();
            let mut macc = MhdAcc::<L>::default();
            let h_a = parts.h[i];
            // s − a of every sink that can lie between a and a neighbour (|s − a| < r_ab)
            let reach = (2.0 * h_a).max(reach_cands);
            let sinks_near: Vec<[L; 3]> = if !SINKS {
                Vec::new()
            } else {
                sinks_rel
                    .iter()
                    .map(|s| std::array::from_fn(|d| s[d] - xa_rel[d]))
                    .filter(|sa: &[f64; 3]| sa.iter().map(|c| c * c).sum::<f64>() < reach * reach)
                    .map(|sa| sa.map(L::splat))
                    .collect()
            };
            cands.reach::<L>(xa_rel, h_a, Reach::Mutual, &periods, &mut reached);
            let xa = xa_rel.map(L::splat);
            let lanes_a = reached.padded_len::<L>();
            lanes += lanes_a as u64;
            let gather = |cache_field: &[f64], c: usize| reached.gather::<L>(cache_field, c);
            for c in (0..lanes_a).step_by(L::WIDTH) {
                let (d, mb) = cands.separations(xa, &reached, c, &periods);
                let b_side = HydroSide {
                    p_term: gather(hydro.p_term, c),
                    omega_inv: gather(hydro.omega_inv, c),
                    omega_rho_inv: gather(hydro.omega_rho_inv, c),
                    rho: gather(hydro.rho, c),
                    pressure: gather(hydro.pressure, c),
                    alpha: gather(hydro.alpha, c),
                    u: gather(hydro.u, c),
                };
                let k = PairKernel::new(d, h_inv_a, gather(h_inv, c), with_mean);
                let dv: [L; 3] = std::array::from_fn(|d| va[d] - gather(vel[d], c));
                let w = dot(dv, k.rhat);
                // (s − a)·(s − b) < 0: the sink lies inside the sphere on the diameter ab
                let mb_force = if !SINKS || sinks_near.is_empty() {
                    mb
                } else {
                    sinks_near.iter().fold(mb, |m, sa| {
                        let s_b = std::array::from_fn(|k| sa[k] + d[k]);
                        L::select(dot(*sa, s_b).lt(L::splat(0.0)), L::splat(0.0), m)
                    })
                };
                let v_sig = match (&magnetic, &a_mag) {
                    (Some((side, _, terms)), Some(a_m)) => {
                        let b_m = MhdSide {
                            b: std::array::from_fn(|d| gather(side.b[d], c)),
                            omega_rho2_inv: gather(side.omega_rho2_inv, c),
                            omega_inv: b_side.omega_inv,
                            aniso: gather(side.aniso, c),
                            pmag_term: gather(side.pmag_term, c),
                            psi_term: gather(side.psi_term, c),
                            cw2: gather(side.cw2, c),
                            four_c2_rho_inv: gather(side.four_c2_rho_inv, c),
                            rho: b_side.rho,
                            alpha_b: gather(side.alpha_b, c),
                        };
                        // fast speeds projected on r̂, shared by viscosity and resistivity
                        let v_sig = L::splat(0.5)
                            * (fast_speed(a_m, dot(a_m.b, k.rhat))
                                + fast_speed(&b_m, dot(b_m.b, k.rhat)));
                        mhd_pair(&k, mb, mb_force, dv, w, v_sig, a_m, &b_m, terms, &mut macc);
                        v_sig
                    }
                    _ => L::splat(0.5) * (c_a + gather(c_sound, c)),
                };
                hydro_pair(&k, mb, mb_force, w, v_sig, &a_side, &b_side, diss, &mut acc);
            }
            let mut o = ForceOut {
                acc: acc.a.map(|x| x.sum()),
                du: acc.du.sum(),
                ..Default::default()
            };
            if let Some((_, m, _)) = &magnetic {
                for d in 0..3 {
                    o.acc[d] += macc.force[d].sum();
                    // ideal induction: −(aniso)_a Σ m_b v_ab (B_a·r̂) G_a (eqs 20/23)
                    o.dbrho[d] = macc.dbrho[d].sum() - m.aniso[i] * macc.induction[d].sum();
                }
                o.du += macc.du.sum();
                o.divb_sym = parts.rho[i] * macc.div_b_sym.sum();
            }
            o
        })
        .collect();
    (out, lanes)
}
