//! Self-gravity of the gas (spec equations.md §8): kernel-softened pairs with the ζ grad-h
//! terms wherever the softening can matter, tree nodes as multipoles to octupole order beyond.
//! One walk per small node (at most [`WALK_SIZE`] particles): a node is used whole when,
//! seen from every point of the node's box, it is smaller than θ times its distance and no
//! pair can overlap in the softening (sphNG's criterion, spec §8); otherwise it is opened,
//! and the particles of opened leaves are summed directly: with the softened kernel if they
//! may lie within 2 max(h_a, h_b) of a point of the box, as point masses if not (the
//! softened kernel is Newtonian there); each particle takes those of the first kind that
//! lie beyond 2 max(h_a, h_b) of itself as point masses too. Accepted nodes more than
//! 1/`gravity.expansion` walk radii away are not summed for each particle: their field is
//! expanded about the walk's centre once, to third order in the offset, and each particle
//! evaluates the series. The box is always the whole
//! node's, whichever of its particles are active, so that a particle's gravity does not
//! depend on which others are. With θ = 0 every pair is direct, which is the direct sum.
//! Gather form: results do not depend on the thread count.

use crate::params::{Domain, GravityBoundary, GravityParams};
use crate::particles::{Active, Particles};
use crate::tree::{wrap, Tree};
use bumpalo::collections::Vec as BVec;
use bumpalo::Bump;
use lodestar_kernels::gravity::{
    beyond_softening, node_expansion, node_far_field, point_pair, softened_pair, GravityAcc,
    LocalExpansion, NodeSide, SofteningSide, NODE_FIELDS,
};
use lodestar_kernels::hydro::dot;
use lodestar_kernels::{min_image, Lane};
use rayon::prelude::*;

/// Position of padding lanes: massless, and far from everything.
const FAR: f64 = 1e30;

/// Counts of one gravity pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct GravityStats {
    /// softened pair lanes evaluated (padding included): the direct sources within
    /// 2 max(h_a, h_b) of each target
    pub pairs: u64,
    /// point-mass (Newtonian) pair lanes evaluated: every direct source (masked where the
    /// softened pair takes it) and the point masses of the walk
    pub points: u64,
    /// node lanes evaluated for each target
    pub nodes: u64,
    /// node lanes expanded about a walk's centre, once for all its targets
    pub expanded: u64,
    /// walks (groups with an active particle)
    pub walks: u64,
}

/// Whether separations wrap (periodic box with minimum image).
pub(crate) fn wraps(domain: &Domain, g: &GravityParams) -> bool {
    domain.periodic && g.boundary == GravityBoundary::MinimumImage
}

/// Adds the gas self-gravity to every active particle's acceleration and sets its
/// potential `gpot`. Needs h, Ω and ζ from the density pass and a refreshed tree.
pub fn compute_gravity<L: Lane>(
    parts: &mut Particles,
    tree: &mut Tree,
    domain: &Domain,
    prm: &GravityParams,
    active: Active,
) -> GravityStats {
    tree.refresh_moments(parts);
    let tree = &*tree;
    let walk: Vec<WalkNode> = tree
        .nodes
        .par_iter()
        .zip(tree.moments())
        .map(|(n, m)| WalkNode {
            com: m.com,
            size: m.size,
            hmax: n.hmax,
            start: n.start as u32,
            end: n.end as u32,
            next: n.next as u32,
            leaf: n.leaf,
        })
        .collect();
    let fields: Vec<[f64; NODE_FIELDS]> = tree.moments().par_iter().map(|m| m.fields()).collect();
    let ctx = Ctx {
        parts,
        tree,
        walk: &walk,
        fields: &fields,
        domain,
        prm,
        active,
    };
    let walkers: Vec<usize> = walk_groups(tree)
        .into_iter()
        .filter(|&g| active.any(tree.nodes[g].start..tree.nodes[g].end))
        .collect();
    let groups: Vec<(Vec<GravityAcc<f64>>, GravityStats)> = walkers
        .par_iter()
        .map_init(
            || (Bump::new(), SourceCounts::default()),
            |(bump, counts), &g| {
                bump.reset();
                gravity_group::<L>(bump, counts, &ctx, g)
            },
        )
        .collect();
    let mut stats = GravityStats::default();
    for (&g, (out, s)) in walkers.iter().zip(groups) {
        stats.pairs += s.pairs;
        stats.points += s.points;
        stats.nodes += s.nodes;
        stats.expanded += s.expanded;
        stats.walks += s.walks;
        let node = &tree.nodes[g];
        for (i, o) in (node.start..node.end).zip(out) {
            if !active.has(i) {
                continue;
            }
            for d in 0..3 {
                parts.acc[d][i] += o.acc[d];
            }
            parts.gpot[i] = o.phi;
        }
    }
    stats
}

/// Largest number of particles that share one gravity walk. The criterion is applied to the
/// walk's whole box, so smaller walks open fewer nodes per particle but walk more often.
pub const WALK_SIZE: usize = 32;

/// The largest nodes of at most [`WALK_SIZE`] particles, in particle order.
fn walk_groups(tree: &Tree) -> Vec<usize> {
    let mut out = Vec::new();
    let mut node = 0;
    while node < tree.nodes.len() {
        let n = &tree.nodes[node];
        if n.end - n.start <= WALK_SIZE || n.leaf {
            out.push(node);
            node = n.next;
        } else {
            node += 1;
        }
    }
    out
}

/// What the walk reads of a node, in one cache line: the tree's nodes and multipoles hold
/// four times as much. Particle indices in u32, as in any run that fits in memory.
struct WalkNode {
    com: [f64; 3],
    size: f64,
    hmax: f64,
    start: u32,
    end: u32,
    next: u32,
    leaf: bool,
}

/// How many sources the last group of a task had: the next one's vectors start with
/// room for as many, rather than growing (and copying) from empty.
#[derive(Clone, Copy, Default)]
struct SourceCounts {
    direct: usize,
    points: usize,
    nodes: usize,
    expanded: usize,
}

struct Ctx<'a> {
    parts: &'a Particles,
    tree: &'a Tree,
    walk: &'a [WalkNode],
    /// every node's [`lodestar_kernels::gravity::Moments::fields`]
    fields: &'a [[f64; NODE_FIELDS]],
    domain: &'a Domain,
    prm: &'a GravityParams,
    /// only these particles of a walked group are evaluated (the walk's sources serve them
    /// all; an inactive particle's result would be discarded)
    active: Active<'a>,
}

/// The sources of one group: direct particles and accepted nodes, SoA, positions relative
/// to the group centre, each padded to whole SIMD batches.
struct Sources<'b> {
    pos: [BVec<'b, f64>; 3],
    mass: BVec<'b, f64>,
    h_inv: BVec<'b, f64>,
    zeta_omega: BVec<'b, f64>,
    /// direct particles beyond 2 max(h) of every target: point masses
    point_pos: [BVec<'b, f64>; 3],
    point_mass: BVec<'b, f64>,
    /// accepted nodes summed for each target
    nodes: NodeList<'b>,
    /// accepted nodes far enough for the expansion about the group centre
    expanded: NodeList<'b>,
}

/// Accepted nodes, SoA: positions relative to the group centre, and for a list that
/// every target reads the nodes' [`lodestar_kernels::gravity::Moments::fields`] in columns
/// once the walk is done.
struct NodeList<'b> {
    pos: [BVec<'b, f64>; 3],
    /// the nodes (unpadded)
    index: BVec<'b, usize>,
    fields: [BVec<'b, f64>; NODE_FIELDS],
}

impl<'b> NodeList<'b> {
    /// Room for n nodes, with columns for their fields if `columns` (lists that
    /// [`NodeList::finish`] fills in).
    fn with_capacity_in(n: usize, columns: bool, bump: &'b Bump) -> Self {
        let in_columns = if columns { n } else { 0 };
        NodeList {
            pos: std::array::from_fn(|_| BVec::with_capacity_in(n, bump)),
            index: BVec::with_capacity_in(n, bump),
            fields: std::array::from_fn(|_| BVec::with_capacity_in(in_columns, bump)),
        }
    }

    fn push(&mut self, rel: [f64; 3], node: usize) {
        for d in 0..3 {
            self.pos[d].push(rel[d]);
        }
        self.index.push(node);
    }

    /// Pads the positions to whole batches with nodes far away.
    fn pad<L: Lane>(&mut self) {
        let padded = self.index.len().next_multiple_of(L::WIDTH);
        for d in 0..3 {
            self.pos[d].resize(padded, FAR);
        }
    }

    /// Pads to whole batches of massless nodes far away and fills in the nodes' fields, for
    /// lists that every target reads: the columns sized once, then each node's row copied
    /// across them.
    fn finish<L: Lane>(&mut self, fields: &[[f64; NODE_FIELDS]]) {
        self.pad::<L>();
        let padded = self.pos[0].len();
        for field in &mut self.fields {
            field.resize(padded, 0.0);
        }
        let mut columns = self.fields.each_mut().map(|f| f.as_mut_slice());
        for (i, &n) in self.index.iter().enumerate() {
            for (column, &value) in columns.iter_mut().zip(&fields[n]) {
                column[i] = value;
            }
        }
    }

    /// Batch c's nodes, from the columns of [`NodeList::finish`].
    #[inline(always)]
    fn node<L: Lane>(&self, c: usize) -> NodeSide<L> {
        NodeSide::from_fields(std::array::from_fn(|k| L::load(&self.fields[k], c)))
    }

    /// Batch c's nodes read from their rows in `fields`, massless past the end, for a list
    /// read once (the expansion's): no columns written and read back.
    #[inline(always)]
    fn node_of_rows<L: Lane>(&self, fields: &[[f64; NODE_FIELDS]], c: usize) -> NodeSide<L> {
        const MAX: usize = 8;
        let mut lanes = [[0.0; MAX]; NODE_FIELDS];
        for (lane, &n) in self.index[c..].iter().take(L::WIDTH).enumerate() {
            for (column, &value) in lanes.iter_mut().zip(&fields[n]) {
                column[lane] = value;
            }
        }
        NodeSide::from_fields(std::array::from_fn(|k| L::load(&lanes[k], 0)))
    }
}

/// Particle j's side of a softened pair: 1/h and the grad-h factor ζ/Ω.
fn softening_side(parts: &Particles, j: usize) -> SofteningSide<f64> {
    SofteningSide {
        h_inv: 1.0 / parts.h[j],
        zeta_omega: parts.zeta[j] / parts.omega[j],
    }
}

fn gravity_group<L: Lane>(
    bump: &Bump,
    counts: &mut SourceCounts,
    ctx: &Ctx,
    group: usize,
) -> (Vec<GravityAcc<f64>>, GravityStats) {
    let Ctx {
        parts,
        tree,
        walk,
        fields,
        domain,
        prm,
        ..
    } = *ctx;
    let g = &tree.nodes[group];
    let (gc, gh) = (g.centre(), g.half());
    let size = domain.size();
    let periodic = wraps(domain, prm);
    let room = |n: usize| n + L::WIDTH;
    let (direct, points) = (room(counts.direct), room(counts.points));
    let mut src = Sources {
        pos: std::array::from_fn(|_| BVec::with_capacity_in(direct, bump)),
        mass: BVec::with_capacity_in(direct, bump),
        h_inv: BVec::with_capacity_in(direct, bump),
        zeta_omega: BVec::with_capacity_in(direct, bump),
        point_pos: std::array::from_fn(|_| BVec::with_capacity_in(points, bump)),
        point_mass: BVec::with_capacity_in(points, bump),
        nodes: NodeList::with_capacity_in(room(counts.nodes), true, bump),
        expanded: NodeList::with_capacity_in(room(counts.expanded), false, bump),
    };
    // the group's particles lie within √(gh·gh) of its centre; a node is expanded when
    // that is below `expansion` times its distance (squares compared)
    let (group_radius2, expansion2) = (dot(gh, gh), prm.expansion * prm.expansion);
    // a source position relative to the group centre (nearest image when wrapping), its
    // squared distance from the group box, and whether everything within `extent` of it
    // has that same image as nearest from every point of the box (with the minimum image,
    // a node's multipoles or a point mass are otherwise not what the direct sum sees)
    let relative = |x: [f64; 3]| -> [f64; 3] {
        std::array::from_fn(|d| wrap(x[d] - gc[d], size[d], periodic))
    };
    let gap2 = |rel: &[f64; 3]| -> f64 {
        (0..3)
            .map(|d| (rel[d].abs() - gh[d]).max(0.0).powi(2))
            .sum()
    };
    let one_image = |rel: &[f64; 3], extent: f64| {
        !periodic || (0..3).all(|d| rel[d].abs() + extent + gh[d] < 0.5 * size[d])
    };
    let (g_start, g_end) = (g.start as u32, g.end as u32);
    let mut node = 0;
    while node < walk.len() {
        let n = &walk[node];
        let rel = relative(n.com);
        // distance from the node's centre of mass to the nearest point of the group box
        let d_min = gap2(&rel).sqrt();
        let contains_group = n.start < g_end && g_start < n.end;
        let far = !contains_group
            && one_image(&rel, n.size)
            && n.size < prm.theta * d_min
            && d_min >= n.size + 2.0 * g.hmax.max(n.hmax);
        if far {
            if group_radius2 < expansion2 * dot(rel, rel) {
                src.expanded.push(rel, node);
            } else {
                src.nodes.push(rel, node);
            }
            node = n.next as usize;
        } else if n.leaf {
            for j in n.start as usize..n.end as usize {
                let rel = relative([parts.pos[0][j], parts.pos[1][j], parts.pos[2][j]]);
                if one_image(&rel, 0.0) && gap2(&rel) >= (2.0 * g.hmax.max(parts.h[j])).powi(2) {
                    for d in 0..3 {
                        src.point_pos[d].push(rel[d]);
                    }
                    src.point_mass.push(parts.mass[j]);
                } else {
                    for d in 0..3 {
                        src.pos[d].push(rel[d]);
                    }
                    src.mass.push(parts.mass[j]);
                    let side = softening_side(parts, j);
                    src.h_inv.push(side.h_inv);
                    src.zeta_omega.push(side.zeta_omega);
                }
            }
            node = n.next as usize;
        } else {
            node += 1;
        }
    }
    *counts = SourceCounts {
        direct: src.mass.len(),
        points: src.point_mass.len(),
        nodes: src.nodes.index.len(),
        expanded: src.expanded.index.len(),
    };
    // padding to whole batches, then one batch more: the massless slot that pads each
    // particle's list of softened pairs
    let n_direct = src.mass.len().next_multiple_of(L::WIDTH);
    while src.mass.len() < n_direct + L::WIDTH {
        for d in 0..3 {
            src.pos[d].push(FAR);
        }
        src.mass.push(0.0);
        src.h_inv.push(1.0);
        src.zeta_omega.push(0.0);
    }
    let sentinel = (src.mass.len() - 1) as u32;
    let mut softened = BVec::with_capacity_in(n_direct + L::WIDTH, bump);
    softened.resize(n_direct + L::WIDTH, 0u32);
    while !src.point_mass.len().is_multiple_of(L::WIDTH) {
        for d in 0..3 {
            src.point_pos[d].push(FAR);
        }
        src.point_mass.push(0.0);
    }
    src.nodes.finish::<L>(fields);
    src.expanded.pad::<L>();
    // the far nodes' field about the group centre, at separations centre − centre of mass
    let mut expansion = LocalExpansion::<L>::default();
    for c in (0..src.expanded.pos[0].len()).step_by(L::WIDTH) {
        let d = std::array::from_fn(|k| -L::load(&src.expanded.pos[k], c));
        node_expansion(
            d,
            &src.expanded.node_of_rows::<L>(fields, c),
            &mut expansion,
        );
    }
    let expansion = expansion.sum();
    let periods = crate::tree::periods(domain, periodic);
    let mut softened_lanes = 0u64;
    let out = (g.start..g.end)
        .map(|i| {
            if !ctx.active.has(i) {
                return GravityAcc::default();
            }
            let xa: [f64; 3] =
                std::array::from_fn(|d| wrap(parts.pos[d][i] - gc[d], size[d], periodic));
            let xa_l = xa.map(L::splat);
            let a_one = softening_side(parts, i);
            let a = SofteningSide {
                h_inv: L::splat(a_one.h_inv),
                zeta_omega: L::splat(a_one.zeta_omega),
            };
            let mut acc = GravityAcc::<L>::default();
            // the direct sources near the group: those beyond 2 max(h_a, h_b) of a (q > 2 on
            // both sides) are point masses, the others are listed for the softened pair
            let zero = L::splat(0.0);
            let h2_inv_a = a.h_inv * a.h_inv;
            let mut n_softened = 0;
            for c in (0..n_direct).step_by(L::WIDTH) {
                let d: [L; 3] = std::array::from_fn(|k| {
                    min_image(xa_l[k] - L::load(&src.pos[k], c), periods[k])
                });
                let r2 = dot(d, d);
                let far = beyond_softening(r2, h2_inv_a, L::load(&src.h_inv, c));
                let mb = L::load(&src.mass, c);
                point_pair(d, L::select(far, mb, zero), &mut acc);
                let near = !L::bitmask(far) & ((1u32 << L::WIDTH) - 1);
                n_softened += L::compact(near, c as u32, &mut softened[n_softened..]);
            }
            let padded = n_softened.next_multiple_of(L::WIDTH);
            softened[n_softened..padded].fill(sentinel);
            softened_lanes += padded as u64;
            for c in (0..padded).step_by(L::WIDTH) {
                let slots = &softened[c..];
                let d = std::array::from_fn(|k| {
                    min_image(xa_l[k] - L::gather(&src.pos[k], slots), periods[k])
                });
                let b = SofteningSide {
                    h_inv: L::gather(&src.h_inv, slots),
                    zeta_omega: L::gather(&src.zeta_omega, slots),
                };
                softened_pair(d, L::gather(&src.mass, slots), &a, &b, &mut acc);
            }
            for c in (0..src.point_mass.len()).step_by(L::WIDTH) {
                let d = std::array::from_fn(|k| {
                    min_image(xa_l[k] - L::load(&src.point_pos[k], c), periods[k])
                });
                point_pair(d, L::load(&src.point_mass, c), &mut acc);
            }
            for c in (0..src.nodes.pos[0].len()).step_by(L::WIDTH) {
                let d = std::array::from_fn(|k| {
                    min_image(xa_l[k] - L::load(&src.nodes.pos[k], c), periods[k])
                });
                node_far_field(d, &src.nodes.node::<L>(c), &mut acc);
            }
            let expanded = expansion.at(xa);
            GravityAcc {
                acc: std::array::from_fn(|k| acc.acc[k].sum() + expanded.acc[k]),
                phi: acc.phi.sum() + expanded.phi,
            }
        })
        .collect();
    let count = (g.start..g.end).filter(|&i| ctx.active.has(i)).count() as u64;
    let stats = GravityStats {
        pairs: softened_lanes,
        points: count * (n_direct + src.point_mass.len()) as u64,
        nodes: count * src.nodes.pos[0].len() as u64,
        expanded: src.expanded.pos[0].len() as u64,
        walks: 1,
    };
    (out, stats)
}

/// The reference: acceleration and potential of each particle in `targets` by direct
/// summation over every particle with the softened pair formula (spec §8; Phantom
/// `directsum.f90`), O(N) per target. Needs h, Ω and ζ from the density pass.
pub fn direct_sum(
    parts: &Particles,
    domain: &Domain,
    prm: &GravityParams,
    targets: &[usize],
) -> Vec<([f64; 3], f64)> {
    let size = domain.size();
    let periodic = wraps(domain, prm);
    let side = |j: usize| softening_side(parts, j);
    targets
        .par_iter()
        .map(|&i| {
            let a = side(i);
            let mut acc = GravityAcc::<f64>::default();
            for j in 0..parts.len() {
                let d = std::array::from_fn(|k| {
                    wrap(parts.pos[k][i] - parts.pos[k][j], size[k], periodic)
                });
                softened_pair(d, parts.mass[j], &a, &side(j), &mut acc);
            }
            (acc.acc, acc.phi)
        })
        .collect()
}
