//! The field pass, between density and forces in MHD runs: B = ρ (B/ρ) with the new
//! densities, the gradient matrix ∂_j B^i (spec §2, h_a only), and from it the
//! difference-form ∇·B (which the cleaning uses, spec §7), ∇×B (the current density) and
//! the Tricco & Price (2013) resistivity switch α_B = clamp(h|∇B|/|B|, 0, 1) (spec §6.2),
//! which the force pass needs for every neighbour, hence a pass of its own.

use crate::neighbours::{map_groups, CandidateList, Candidates, Reach, Reached};
use crate::params::{Domain, MhdParams, PsiForm};
use crate::particles::{Active, Particles};
use crate::tree::Tree;
use bumpalo::Bump;
use lodestar_kernels::mhd::FieldGradientSums;
use lodestar_kernels::Lane;
use rayon::prelude::*;

/// sqrt(c² + v_A²) = sqrt(c² + B²/ρ) (μ0 = 1): the fast speed across the field, the
/// signal speed of the switches and of the timestep (spec §6.1, §11).
pub fn magnetosonic_speed(c_sound: f64, b2: f64, rho: f64) -> f64 {
    (c_sound * c_sound + b2 / rho).sqrt()
}

/// The cleaning speed c_h = f_clean sqrt(c² + v_A²) (spec §7).
pub fn cleaning_speed(c_sound: f64, b2: f64, rho: f64, mhd: &MhdParams) -> f64 {
    mhd.f_clean * magnetosonic_speed(c_sound, b2, rho)
}

/// ψ itself from the evolved cleaning variable ψ/c_h or ψ (`mhd.psi_form`).
pub fn psi_physical(psi: f64, c_h: f64, mhd: &MhdParams) -> f64 {
    match mhd.psi_form {
        PsiForm::OverCh => c_h * psi,
        PsiForm::Psi => psi,
    }
}

/// ψ of particle i, whose sound speed is `c_sound`.
pub fn psi_of(p: &Particles, i: usize, c_sound: f64, mhd: &MhdParams) -> f64 {
    psi_physical(
        p.psi[i],
        cleaning_speed(c_sound, p.b2(i), p.rho[i], mhd),
        mhd,
    )
}

/// What the pass gives one particle: ∇·B, ∇×B and α_B.
#[derive(Clone, Copy, Default)]
struct FieldOut {
    divb: f64,
    curlb: [f64; 3],
    alpha_b: f64,
}

/// Sets B, ∇·B, ∇×B and α_B of every particle from B/ρ at the converged densities, using
/// the density pass's candidate lists (`None` walks the tree again).
pub fn compute_field_gradients<L: Lane>(
    parts: &mut Particles,
    tree: &Tree,
    domain: &Domain,
    mhd: &MhdParams,
    lists: &[Option<CandidateList>],
    active: Active,
) {
    for d in 0..3 {
        let (bfield, b_rho, rho) = (&mut parts.bfield[d], &parts.b_rho[d], &parts.rho);
        bfield
            .par_iter_mut()
            .zip(b_rho)
            .zip(rho)
            .for_each(|((b, br), r)| *b = br * r);
    }
    let groups: Vec<Option<Vec<FieldOut>>> = {
        let parts = &*parts;
        map_groups(tree, parts, domain, lists, active, |bump, cands, g| {
            let ctx = FieldCtx {
                parts,
                tree,
                domain,
                mhd,
                active,
            };
            field_group::<L>(bump, cands, &ctx, g)
        })
    };
    for (&g, out) in tree.groups.iter().zip(&groups) {
        let Some(out) = out else { continue };
        let node = &tree.nodes[g];
        for (i, o) in (node.start..node.end).zip(out) {
            if !active.has(i) {
                continue;
            }
            parts.divb[i] = o.divb;
            parts.alpha_b[i] = o.alpha_b;
            for d in 0..3 {
                parts.curlb[d][i] = o.curlb[d];
            }
        }
    }
}

/// What every group of the field pass reads.
struct FieldCtx<'a> {
    parts: &'a Particles,
    tree: &'a Tree,
    domain: &'a Domain,
    mhd: &'a MhdParams,
    active: Active<'a>,
}

fn field_group<'b, L: Lane>(
    bump: &'b Bump,
    cands: &Candidates<'b>,
    ctx: &FieldCtx,
    group: usize,
) -> Vec<FieldOut> {
    let FieldCtx {
        parts,
        tree,
        domain,
        mhd,
        active,
    } = *ctx;
    let node = &tree.nodes[group];
    let periods = cands.periods(domain, node.half(), 2.0 * node.hmax);
    let bfield: [_; 3] = std::array::from_fn(|d| cands.field(bump, &parts.bfield[d]));
    let mut reached = Reached::new_in(bump, cands);
    (node.start..node.end)
        .map(|i| {
            if !active.has(i) {
                return FieldOut::default();
            }
            let xa_rel = cands.relative(parts, domain, i);
            let b_a: [f64; 3] = std::array::from_fn(|d| parts.bfield[d][i]);
            let b_a_lanes = b_a.map(L::splat);
            let h = parts.h[i];
            let h_inv = L::splat(1.0 / h);
            let mut sums = FieldGradientSums::<L>::default();
            cands.reach::<L>(xa_rel, h, Reach::Own(1.0), &periods, &mut reached);
            let xa = xa_rel.map(L::splat);
            for c in (0..reached.padded_len::<L>()).step_by(L::WIDTH) {
                let (d, mb) = cands.separations(xa, &reached, c, &periods);
                let db = std::array::from_fn(|k| b_a_lanes[k] - reached.gather::<L>(bfield[k], c));
                sums.add(d, db, mb, h_inv);
            }
            // g[i][j] = ∂_j B^i
            let g = sums.finish(h, parts.omega[i], parts.rho[i]);
            let grad_norm = g.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
            let b_norm = b_a.iter().map(|x| x * x).sum::<f64>().sqrt();
            let alpha_b = if !mhd.resistivity_switch {
                mhd.alpha_b
            } else if b_norm > 0.0 {
                // Tricco & Price (2013): set, not integrated
                (h * grad_norm / b_norm).clamp(mhd.alpha_b_min, mhd.alpha_b_max)
            } else {
                mhd.alpha_b_min
            };
            FieldOut {
                divb: g[0][0] + g[1][1] + g[2][2],
                curlb: [g[2][1] - g[1][2], g[0][2] - g[2][0], g[1][0] - g[0][1]],
                alpha_b,
            }
        })
        .collect()
}
