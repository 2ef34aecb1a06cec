//! Neighbour candidates of a particle group, gathered by one tree walk into a contiguous
//! SoA cache (a bump arena reset per group): positions relative to the group centre,
//! already shifted to the nearest periodic image, padded to whole SIMD batches with
//! far-away dummies whose kernel terms vanish.

use crate::params::Domain;
use crate::particles::Particles;
use crate::tree::{box_gap2, wrap, Tree};
use bumpalo::collections::Vec as BVec;
use bumpalo::Bump;
use lodestar_kernels::{Lane, Simd};

/// Position given to padding lanes: every kernel of a real particle is zero there.
const FAR: f64 = 1e30;

/// Which pairs a loop needs.
#[derive(Clone, Copy, Debug)]
pub enum Search {
    /// every b within `radius` of some particle of the group (gather loops: 2h_a)
    Radius(f64),
    /// every b with r_ab < 2 max(h_a, h_b) for some a of the group (force loops)
    Mutual,
}

pub struct Candidates<'b> {
    /// particle indices of the candidates (padding excluded)
    pub idx: BVec<'b, usize>,
    /// positions relative to the group centre (nearest image), padded
    pub pos: [BVec<'b, f64>; 3],
    /// the group's centre
    pub centre: [f64; 3],
}

impl<'b> Candidates<'b> {
    /// Real candidates (without padding).
    pub fn len(&self) -> usize {
        self.idx.len()
    }

    pub fn is_empty(&self) -> bool {
        self.idx.is_empty()
    }

    /// Padded length, a whole number of SIMD batches.
    pub fn padded_len(&self) -> usize {
        self.pos[0].len()
    }

    /// Gathers one per-particle field into the cache, padding with `pad`.
    pub fn field(&self, bump: &'b Bump, src: &[f64], pad: f64) -> BVec<'b, f64> {
        let mut out = BVec::with_capacity_in(self.padded_len(), bump);
        out.extend(self.idx.iter().map(|&j| src[j]));
        out.resize(self.padded_len(), pad);
        out
    }

    /// Position of particle `i` relative to the group centre (nearest image).
    pub fn relative(&self, parts: &Particles, domain: &Domain, i: usize) -> [f64; 3] {
        let size = domain.size();
        std::array::from_fn(|d| wrap(parts.pos[d][i] - self.centre[d], size[d], domain.periodic))
    }
}

/// Walks the tree once for the group held by leaf node `group`.
pub fn gather<'b>(
    bump: &'b Bump,
    tree: &Tree,
    parts: &Particles,
    domain: &Domain,
    group: usize,
    search: Search,
) -> Candidates<'b> {
    let g = &tree.nodes[group];
    let (gc, gh) = (g.centre(), g.half());
    let size = domain.size();
    let reach = |hmax: f64| match search {
        Search::Radius(r) => r,
        Search::Mutual => 2.0 * g.hmax.max(hmax),
    };
    let padded_of = |n: usize| n.div_ceil(Simd::WIDTH) * Simd::WIDTH;
    let mut idx = BVec::new_in(bump);
    let mut pos: [BVec<'b, f64>; 3] = std::array::from_fn(|_| BVec::new_in(bump));
    let mut node = 0;
    while node < tree.nodes.len() {
        let n = &tree.nodes[node];
        let r = reach(n.hmax);
        let nc = n.centre();
        if box_gap2(gc, gh, nc, n.half(), domain) >= r * r {
            node = n.next;
            continue;
        }
        if !n.leaf {
            node += 1;
            continue;
        }
        // one periodic image for the whole leaf: leaves are small against the box
        let shift: [f64; 3] =
            std::array::from_fn(|d| wrap(nc[d] - gc[d], size[d], domain.periodic) - (nc[d] - gc[d]));
        for j in n.start..n.end {
            let rel: [f64; 3] = std::array::from_fn(|d| parts.pos[d][j] + shift[d] - gc[d]);
            let mut gap2 = 0.0;
            for d in 0..3 {
                let sep = rel[d].abs() - gh[d];
                if sep > 0.0 {
                    gap2 += sep * sep;
                }
            }
            let rj = reach(parts.h[j]);
            if gap2 < rj * rj {
                idx.push(j);
                for d in 0..3 {
                    pos[d].push(rel[d]);
                }
            }
        }
        node = n.next;
    }
    let padded = padded_of(idx.len());
    for p in &mut pos {
        p.resize(padded, FAR);
    }
    Candidates {
        idx,
        pos,
        centre: gc,
    }
}
