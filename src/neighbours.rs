//! Neighbour candidates of a particle group. One tree walk ([`find`]) gives a candidate
//! list, kept from the density pass for the force pass of the same evaluation; from it
//! [`Candidates::build`] fills a contiguous SoA cache in a bump arena reset per group:
//! positions relative to the group centre, shifted to the nearest periodic image, in chunks
//! (one per source node of at most [`CHUNK_SIZE`] particles) padded to whole SIMD batches
//! with massless far-away dummies. From the cache, [`Candidates::reach`] compacts each
//! particle's own neighbour list ([`Reached`]), over which the pair loops run.

use crate::params::Domain;
use crate::particles::{Active, Particles};
use crate::tree::{box_gap2, wrap, Tree};
use bumpalo::collections::Vec as BVec;
use bumpalo::Bump;
use lodestar_kernels::{min_image, Lane, Simd};

/// Position given to padding lanes: every kernel of a real particle is zero there.
const FAR: f64 = 1e30;
/// Candidates come in chunks, one per tree node of at most this many particles (leaves,
/// or the nodes above them): the granularity of the box tests in [`Candidates::reach`].
/// Measured on the 10⁶ lattice (hydro, 2 threads, medians of 3): 8 (the leaves): 1.03e6
/// updates/s, 16: 1.10e6, 32: 1.14e6, 64: 1.08e6.
pub const CHUNK_SIZE: usize = 32;

/// Which pairs a loop needs.
#[derive(Clone, Copy, Debug)]
pub enum Search {
    /// every b within `radius` of some particle of the group (gather loops: 2h_a)
    Radius(f64),
    /// every b with r_ab < margin · 2 max(h_a, h_b) for some a of the group (force loops;
    /// a margin > 1 lets the density pass's list serve the force pass after h changes)
    Mutual { margin: f64 },
}

/// The candidates of one group, as particle indices in runs of one source node (a chunk) each.
#[derive(Clone, Debug, Default)]
pub struct CandidateList {
    pub idx: Vec<usize>,
    /// end of each chunk's run in `idx`
    pub run_ends: Vec<usize>,
}

/// The box a walk tests candidates against: a group's own box and h_max, or, where only
/// some of its particles need pairs, the bounding box and largest h of those alone. The
/// cache keeps the group's frame either way, so their neighbours, and every sum over
/// them, come out the same; only candidates that none of them reaches drop out.
#[derive(Clone, Copy, Debug)]
pub struct SearchBox {
    pub centre: [f64; 3],
    pub half: [f64; 3],
    pub hmax: f64,
}

impl SearchBox {
    /// The whole group's: node `group`'s box and h_max.
    pub fn group(tree: &Tree, group: usize) -> Self {
        let g = &tree.nodes[group];
        SearchBox {
            centre: g.centre(),
            half: g.half(),
            hmax: g.hmax,
        }
    }

    /// The box and largest h of the `active` particles of node `group` (the whole
    /// group's when all of them are, or none).
    pub fn active(tree: &Tree, parts: &Particles, group: usize, active: Active) -> Self {
        let g = &tree.nodes[group];
        let (mut lo, mut hi, mut hmax) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3], 0.0f64);
        let mut some = 0;
        for i in (g.start..g.end).filter(|&i| active.has(i)) {
            some += 1;
            for d in 0..3 {
                lo[d] = lo[d].min(parts.pos[d][i]);
                hi[d] = hi[d].max(parts.pos[d][i]);
            }
            hmax = hmax.max(parts.h[i]);
        }
        if some == 0 || some == g.end - g.start {
            return Self::group(tree, group);
        }
        SearchBox {
            centre: std::array::from_fn(|d| 0.5 * (lo[d] + hi[d])),
            half: std::array::from_fn(|d| 0.5 * (hi[d] - lo[d])),
            hmax,
        }
    }
}

/// Walks the tree once for the particles in `target`: every particle that may pair with
/// one of them under `search`, tested against the target's box.
pub fn find(
    tree: &Tree,
    parts: &Particles,
    domain: &Domain,
    target: SearchBox,
    search: Search,
) -> CandidateList {
    let (gc, gh) = (target.centre, target.half);
    let size = domain.size();
    let reach = |hmax: f64| match search {
        Search::Radius(r) => r,
        Search::Mutual { margin } => 2.0 * margin * target.hmax.max(hmax),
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
        if !n.leaf && n.end - n.start > CHUNK_SIZE {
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

/// A run of candidates from one source node: its range in the padded cache, a whole number
/// of SIMD batches (its box is in `Candidates::chunk_boxes`).
#[derive(Clone, Copy, Debug)]
pub struct Chunk {
    pub start: usize,
    pub end: usize,
}

/// The bounding box (relative to the group centre) and h_max of some candidates.
#[derive(Clone, Copy)]
struct Bounds {
    lo: [f64; 3],
    hi: [f64; 3],
    hmax: f64,
}

impl Bounds {
    const EMPTY: Bounds = Bounds {
        lo: [f64::INFINITY; 3],
        hi: [f64::NEG_INFINITY; 3],
        hmax: 0.0,
    };

    fn add(&mut self, other: &Bounds) {
        for d in 0..3 {
            self.lo[d] = self.lo[d].min(other.lo[d]);
            self.hi[d] = self.hi[d].max(other.hi[d]);
        }
        self.hmax = self.hmax.max(other.hmax);
    }
}

pub struct Candidates<'b> {
    /// particle index of every cache slot (padding slots repeat the last real index)
    pub idx: BVec<'b, usize>,
    /// positions relative to the group centre (nearest image), padded
    pub pos: [BVec<'b, f64>; 3],
    /// smoothing lengths, for the mutual reach 2 max(h_a, h_b)
    h: BVec<'b, f64>,
    /// masses, zero in the padding slots
    mass: BVec<'b, f64>,
    pub chunks: BVec<'b, Chunk>,
    /// the chunks' boxes, for testing a particle against a SIMD batch of chunks at once
    chunk_boxes: Boxes<'b>,
    /// the boxes around each batch of consecutive chunks (neighbours in tree order), tested
    /// first so that a particle tests only the chunk batches near it
    batch_boxes: Boxes<'b>,
    /// the group's centre
    pub centre: [f64; 3],
}

impl<'b> Candidates<'b> {
    /// Copies one per-particle field into cache order. Padding and sentinel slots repeat a
    /// real particle's value: finite, and multiplied by their zero mass.
    pub fn field(&self, bump: &'b Bump, src: &[f64]) -> &'b [f64] {
        let idx = &self.idx[..];
        bump.alloc_slice_fill_with(idx.len(), |k| src[idx[k]])
    }

    /// Real candidate indices (the slots with mass).
    pub fn indices(&self) -> impl Iterator<Item = usize> + '_ {
        self.idx
            .iter()
            .zip(self.mass.iter())
            .filter(|(_, &m)| m > 0.0)
            .map(|(&j, _)| j)
    }

    /// Slots in the cache: the chunks, padded to whole SIMD batches, and the sentinel.
    pub fn padded_len(&self) -> usize {
        self.pos[0].len()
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
        self.chunk_boxes.hmax.iter().copied().fold(0.0, f64::max)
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
    let list = find(tree, parts, domain, SearchBox::group(tree, group), search);
    Candidates::build(bump, &list, tree, parts, domain, group)
}

/// Every particle that may pair (r < 2 max(h_a, h_b)) with one of the `active` particles
/// of node `group`: the walk of a group that has no list kept from the density pass.
pub fn mutual_candidates(
    tree: &Tree,
    parts: &Particles,
    domain: &Domain,
    group: usize,
    active: Active,
) -> CandidateList {
    let target = SearchBox::active(tree, parts, group, active);
    find(tree, parts, domain, target, Search::Mutual { margin: 1.0 })
}

/// Every active group's candidate list for the force pass's pairs: the density pass's, or
/// a fresh walk where it dropped them; `None` when none is missing (the density pass's
/// serve as they are).
pub fn complete_lists(
    tree: &Tree,
    parts: &Particles,
    domain: &Domain,
    lists: &[Option<CandidateList>],
    active: Active,
) -> Option<Vec<Option<CandidateList>>> {
    use rayon::prelude::*;
    let is_active = |g: usize| active.any(tree.nodes[g].start..tree.nodes[g].end);
    let complete = tree
        .groups
        .iter()
        .zip(lists)
        .all(|(&g, l)| l.is_some() || !is_active(g));
    (!complete).then(|| {
        tree.groups
            .par_iter()
            .zip(lists)
            .map(|(&g, l)| match l {
                Some(l) => Some(l.clone()),
                None if is_active(g) => Some(mutual_candidates(tree, parts, domain, g, active)),
                None => None,
            })
            .collect()
    })
}

/// Runs `f` on every group of the tree that holds an active particle, in parallel (in
/// `tree.groups` order; `None` for the others), each with its candidate cache built from its
/// list (every active group has one: [`complete_lists`]) in a per-task arena: the loop of
/// the force pass.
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
            let list = list
                .as_ref()
                .expect("complete_lists lists every active group");
            let cands = Candidates::build(bump, list, tree, parts, domain, g);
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
        let padded = list.idx.len() + list.run_ends.len() * (Simd::WIDTH - 1) + 1;
        let mut c = Candidates {
            idx: BVec::with_capacity_in(padded, bump),
            pos: std::array::from_fn(|_| BVec::with_capacity_in(padded, bump)),
            h: BVec::with_capacity_in(padded, bump),
            mass: BVec::with_capacity_in(padded, bump),
            chunks: BVec::with_capacity_in(list.run_ends.len(), bump),
            chunk_boxes: Boxes::new_in(bump, list.run_ends.len()),
            batch_boxes: Boxes::new_in(bump, list.run_ends.len().div_ceil(Simd::WIDTH)),
            centre: gc,
        };
        let mut run_start = 0;
        // the box around the current batch of consecutive chunks
        let mut batch = Bounds::EMPTY;
        for &run_end in &list.run_ends {
            let start = c.idx.len();
            let mut chunk = Bounds::EMPTY;
            for &j in &list.idx[run_start..run_end] {
                c.idx.push(j);
                c.h.push(parts.h[j]);
                c.mass.push(parts.mass[j]);
                for d in 0..3 {
                    let rel = wrap(parts.pos[d][j] - gc[d], size[d], domain.periodic);
                    c.pos[d].push(rel);
                    chunk.lo[d] = chunk.lo[d].min(rel);
                    chunk.hi[d] = chunk.hi[d].max(rel);
                }
                chunk.hmax = chunk.hmax.max(parts.h[j]);
            }
            let last = list.idx[run_end - 1];
            while !(c.idx.len() - start).is_multiple_of(Simd::WIDTH) {
                c.idx.push(last);
                c.h.push(0.0);
                c.mass.push(0.0);
                for d in 0..3 {
                    c.pos[d].push(FAR);
                }
            }
            c.chunks.push(Chunk {
                start,
                end: c.idx.len(),
            });
            c.chunk_boxes.push(&chunk);
            batch.add(&chunk);
            if c.chunks.len().is_multiple_of(Simd::WIDTH) || c.chunks.len() == list.run_ends.len() {
                c.batch_boxes.push(&batch);
                batch = Bounds::EMPTY;
            }
            run_start = run_end;
        }
        // the sentinel slot that pads a particle's compacted list (`Reached`)
        c.idx.push(list.idx.last().copied().unwrap_or(0));
        c.h.push(0.0);
        c.mass.push(0.0);
        for d in 0..3 {
            c.pos[d].push(FAR);
        }
        c.chunk_boxes.pad();
        c.batch_boxes.pad();
        c
    }

    /// Writes to the front of `out` the index of every chunk that a particle at `x`
    /// (relative to the group centre) with smoothing length `h` can reach, in order, and
    /// returns how many: within 2h, or within 2 max(h, h_chunk) when `mutual`. Boxes are
    /// tested a SIMD batch at a time, first the boxes around each batch of chunks, then the
    /// chunks of the batches reached, through the periodic boundary along `periods`; the
    /// lists are compacted without branches, so a reach costs no mispredicted jumps but the
    /// loops' ends. `out` and `scratch` need room for every chunk plus one SIMD batch.
    fn reachable_chunks(
        &self,
        x: [f64; 3],
        h: f64,
        mutual: bool,
        periods: &[Option<(f64, f64)>; 3],
        scratch: &mut [u32],
        out: &mut [u32],
    ) -> usize {
        let two_h = Simd::splat(2.0 * h);
        let mut batches = 0;
        for outer in (0..self.batch_boxes.len()).step_by(Simd::WIDTH) {
            let bits = self.batch_boxes.reached(outer, x, two_h, mutual, periods);
            batches += Simd::compact(bits, outer as u32, &mut scratch[batches..]);
        }
        let mut chunks = 0;
        for &batch in &scratch[..batches] {
            let base = batch as usize * Simd::WIDTH;
            let bits = self.chunk_boxes.reached(base, x, two_h, mutual, periods);
            chunks += Simd::compact(bits, base as u32, &mut out[chunks..]);
        }
        chunks
    }
}

/// Axis-aligned boxes as SoA (centre, half-width, h_max of the particles inside), padded to
/// whole SIMD batches with boxes nothing reaches.
struct Boxes<'b> {
    centre: [BVec<'b, f64>; 3],
    half: [BVec<'b, f64>; 3],
    hmax: BVec<'b, f64>,
}

impl<'b> Boxes<'b> {
    fn new_in(bump: &'b Bump, n: usize) -> Self {
        let cap = n.next_multiple_of(Simd::WIDTH);
        Self {
            centre: std::array::from_fn(|_| BVec::with_capacity_in(cap, bump)),
            half: std::array::from_fn(|_| BVec::with_capacity_in(cap, bump)),
            hmax: BVec::with_capacity_in(cap, bump),
        }
    }

    fn len(&self) -> usize {
        self.hmax.len()
    }

    fn push(&mut self, b: &Bounds) {
        for d in 0..3 {
            self.centre[d].push(0.5 * (b.lo[d] + b.hi[d]));
            self.half[d].push(0.5 * (b.hi[d] - b.lo[d]));
        }
        self.hmax.push(b.hmax);
    }

    /// Pads to whole SIMD batches: a negative-infinite half-width puts a box infinitely far
    /// from every point, with or without the periodic wrap.
    fn pad(&mut self) {
        while !self.len().is_multiple_of(Simd::WIDTH) {
            for d in 0..3 {
                self.centre[d].push(0.0);
                self.half[d].push(f64::NEG_INFINITY);
            }
            self.hmax.push(0.0);
        }
    }

    /// One bit per box of the batch at `base` that a particle at `x` reaches: within `two_h`
    /// (2h), or 2 max(h, h_box) when `mutual`.
    #[inline(always)]
    fn reached(
        &self,
        base: usize,
        x: [f64; 3],
        two_h: Simd,
        mutual: bool,
        periods: &[Option<(f64, f64)>; 3],
    ) -> u32 {
        let zero = Simd::splat(0.0);
        let mut gap2 = zero;
        for d in 0..3 {
            let off = Simd::splat(x[d]) - Simd::load(&self.centre[d], base);
            let sep = min_image(off, periods[d]).abs() - Simd::load(&self.half[d], base);
            let sep = sep.max(zero);
            gap2 += sep * sep;
        }
        let reach = if mutual {
            two_h.max(Simd::splat(2.0) * Simd::load(&self.hmax, base))
        } else {
            two_h
        };
        Simd::bitmask(gap2.lt(reach * reach))
    }
}

/// Which candidates a particle a keeps in [`Candidates::reach`].
#[derive(Clone, Copy, Debug)]
pub enum Reach {
    /// r_ab < 2h_a times the factor (gather loops; a factor > 1 lets the list serve an
    /// h–ρ iteration while h grows by less than it)
    Own(f64),
    /// r_ab < 2 max(h_a, h_b) (force loops)
    Mutual,
}

/// The candidates one particle reaches, compacted out of a group's cache so that its pair
/// loops evaluate its neighbours only instead of whole chunks (on the uniform lattice about
/// a third of the chunk lanes a particle reaches are neighbours): their cache slots, padded to
/// whole SIMD batches with the cache's massless sentinel slot. The loops gather each field
/// of b by slot ([`Candidates::separations`], [`Reached::gather`]). One per group, refilled
/// for each particle, its storage sized once for the whole cache.
pub struct Reached<'b> {
    slot: BVec<'b, u32>,
    /// scratch lists of the batches of chunks and the chunks reached
    batches: BVec<'b, u32>,
    chunks: BVec<'b, u32>,
    /// real lanes (without padding)
    count: usize,
}

impl<'b> Reached<'b> {
    /// Storage for any particle of the group whose cache is `cands`.
    pub fn new_in(bump: &'b Bump, cands: &Candidates) -> Self {
        let zeros = |n: usize| {
            let mut v = BVec::with_capacity_in(n + 2 * Simd::WIDTH, bump);
            v.resize(n + 2 * Simd::WIDTH, 0);
            v
        };
        Self {
            slot: zeros(cands.padded_len()),
            batches: zeros(cands.batch_boxes.len()),
            chunks: zeros(cands.chunk_boxes.len()),
            count: 0,
        }
    }

    /// Padded length, a whole number of SIMD batches of `L`.
    pub fn padded_len<L: Lane>(&self) -> usize {
        self.count.next_multiple_of(L::WIDTH)
    }

    /// The real neighbours' particle indices.
    pub fn indices<'a>(&'a self, cands: &'a Candidates) -> impl Iterator<Item = usize> + 'a {
        self.slot[..self.count]
            .iter()
            .map(|&k| cands.idx[k as usize])
    }

    /// A field of the group's cache (or any slice in cache order) for the batch at lane `c`.
    #[inline(always)]
    pub fn gather<L: Lane>(&self, cache_field: &[f64], c: usize) -> L {
        L::gather(cache_field, &self.slot[c..])
    }
}

impl Candidates<'_> {
    /// Fills `out` with the candidates that a particle at `x` (relative to the group
    /// centre) with smoothing length `h` reaches under `rule`, in cache order; the test is
    /// made a SIMD batch at a time, through the periodic boundary along `periods`.
    pub fn reach<L: Lane>(
        &self,
        x: [f64; 3],
        h: f64,
        rule: Reach,
        periods: &[Option<(f64, f64)>; 3],
        out: &mut Reached,
    ) {
        let (h_search, mutual) = match rule {
            Reach::Own(factor) => (h * factor, false),
            Reach::Mutual => (h, true),
        };
        let xa = x.map(L::splat);
        let (zero, two) = (L::splat(0.0), L::splat(2.0));
        let two_h = L::splat(2.0 * h_search);
        let n_chunks = self.reachable_chunks(
            x,
            h_search,
            mutual,
            periods,
            &mut out.batches,
            &mut out.chunks,
        );
        let mut count = 0;
        for &k in &out.chunks[..n_chunks] {
            let chunk = &self.chunks[k as usize];
            for c in (chunk.start..chunk.end).step_by(L::WIDTH) {
                let d: [L; 3] = std::array::from_fn(|k| {
                    min_image(xa[k] - L::load(&self.pos[k], c), periods[k])
                });
                let r2 = d[0].mul_add(d[0], d[1].mul_add(d[1], d[2] * d[2]));
                let reach = if mutual {
                    two_h.max(two * L::load(&self.h, c))
                } else {
                    two_h
                };
                // padding slots (zero mass) may wrap to any position: never kept
                let keep = L::and(r2.lt(reach * reach), L::load(&self.mass, c).gt(zero));
                count += L::compact(L::bitmask(keep), c as u32, &mut out.slot[count..]);
            }
        }
        out.count = count;
        let sentinel = self.sentinel() as u32;
        out.slot[count..count.next_multiple_of(L::WIDTH)].fill(sentinel);
    }

    /// The massless slot after the last chunk, at [`FAR`].
    fn sentinel(&self) -> usize {
        self.idx.len() - 1
    }

    /// Separations r_a − r_b (nearest image) and masses m_b of the batch at lane `c` of a
    /// particle's [`Reached`] list; `xa` is its position relative to the group centre.
    #[inline(always)]
    pub fn separations<L: Lane>(
        &self,
        xa: [L; 3],
        reached: &Reached,
        c: usize,
        periods: &[Option<(f64, f64)>; 3],
    ) -> ([L; 3], L) {
        (
            std::array::from_fn(|k| min_image(xa[k] - reached.gather(&self.pos[k], c), periods[k])),
            reached.gather(&self.mass, c),
        )
    }
}
