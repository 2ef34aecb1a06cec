//! A binary radix tree over the Morton order: every node owns a contiguous index range of the sorted
//! particles. Nodes are stored in depth-first order with a skip pointer (`next`), so walks
//! need no stack. Leaves are the particle groups of the pair loops. Boxes are tight around
//! the particles and are refreshed (with h_max) after particles move, without a rebuild.

use crate::params::Domain;
use crate::particles::Particles;
use lodestar_kernels::gravity::Moments;
use rayon::prelude::*;

/// Largest number of particles in a leaf: the granularity of the candidate chunks.
pub const LEAF_SIZE: usize = 8;
/// Largest number of particles in a group of the pair loops (one candidate gather each).
pub const GROUP_SIZE: usize = 256;

#[derive(Clone, Copy, Debug)]
pub struct Node {
    pub start: usize,
    pub end: usize,
    /// index of the next node outside this subtree (nodes.len() at the end)
    pub next: usize,
    pub leaf: bool,
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    pub hmax: f64,
}

impl Node {
    pub fn centre(&self) -> [f64; 3] {
        [
            0.5 * (self.lo[0] + self.hi[0]),
            0.5 * (self.lo[1] + self.hi[1]),
            0.5 * (self.lo[2] + self.hi[2]),
        ]
    }

    pub fn half(&self) -> [f64; 3] {
        [
            0.5 * (self.hi[0] - self.lo[0]),
            0.5 * (self.hi[1] - self.lo[1]),
            0.5 * (self.hi[2] - self.lo[2]),
        ]
    }
}

#[derive(Clone, Debug)]
pub struct Tree {
    pub nodes: Vec<Node>,
    /// indices of the leaf nodes, in particle order
    pub leaves: Vec<usize>,
    /// the groups of the pair loops: the largest nodes of at most GROUP_SIZE particles, in
    /// particle order (they partition the particles)
    pub groups: Vec<usize>,
}

impl Tree {
    /// Builds the topology from sorted Morton keys, then fits boxes to `parts`.
    pub fn build(keys: &[u64], parts: &Particles) -> Tree {
        let mut tree = Tree {
            nodes: Vec::new(),
            leaves: Vec::new(),
            groups: Vec::new(),
        };
        if !keys.is_empty() {
            tree.split(keys, 0, keys.len(), false);
        }
        tree.refresh(parts);
        tree
    }

    /// Binary radix split: a node's range is cut where the highest differing key bit
    /// flips, so every node is a compact piece of the Z-curve.
    fn split(&mut self, keys: &[u64], start: usize, end: usize, in_group: bool) {
        let me = self.nodes.len();
        let leaf = end - start <= LEAF_SIZE;
        if end - start <= GROUP_SIZE && !in_group {
            self.groups.push(me);
        }
        let in_group = in_group || end - start <= GROUP_SIZE;
        self.nodes.push(Node {
            start,
            end,
            next: 0,
            leaf,
            lo: [0.0; 3],
            hi: [0.0; 3],
            hmax: 0.0,
        });
        if leaf {
            self.leaves.push(me);
        } else {
            let diff = keys[start] ^ keys[end - 1];
            let mid = if diff == 0 {
                start + (end - start) / 2
            } else {
                let bit = 63 - diff.leading_zeros();
                start + keys[start..end].partition_point(|&k| (k >> bit) & 1 == 0)
            };
            self.split(keys, start, mid, in_group);
            self.split(keys, mid, end, in_group);
        }
        self.nodes[me].next = self.nodes.len();
    }

    /// Refits every box and h_max to the current positions and smoothing lengths.
    pub fn refresh(&mut self, parts: &Particles) {
        self.refit(parts, true);
    }

    /// Refits every h_max to the current smoothing lengths, the particles not having moved
    /// since the last refresh (after a density pass).
    pub fn refresh_h(&mut self, parts: &Particles) {
        self.refit(parts, false);
    }

    fn refit(&mut self, parts: &Particles, moved: bool) {
        let fitted: Vec<([f64; 3], [f64; 3], f64)> = self
            .leaves
            .par_iter()
            .map(|&l| {
                let n = &self.nodes[l];
                let (mut lo, mut hi) = (n.lo, n.hi);
                let mut hmax = 0.0f64;
                if moved {
                    lo = [f64::INFINITY; 3];
                    hi = [f64::NEG_INFINITY; 3];
                    for i in n.start..n.end {
                        for d in 0..3 {
                            lo[d] = lo[d].min(parts.pos[d][i]);
                            hi[d] = hi[d].max(parts.pos[d][i]);
                        }
                    }
                }
                for i in n.start..n.end {
                    hmax = hmax.max(parts.h[i]);
                }
                (lo, hi, hmax)
            })
            .collect();
        for (&l, (lo, hi, hmax)) in self.leaves.iter().zip(fitted) {
            let n = &mut self.nodes[l];
            n.lo = lo;
            n.hi = hi;
            n.hmax = hmax;
        }
        // children follow their parent in depth-first order: merge bottom-up
        for i in (0..self.nodes.len()).rev() {
            if self.nodes[i].leaf {
                continue;
            }
            let mut lo = [f64::INFINITY; 3];
            let mut hi = [f64::NEG_INFINITY; 3];
            let mut hmax = 0.0f64;
            let mut c = i + 1;
            while c < self.nodes[i].next {
                let child = &self.nodes[c];
                for d in 0..3 {
                    lo[d] = lo[d].min(child.lo[d]);
                    hi[d] = hi[d].max(child.hi[d]);
                }
                hmax = hmax.max(child.hmax);
                c = child.next;
            }
            let n = &mut self.nodes[i];
            n.lo = lo;
            n.hi = hi;
            n.hmax = hmax;
        }
    }
}

fn norm(x: [f64; 3]) -> f64 {
    (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
}

impl Tree {
    /// Multipoles of every node at the particles' current positions: exact sums over the
    /// leaves, then the parallel-axis theorem bottom-up. The size is the smaller of the
    /// children's bound and the distance to the farthest corner of the box. The groups'
    /// subtrees are independent and done in parallel, then the nodes above them.
    pub fn moments(&self, parts: &Particles) -> Vec<Moments> {
        let mut out = vec![Moments::default(); self.nodes.len()];
        // each group's subtree is the node range g..next, in order and disjoint: written in
        // place, one slice per task
        let mut subtrees = Vec::with_capacity(self.groups.len());
        let mut rest = &mut out[..];
        let mut offset = 0;
        for &g in &self.groups {
            let (_, tail) = rest.split_at_mut(g - offset);
            let (subtree, tail) = tail.split_at_mut(self.nodes[g].next - g);
            subtrees.push((g, subtree));
            rest = tail;
            offset = self.nodes[g].next;
        }
        subtrees.into_par_iter().for_each(|(g, local)| {
            for i in (g..self.nodes[g].next).rev() {
                local[i - g] = self.node_moments(i, parts, local, g);
            }
        });
        // the nodes above the groups: those of more than GROUP_SIZE particles, as `split`
        // defines the groups
        for i in (0..self.nodes.len()).rev() {
            let n = &self.nodes[i];
            if n.end - n.start > GROUP_SIZE {
                out[i] = self.node_moments(i, parts, &out, 0);
            }
        }
        out
    }

    /// The multipoles of node i, from its particles if it is a leaf, else from its
    /// children's, read from `done[child − offset]`.
    fn node_moments(
        &self,
        i: usize,
        parts: &Particles,
        done: &[Moments],
        offset: usize,
    ) -> Moments {
        let node = &self.nodes[i];
        let mut m = Moments::default();
        if node.leaf {
            for j in node.start..node.end {
                m.mass += parts.mass[j];
                for d in 0..3 {
                    m.com[d] += parts.mass[j] * parts.pos[d][j];
                }
            }
            m.com = m.com.map(|c| c / m.mass);
            for j in node.start..node.end {
                let x = std::array::from_fn(|d| parts.pos[d][j] - m.com[d]);
                m.add_point(parts.mass[j], x);
                m.size = m.size.max(norm(x));
            }
            return m;
        }
        let children = || {
            let mut c = i + 1;
            std::iter::from_fn(move || {
                (c < node.next).then(|| {
                    let me = c;
                    c = self.nodes[c].next;
                    &done[me - offset]
                })
            })
        };
        for child in children() {
            m.mass += child.mass;
            for d in 0..3 {
                m.com[d] += child.mass * child.com[d];
            }
        }
        m.com = m.com.map(|c| c / m.mass);
        for child in children() {
            let delta = std::array::from_fn(|d| child.com[d] - m.com[d]);
            m.add_shifted(child.mass, delta, &child.second, &child.third);
            m.size = m.size.max(norm(delta) + child.size);
        }
        let corner = std::array::from_fn(|d| {
            (node.hi[d] - m.com[d])
                .abs()
                .max((m.com[d] - node.lo[d]).abs())
        });
        m.size = m.size.min(norm(corner));
        m
    }
}

/// Separation a − b along one axis, wrapped to the nearest periodic image.
#[inline]
pub fn wrap(d: f64, size: f64, periodic: bool) -> f64 {
    if periodic {
        // multiply by 1/L rather than divide: the reciprocal is hoisted out of the callers' loops
        d - size * (d * (1.0 / size)).round()
    } else {
        d
    }
}

/// Per-axis (L, 1/L) of the box for [`lodestar_kernels::min_image`] where separations `wrap`,
/// `None` on every axis where they do not.
pub fn periods(domain: &Domain, wraps: bool) -> [Option<(f64, f64)>; 3] {
    let size = domain.size();
    std::array::from_fn(|d| wraps.then(|| (size[d], 1.0 / size[d])))
}

/// Squared gap between two boxes given by centres and half-widths (0 if they overlap).
#[inline]
pub fn box_gap2(ca: [f64; 3], ha: [f64; 3], cb: [f64; 3], hb: [f64; 3], domain: &Domain) -> f64 {
    let size = domain.size();
    let mut g2 = 0.0;
    for d in 0..3 {
        let sep = wrap(cb[d] - ca[d], size[d], domain.periodic).abs() - ha[d] - hb[d];
        if sep > 0.0 {
            g2 += sep * sep;
        }
    }
    g2
}
