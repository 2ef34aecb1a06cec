//! The tree's candidate lists hold every pair the loops need (tests.md: brute force, exact).

mod common;
use bumpalo::Bump;
use common::*;
use lodestar::neighbours::{find, gather, Candidates, Reach, Reached, Search, SearchBox};
use lodestar::params::Domain;
use lodestar::particles::{Active, Particles};
use lodestar::simulation::Simulation;
use lodestar::tree::wrap;
use lodestar_kernels::Simd;

fn sep2(p: &Particles, d: &Domain, i: usize, j: usize) -> f64 {
    let size = d.size();
    (0..3)
        .map(|k| wrap(p.pos[k][i] - p.pos[k][j], size[k], d.periodic).powi(2))
        .sum()
}

/// Particle a's neighbours under the mutual rule in a group's cache, in cache order.
fn mutual_neighbours(
    cands: &Candidates,
    periods: &[Option<(f64, f64)>; 3],
    reached: &mut Reached,
    p: &Particles,
    d: &Domain,
    a: usize,
) -> Vec<usize> {
    let xa = cands.relative(p, d, a);
    cands.reach::<Simd>(xa, p.h[a], Reach::Mutual, periods, reached);
    reached.indices(cands).collect()
}

/// Every b with r_ab < 2 max(h_a, h_b) (Mutual) or < 2h_a (Radius) is a candidate of a's
/// group, and each particle's compacted list (`Candidates::reach`, SIMD and scalar) holds
/// exactly its neighbours (pairs within 1e-9 of the boundary are not judged).
fn check_against_brute_force(sim: &mut Simulation) {
    sim.reorder();
    sim.evaluate().unwrap();
    sim.reorder();
    let p = &sim.parts;
    let d = sim.params.domain;
    let tree = sim.tree().clone();
    let bump = Bump::new();
    let (mut checked, mut fewer) = (0usize, 0usize);
    for (k, &g) in tree.groups.iter().enumerate() {
        if k % 3 != 0 {
            continue;
        }
        let node = tree.nodes[g];
        let mutual = gather(&bump, &tree, p, &d, g, Search::Mutual { margin: 1.0 });
        let hmax = (node.start..node.end).map(|i| p.h[i]).fold(0.0, f64::max);
        let radial = gather(&bump, &tree, p, &d, g, Search::Radius(2.0 * hmax));
        let mut m: Vec<usize> = mutual.indices().collect();
        let mut r: Vec<usize> = radial.indices().collect();
        m.sort_unstable();
        r.sort_unstable();
        let periods = mutual.periods(&d, node.half(), 2.0 * node.hmax.max(mutual.hmax()));
        let mut reached = Reached::new_in(&bump, &mutual);
        let mut compacted = |a: usize, rule: Reach, simd: bool| {
            let xa = mutual.relative(p, &d, a);
            if simd {
                mutual.reach::<Simd>(xa, p.h[a], rule, &periods, &mut reached);
            } else {
                mutual.reach::<f64>(xa, p.h[a], rule, &periods, &mut reached);
            }
            let mut list: Vec<usize> = reached.indices(&mutual).collect();
            list.sort_unstable();
            list
        };
        // with the first members (along the Morton curve) and every seventh active, the
        // walk around those alone gives each of them the same neighbours in the same order
        // (so the same sums), from fewer candidates
        let flags: Vec<bool> = (0..p.len())
            .map(|i| {
                (node.start..node.start + 24).contains(&i)
                    || (node.start..node.end).contains(&i) && i % 7 == 0 && k % 2 == 1
            })
            .collect();
        let target = SearchBox::active(&tree, p, g, Active::Only(&flags));
        let list = find(&tree, p, &d, target, Search::Mutual { margin: 1.0 });
        let part = Candidates::build(&bump, &list, &tree, p, &d, g);
        let part_periods = part.periods(&d, node.half(), 2.0 * node.hmax.max(part.hmax()));
        let mut part_reached = Reached::new_in(&bump, &part);
        let mut full_reached = Reached::new_in(&bump, &mutual);
        for a in (node.start..node.end).filter(|&a| flags[a]) {
            let full = mutual_neighbours(&mutual, &periods, &mut full_reached, p, &d, a);
            let only = mutual_neighbours(&part, &part_periods, &mut part_reached, p, &d, a);
            assert_eq!(only, full, "neighbours of {a} from the active box");
        }
        assert!(list.idx.len() <= m.len());
        fewer += usize::from(list.idx.len() < m.len());
        for a in node.start..node.end {
            let lists = [
                (compacted(a, Reach::Mutual, true), true),
                (compacted(a, Reach::Mutual, false), true),
                (compacted(a, Reach::Own(1.0), true), false),
                (compacted(a, Reach::Own(1.0), false), false),
            ];
            for b in 0..p.len() {
                let s2 = sep2(p, &d, a, b);
                if s2 < (2.0 * p.h[a].max(p.h[b])).powi(2) {
                    assert!(m.binary_search(&b).is_ok(), "mutual pair ({a},{b}) missing");
                    checked += 1;
                }
                if s2 < (2.0 * p.h[a]).powi(2) {
                    assert!(r.binary_search(&b).is_ok(), "gather pair ({a},{b}) missing");
                }
                for (list, mutual) in &lists {
                    let reach = 2.0 * if *mutual { p.h[a].max(p.h[b]) } else { p.h[a] };
                    if (s2 / (reach * reach) - 1.0).abs() < 1e-9 {
                        continue;
                    }
                    assert_eq!(
                        list.binary_search(&b).is_ok(),
                        s2 < reach * reach,
                        "compacted list of {a} (mutual {mutual}) wrong about {b}"
                    );
                }
            }
        }
    }
    assert!(checked > 1000);
    assert!(fewer > 0, "no partly active group had fewer candidates");
}

#[test]
fn periodic_uniform_and_clustered_match_brute_force() {
    let mut sim = lattice_sim(12, 1.0, |_| ([0.0; 3], 1.0), |_| {});
    check_against_brute_force(&mut sim);
    // clustered: squeeze the lattice towards a corner (density contrast ~ 10²)
    let mut sim = lattice_sim(22, 1.0, |_| ([0.0; 3], 1.0), |_| {});
    for k in 0..3 {
        for x in &mut sim.parts.pos[k] {
            let t = *x + 0.5;
            *x = t * (0.25 + 0.75 * t) - 0.5;
        }
    }
    check_against_brute_force(&mut sim);
}

#[test]
fn open_clustered_matches_brute_force() {
    let mut sim = lattice_sim(14, 1.0, |_| ([0.0; 3], 1.0), |p| p.domain.periodic = false);
    for k in 0..3 {
        for x in &mut sim.parts.pos[k] {
            *x = x.signum() * x.abs().powf(2.5);
        }
    }
    check_against_brute_force(&mut sim);
}
