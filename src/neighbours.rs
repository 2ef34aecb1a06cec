//! Neighbour candidates of a particle group. One tree walk ([`find`]) gives a candidate
//! list, kept from the density pass for the force pass of the same evaluation; from it
//! [`Candidates::build`] fills a contiguous SoA cache in a bump arena reset per group:
//! positions relative to the group centre, shifted to the nearest periodic image, in chunks
//! (one per source leaf) padded to whole SIMD batches with massless far-away dummies.

use crate::params::Domain;
use crate::particles::{Active, Particles};
use crate::tree::{box_gap2, wrap, Tree};
use bumpalo::collections::Vec as BVec;
use bumpalo::Bump;
use lodestar_kernels::{min_image, Lane, Simd};

/// Position given to padding lanes: every kernel of a real particle is zero there.
const FAR: f64 = 1e30;

/// Which pairs a loop needs.
#[derive(Clone, Copy, Debug)]
pub enum Search {
    /// every b within `radius` of some particle of the group (gather loops: 2h_a)
    Radius(f64),
    /// every b with r_ab < margin · 2 max(h_a, h_b) for some a of the group (force loops;
    /// a margin > 1 lets the density pass's list serve the force pass after h changes)
    Mutual { margin: f64 },
}

/// The candidates of one group, as particle indices in runs of one source leaf each.
#[derive(Clone, Debug, Default)]
pub struct CandidateList {
    pub idx: Vec<usize>,
    /// end of each source leaf's run in `idx`
    pub run_ends: Vec<usize>,
}

/// Walks the tree once for the group held by node `group`: every particle that may pair
/// with one of the group's under `search`, tested against the group's box.
pub fn find(
    tree: &Tree,
    parts: &Particles,
    domain: &Domain,
    group: usize,
    search: Search,
) -> CandidateList {
    let g = &tree.nodes[group];
    let (gc, gh) = (g.centre(), g.half());
    let size = domain.size();
    let reach = |hmax: f64| match search {
        Search::Radius(r) => r,
        Search::Mutual { margin } => 2.0 * margin * g.hmax.max(hmax),
    };
    let mut list = CandidateList::default();
    let mut node = 0;
    while node < tree.nodes.len() {
        let n = &tree.nodes[node];
        let r = reach(n.hmax);
        if box_gap2(gc, gh, n.centre(), n.half(), domain) >= r * r {
            node = n.next;
            continue;
        }
        if !n.leaf {
            node += 1;
            continue;
        }
        let before = list.idx.len();
        for j in n.start..n.end {
            // the image nearest the group centre gives the exact distance to the group box
            let mut gap2 = 0.0;
            for d in 0..3 {
                let rel = wrap(parts.pos[d][j] - gc[d], size[d], domain.periodic);
                let sep = rel.abs() - gh[d];
                if sep > 0.0 {
                    gap2 += sep * sep;
                }
            }
            let rj = reach(parts.h[j]);
            if gap2 < rj * rj {
                list.idx.push(j);
            }
        }
        if list.idx.len() > before {
            list.run_ends.push(list.idx.len());
        }
        node = n.next;
    }
    list
}

/// A run of candidates from one source leaf, padded to whole SIMD batches, with its box
/// (relative to the group centre) so a loop can skip it for particles it cannot reach
/// ([`Candidates::for_each_reachable`]).
#[derive(Clone, Copy, Debug)]
pub struct Chunk {
    /// range in the padded cache
    pub start: usize,
    pub end: usize,
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    pub hmax: f64,
}

pub struct Candidates<'b> {
    /// particle index of every cache slot (padding slots repeat the last real index)
    pub idx: BVec<'b, usize>,
    /// positions relative to the group centre (nearest image), padded
    pub pos: [BVec<'b, f64>; 3],
    /// whether a slot holds a real particle
    real: BVec<'b, bool>,
    pub chunks: BVec<'b, Chunk>,
    /// the chunks' boxes as SoA (centre, half-width, h_max), padded to whole SIMD batches
    /// with boxes nothing reaches, for testing a particle against 8 chunks at once
    chunk_centre: [BVec<'b, f64>; 3],
    chunk_half: [BVec<'b, f64>; 3],
    chunk_hmax: BVec<'b, f64>,
    /// the group's centre
    pub centre: [f64; 3],
    /// real candidates (without padding)
    count: usize,
}

impl<'b> Candidates<'b> {
    /// Real candidates (without padding).
    pub fn len(&self) -> usize {
        self.count
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Padded length, a whole number of SIMD batches.
    pub fn padded_len(&self) -> usize {
        self.pos[0].len()
    }

    /// Gathers one per-particle field into the cache. Padding slots repeat a real
    /// particle's value: finite, and multiplied by the zero mass of [`Candidates::masses`].
    pub fn field(&self, bump: &'b Bump, src: &[f64]) -> &'b [f64] {
        let idx = &self.idx[..];
        bump.alloc_slice_fill_with(idx.len(), |k| src[idx[k]])
    }

    /// The candidates' masses, zero in the padding slots: every pair term carries m_b, so
    /// padding lanes contribute nothing wherever their (far, or wrapped) positions land.
    pub fn masses(&self, bump: &'b Bump, mass: &[f64]) -> &'b [f64] {
        let (idx, real) = (&self.idx[..], &self.real[..]);
        bump.alloc_slice_fill_with(idx.len(), |k| if real[k] { mass[idx[k]] } else { 0.0 })
    }

    /// Real candidate indices.
    pub fn indices(&self) -> impl Iterator<Item = usize> + '_ {
        self.idx
            .iter()
            .zip(self.real.iter())
            .filter(|(_, &r)| r)
            .map(|(&j, _)| j)
    }

    /// Per-axis (L, 1/L) for [`lodestar_kernels::min_image`] in the pair loops, for the axes
    /// where it is needed: periodic ones along which the group's half-width plus the pair
    /// reach `reach` could exceed half the box (elsewhere the images taken about the group
    /// centre are already the nearest ones).
    pub fn periods(
        &self,
        domain: &Domain,
        group_half: [f64; 3],
        reach: f64,
    ) -> [Option<(f64, f64)>; 3] {
        let size = domain.size();
        std::array::from_fn(|d| {
            (domain.periodic && group_half[d] + reach >= 0.5 * size[d])
                .then(|| (size[d], 1.0 / size[d]))
        })
    }

    /// Largest smoothing length among the candidates.
    pub fn hmax(&self) -> f64 {
        self.chunks.iter().map(|c| c.hmax).fold(0.0, f64::max)
    }

    /// Position of particle `i` relative to the group centre (nearest image).
    pub fn relative(&self, parts: &Particles, domain: &Domain, i: usize) -> [f64; 3] {
        let size = domain.size();
        std::array::from_fn(|d| wrap(parts.pos[d][i] - self.centre[d], size[d], domain.periodic))
    }
}

/// The cache of a group's candidates, filled from [`find`].
pub fn gather<'b>(
    bump: &'b Bump,
    tree: &Tree,
    parts: &Particles,
    domain: &Domain,
    group: usize,
    search: Search,
) -> Candidates<'b> {
    let list = find(tree, parts, domain, group, search);
    Candidates::build(bump, &list, tree, parts, domain, group)
}

/// Runs `f` on every group of the tree that holds an active particle, in parallel (in
/// `tree.groups` order; `None` for the others), each with its candidate cache built from the
/// density pass's list (`None`: a fresh walk for the force pass's pairs) in a per-task
/// arena: the loop of the field and force passes.
pub fn map_groups<T: Send>(
    tree: &Tree,
    parts: &Particles,
    domain: &Domain,
    lists: &[Option<CandidateList>],
    active: Active,
    f: impl for<'b> Fn(&'b Bump, &Candidates<'b>, usize) -> T + Sync,
) -> Vec<Option<T>> {
    use rayon::prelude::*;
    tree.groups
        .par_iter()
        .zip(lists)
        .map_init(Bump::new, |bump, (&g, list)| {
            let node = &tree.nodes[g];
            if !active.any(node.start..node.end) {
                return None;
            }
            bump.reset();
            let cands = match list {
                Some(list) => Candidates::build(bump, list, tree, parts, domain, g),
                None => gather(bump, tree, parts, domain, g, Search::Mutual { margin: 1.0 }),
            };
            Some(f(bump, &cands, g))
        })
        .collect()
}

impl<'b> Candidates<'b> {
    /// Fills the cache from a candidate list at the particles' current positions and h.
    pub fn build(
        bump: &'b Bump,
        list: &CandidateList,
        tree: &Tree,
        parts: &Particles,
        domain: &Domain,
        group: usize,
    ) -> Candidates<'b> {
        let gc = tree.nodes[group].centre();
        let size = domain.size();
        let padded = list.idx.len() + list.run_ends.len() * (Simd::WIDTH - 1);
        let mut c = Candidates {
            idx: BVec::with_capacity_in(padded, bump),
            pos: std::array::from_fn(|_| BVec::with_capacity_in(padded, bump)),
            real: BVec::with_capacity_in(padded, bump),
            chunks: BVec::with_capacity_in(list.run_ends.len(), bump),
            chunk_centre: std::array::from_fn(|_| BVec::new_in(bump)),
            chunk_half: std::array::from_fn(|_| BVec::new_in(bump)),
            chunk_hmax: BVec::new_in(bump),
            centre: gc,
            count: list.idx.len(),
        };
        let mut run_start = 0;
        for &run_end in &list.run_ends {
            let mut chunk = Chunk {
                start: c.idx.len(),
                end: 0,
                lo: [f64::INFINITY; 3],
                hi: [f64::NEG_INFINITY; 3],
                hmax: 0.0,
            };
            for &j in &list.idx[run_start..run_end] {
                c.idx.push(j);
                c.real.push(true);
                for d in 0..3 {
                    let rel = wrap(parts.pos[d][j] - gc[d], size[d], domain.periodic);
                    c.pos[d].push(rel);
                    chunk.lo[d] = chunk.lo[d].min(rel);
                    chunk.hi[d] = chunk.hi[d].max(rel);
                }
                chunk.hmax = chunk.hmax.max(parts.h[j]);
            }
            let last = list.idx[run_end - 1];
            while !(c.idx.len() - chunk.start).is_multiple_of(Simd::WIDTH) {
                c.idx.push(last);
                c.real.push(false);
                for d in 0..3 {
                    c.pos[d].push(FAR);
                }
            }
            chunk.end = c.idx.len();
            for d in 0..3 {
                c.chunk_centre[d].push(0.5 * (chunk.lo[d] + chunk.hi[d]));
                c.chunk_half[d].push(0.5 * (chunk.hi[d] - chunk.lo[d]));
            }
            c.chunk_hmax.push(chunk.hmax);
            c.chunks.push(chunk);
            run_start = run_end;
        }
        // padding boxes: a negative-infinite half-width puts them infinitely far from every
        // point, with or without the periodic wrap (which can map FAR anywhere in the box)
        while !c.chunk_hmax.len().is_multiple_of(Simd::WIDTH) {
            for d in 0..3 {
                c.chunk_centre[d].push(0.0);
                c.chunk_half[d].push(f64::NEG_INFINITY);
            }
            c.chunk_hmax.push(0.0);
        }
        c
    }

    /// Calls `visit` with every chunk that a particle at `x` (relative to the group centre)
    /// with smoothing length `h` can reach: within 2h, or within 2 max(h, h_chunk) when
    /// `mutual`. Boxes are tested a SIMD batch of chunks at a time, through the periodic
    /// boundary along the axes of `periods`.
    #[inline]
    pub fn for_each_reachable(
        &self,
        x: [f64; 3],
        h: f64,
        mutual: bool,
        periods: &[Option<(f64, f64)>; 3],
        mut visit: impl FnMut(&Chunk),
    ) {
        let zero = Simd::splat(0.0);
        let two_h = Simd::splat(2.0 * h);
        for base in (0..self.chunk_hmax.len()).step_by(Simd::WIDTH) {
            let mut gap2 = zero;
            for d in 0..3 {
                let off = Simd::splat(x[d]) - Simd::load(&self.chunk_centre[d], base);
                let sep = min_image(off, periods[d]).abs() - Simd::load(&self.chunk_half[d], base);
                let sep = sep.max(zero);
                gap2 += sep * sep;
            }
            let reach = if mutual {
                two_h.max(Simd::splat(2.0) * Simd::load(&self.chunk_hmax, base))
            } else {
                two_h
            };
            let mut bits = Simd::bitmask(gap2.lt(reach * reach));
            while bits != 0 {
                let k = bits.trailing_zeros() as usize;
                visit(&self.chunks[base + k]);
                bits &= bits - 1;
            }
        }
    }
}
