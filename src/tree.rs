//! A binary radix tree over the Morton order: every node owns a contiguous index range of the sorted
//! particles. Nodes are stored in depth-first order with a skip pointer (`next`), so walks
//! need no stack. Leaves are the particle groups of the pair loops. Boxes are tight around
//! the particles and are refreshed (with h_max) after particles move, without a rebuild.

use crate::params::Domain;
use crate::particles::{Active, Particles};
use lodestar_kernels::gravity::{add_point_moments, Moments};
use lodestar_kernels::{Lane, Simd};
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
    /// indices of the leaf nodes, in particle order (and so in node order)
    pub leaves: Vec<usize>,
    /// the groups of the pair loops: the largest nodes of at most GROUP_SIZE particles, in
    /// particle order (they partition the particles)
    pub groups: Vec<usize>,
    /// every node's multipoles, as the last [`Tree::refresh_moments`] left them (kept
    /// between calls, so that a block step's tick does not allocate them anew)
    moments: Vec<Moments>,
}

impl Tree {
    /// Builds the topology from sorted Morton keys, then fits boxes to `parts`.
    pub fn build(keys: &[u64], parts: &Particles) -> Tree {
        let mut tree = Tree {
            nodes: Vec::new(),
            leaves: Vec::new(),
            groups: Vec::new(),
            moments: Vec::new(),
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
        self.refit(parts, true, Active::All);
    }

    /// Refits h_max to the current smoothing lengths after a density pass that set h for
    /// the `changed` particles alone, the particles not having moved since the last
    /// refresh: the groups without one keep theirs (a maximum, so the same bits).
    pub fn refresh_h(&mut self, parts: &Particles, changed: Active) {
        self.refit(parts, false, changed);
    }

    /// Each group's subtree as its node range g..next: in order and disjoint.
    fn group_spans(&self) -> Vec<(usize, usize)> {
        self.groups
            .iter()
            .map(|&g| (g, self.nodes[g].next))
            .collect()
    }

    /// Boxes (if `moved`) and h_max bottom-up: each group's subtree that holds a `changed`
    /// particle in parallel, then the nodes above the groups.
    fn refit(&mut self, parts: &Particles, moved: bool, changed: Active) {
        let spans = self.group_spans();
        subtrees(&spans, &mut self.nodes)
            .into_par_iter()
            .for_each(|(g, local)| {
                if !changed.any(local[0].start..local[0].end) {
                    return;
                }
                for i in (g..g + local.len()).rev() {
                    fit(local, g, i, parts, moved);
                }
            });
        for i in above_groups(&spans, self.nodes.len()) {
            fit(&mut self.nodes, 0, i, parts, moved);
        }
    }
}

/// Cuts `all`, one entry per node, into the subtrees of `spans` (from
/// [`Tree::group_spans`]), each with the index of its first node: one slice per task, written
/// in place.
fn subtrees<'a, T>(spans: &[(usize, usize)], all: &'a mut [T]) -> Vec<(usize, &'a mut [T])> {
    let mut out = Vec::with_capacity(spans.len());
    let mut rest = all;
    let mut offset = 0;
    for &(g, next) in spans {
        let (_, tail) = rest.split_at_mut(g - offset);
        let (subtree, tail) = tail.split_at_mut(next - g);
        out.push((g, subtree));
        rest = tail;
        offset = next;
    }
    out
}

/// The nodes outside every subtree of `spans` (from [`Tree::group_spans`]), last first so
/// that children come before their parents: the nodes above the groups, those of more than
/// GROUP_SIZE particles, found from the spans without visiting the nodes inside them.
fn above_groups(spans: &[(usize, usize)], n_nodes: usize) -> Vec<usize> {
    let mut out = Vec::new();
    let mut end = n_nodes;
    for &(g, next) in spans.iter().rev() {
        out.extend((next..end).rev());
        end = g;
    }
    out.extend((0..end).rev());
    out
}

/// Fits node i's box (if `moved`) and h_max, a leaf to its particles, an inner node to its
/// children (already fitted); `nodes` holds the nodes from index `offset` on.
fn fit(nodes: &mut [Node], offset: usize, i: usize, parts: &Particles, moved: bool) {
    let n = nodes[i - offset];
    let (mut lo, mut hi) = (n.lo, n.hi);
    let mut hmax = 0.0f64;
    if n.leaf {
        if moved {
            lo = [f64::INFINITY; 3];
            hi = [f64::NEG_INFINITY; 3];
            for j in n.start..n.end {
                for d in 0..3 {
                    lo[d] = lo[d].min(parts.pos[d][j]);
                    hi[d] = hi[d].max(parts.pos[d][j]);
                }
            }
        }
        for j in n.start..n.end {
            hmax = hmax.max(parts.h[j]);
        }
    } else {
        lo = [f64::INFINITY; 3];
        hi = [f64::NEG_INFINITY; 3];
        let mut c = i + 1;
        while c < n.next {
            let child = &nodes[c - offset];
            for d in 0..3 {
                lo[d] = lo[d].min(child.lo[d]);
                hi[d] = hi[d].max(child.hi[d]);
            }
            hmax = hmax.max(child.hmax);
            c = child.next;
        }
    }
    let n = &mut nodes[i - offset];
    n.lo = lo;
    n.hi = hi;
    n.hmax = hmax;
}

fn norm<L: Lane>(x: [L; 3]) -> L {
    (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
}

impl Tree {
    /// Sets the multipoles of every node at the particles' current positions: exact sums over the
    /// leaves, then the parallel-axis theorem bottom-up. The size is the smaller of the
    /// children's bound and the distance to the farthest corner of the box. The groups'
    /// subtrees are independent and done in parallel, then the nodes above them.
    pub fn refresh_moments(&mut self, parts: &Particles) {
        let mut out = std::mem::take(&mut self.moments);
        // every entry is written below
        out.resize(self.nodes.len(), Moments::default());
        let spans = self.group_spans();
        subtrees(&spans, &mut out)
            .into_par_iter()
            .for_each(|(g, local)| {
                let next = self.nodes[g].next;
                // the subtree's leaves: a run of `leaves`, which is in node order
                let leaves = &self.leaves[self.leaves.partition_point(|&l| l < g)
                    ..self.leaves.partition_point(|&l| l < next)];
                for batch in leaves.chunks(Simd::WIDTH) {
                    self.leaf_moments::<Simd>(batch, parts, |l, m| local[l - g] = m);
                }
                for i in (g..next).rev() {
                    if !self.nodes[i].leaf {
                        local[i - g] = self.node_moments(i, local, g);
                    }
                }
            });
        for i in above_groups(&spans, self.nodes.len()) {
            out[i] = self.node_moments(i, &out, 0);
        }
        self.moments = out;
    }

    /// Every node's multipoles as of the last [`Tree::refresh_moments`].
    pub fn moments(&self) -> &[Moments] {
        &self.moments
    }

    /// The multipoles of the leaves `batch` (at most `L::WIDTH` of them), one leaf a lane,
    /// handed to `put` with each leaf's index: every lane sums its own leaf's particles in
    /// order, the centre of mass first, so that each leaf gets the same bits whatever the
    /// width (a lane whose leaf has run out keeps its sums).
    fn leaf_moments<L: Lane>(
        &self,
        batch: &[usize],
        parts: &Particles,
        mut put: impl FnMut(usize, Moments),
    ) {
        const MAX: usize = 8;
        assert!(L::WIDTH <= MAX && batch.len() <= L::WIDTH);
        let mut start = [0u32; MAX];
        let mut len = [0.0f64; MAX];
        for (k, &l) in batch.iter().enumerate() {
            let n = &self.nodes[l];
            start[k] = u32::try_from(n.start).expect("particle indices fit in u32");
            len[k] = (n.end - n.start) as f64;
        }
        for k in batch.len()..MAX {
            start[k] = start[0];
        }
        let longest = batch
            .iter()
            .map(|&l| self.nodes[l].end - self.nodes[l].start)
            .max()
            .unwrap_or(0);
        let lens = L::load(&len, 0);
        // the particles of the j-th place in each leaf, and the lanes that have one
        let place = |j: usize| -> ([u32; MAX], L::Mask) {
            let idx =
                std::array::from_fn(|k| start[k] + if (j as f64) < len[k] { j as u32 } else { 0 });
            (idx, L::splat(j as f64).lt(lens))
        };
        let zero = L::splat(0.0);
        let (mut mass, mut com) = (zero, [zero; 3]);
        for j in 0..longest {
            let (idx, live) = place(j);
            let m = L::gather(&parts.mass, &idx);
            mass = L::select(live, mass + m, mass);
            for (d, c) in com.iter_mut().enumerate() {
                *c = L::select(live, *c + m * L::gather(&parts.pos[d], &idx), *c);
            }
        }
        let com = com.map(|c| c / mass);
        let (mut second, mut third, mut size) = ([zero; 6], [zero; 10], zero);
        for j in 0..longest {
            let (idx, live) = place(j);
            let m = L::gather(&parts.mass, &idx);
            let x: [L; 3] = std::array::from_fn(|d| L::gather(&parts.pos[d], &idx) - com[d]);
            let (mut with_second, mut with_third) = (second, third);
            add_point_moments(&mut with_second, &mut with_third, m, x);
            for (s, w) in second.iter_mut().zip(with_second) {
                *s = L::select(live, w, *s);
            }
            for (t, w) in third.iter_mut().zip(with_third) {
                *t = L::select(live, w, *t);
            }
            size = L::select(live, size.max(norm(x)), size);
        }
        let unpack = |v: L| {
            let mut out = [0.0; MAX];
            v.store(&mut out);
            out
        };
        let (mass, com, size) = (unpack(mass), com.map(unpack), unpack(size));
        let (second, third) = (second.map(unpack), third.map(unpack));
        for (k, &l) in batch.iter().enumerate() {
            put(
                l,
                Moments {
                    mass: mass[k],
                    com: com.map(|c| c[k]),
                    second: second.map(|s| s[k]),
                    third: third.map(|t| t[k]),
                    size: size[k],
                },
            );
        }
    }

    /// The multipoles of the inner node i from its children's, read from
    /// `done[child − offset]`.
    fn node_moments(&self, i: usize, done: &[Moments], offset: usize) -> Moments {
        let node = &self.nodes[i];
        let mut m = Moments::default();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::morton;

    /// A clustered, irregular cloud: leaves of every size from 1 to 8.
    fn cloud(n: usize) -> Particles {
        let mut p = Particles::with_capacity(n).unwrap();
        let mut seed = 12345u64;
        let mut rand = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for i in 0..n {
            let r = rand().powi(3);
            let x = [r * (rand() - 0.5), r * (rand() - 0.5), r * (rand() - 0.5)];
            p.push(i as u64, 0.5 + rand(), x, [0.0; 3], 1.0, 0.1);
        }
        p
    }

    fn tree_of(p: &mut Particles) -> Tree {
        let (keys, order) = morton::sort_order(&p.pos, &p.id, [-0.5; 3], [1.0; 3]);
        p.permute(&order);
        Tree::build(&keys, p)
    }

    /// The nodes above the groups, found from the spans, are those of more than GROUP_SIZE
    /// particles, last first.
    #[test]
    fn above_groups_are_the_nodes_of_more_than_a_group() {
        for n in [1, GROUP_SIZE, 3000] {
            let mut p = cloud(n);
            let tree = tree_of(&mut p);
            let by_size: Vec<usize> = (0..tree.nodes.len())
                .rev()
                .filter(|&i| tree.nodes[i].end - tree.nodes[i].start > GROUP_SIZE)
                .collect();
            assert_eq!(
                above_groups(&tree.group_spans(), tree.nodes.len()),
                by_size,
                "n = {n}"
            );
        }
    }

    #[test]
    fn leaf_moments_are_the_same_bits_in_simd_batches_as_one_by_one() {
        let mut p = cloud(3000);
        let tree = tree_of(&mut p);
        let sizes: std::collections::BTreeSet<usize> = tree
            .leaves
            .iter()
            .map(|&l| tree.nodes[l].end - tree.nodes[l].start)
            .collect();
        assert!(sizes.len() >= 6, "leaf sizes {sizes:?}");
        let mut scalar = vec![Moments::default(); tree.nodes.len()];
        for &l in &tree.leaves {
            tree.leaf_moments::<f64>(&[l], &p, |i, m| scalar[i] = m);
        }
        let mut batched = vec![Moments::default(); tree.nodes.len()];
        for batch in tree.leaves.chunks(Simd::WIDTH) {
            tree.leaf_moments::<Simd>(batch, &p, |i, m| batched[i] = m);
        }
        let bits = |m: &Moments| -> Vec<u64> {
            [m.mass, m.size]
                .iter()
                .chain(&m.com)
                .chain(&m.second)
                .chain(&m.third)
                .map(|x| x.to_bits())
                .collect()
        };
        for &l in &tree.leaves {
            assert_eq!(bits(&scalar[l]), bits(&batched[l]), "leaf {l}");
        }
        // and the sums are the moments: the third about the centre of mass, directly
        for &l in tree.leaves.iter().step_by(37) {
            let (n, m) = (&tree.nodes[l], &scalar[l]);
            let mut third = [0.0; 10];
            for j in n.start..n.end {
                let x: [f64; 3] = std::array::from_fn(|d| p.pos[d][j] - m.com[d]);
                for (t, &(a, b, c)) in third.iter_mut().zip(&lodestar_kernels::gravity::TRIPLES) {
                    *t += p.mass[j] * x[a] * x[b] * x[c];
                }
            }
            for (t, r) in m.third.iter().zip(third) {
                assert!((t - r).abs() <= 1e-15 * (1.0 + r.abs()), "{t} vs {r}");
            }
        }
    }
}
