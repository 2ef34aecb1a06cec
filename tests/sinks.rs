//! Sink particles: exact accretion bookkeeping (tests.md S1), the creation tests and each of
//! their failure modes (S2), and a sink forming at the analytic time of a collapse (S3).
#![allow(clippy::needless_range_loop)]

mod common;

use lodestar::params::{Domain, SinkParams};
use lodestar::particles::{Active, Particles};
use lodestar::setup::gravity::gravity_params;
use lodestar::setup::{fill_lattice, Lattice};
use lodestar::simulation::Simulation;
use lodestar::sinks::{accrete, creation_candidate, cross, try_create, Refusal};
use lodestar::snapshot::IntegratorState;
use lodestar::validate::gravity::sink_formation;

/// A domain that does not wrap.
fn open_box() -> Domain {
    Domain {
        periodic: false,
        min: [-1.0; 3],
        max: [1.0; 3],
    }
}

fn total_momentum(p: &Particles) -> [f64; 3] {
    let mut m = [0.0; 3];
    for i in 0..p.len() {
        for d in 0..3 {
            m[d] += p.mass[i] * p.vel[d][i];
        }
    }
    for s in 0..p.sinks.len() {
        for d in 0..3 {
            m[d] += p.sinks.mass[s] * p.sinks.vel[d][s];
        }
    }
    m
}

fn total_angular_momentum(p: &Particles) -> [f64; 3] {
    let mut l = p.sinks.angular_momentum();
    for i in 0..p.len() {
        let x = [p.pos[0][i], p.pos[1][i], p.pos[2][i]];
        let v = [p.vel[0][i], p.vel[1][i], p.vel[2][i]];
        let o = cross(x, v);
        for d in 0..3 {
            l[d] += p.mass[i] * o[d];
        }
    }
    l
}

/// S1 (Phantom `test_accretion`): two gas particles inside a sink's accretion radius.
#[test]
fn s1_accretion_of_two_particles_is_exact() {
    let mut p = Particles::default();
    p.push(0, 5.0, [5.0; 3], [40.0, 40.0, -10.0], 0.0, 1.0);
    p.push(1, 5.0, [5.0; 3], [120.0, 120.0, -30.0], 0.0, 1.0);
    for i in 0..2 {
        for d in 0..3 {
            p.acc[d][i] = 20.0;
        }
    }
    p.sinks.push(7, 10.0, [1.0; 3], [-40.0; 3], 20.0, 0.0, 0.0);
    for d in 0..3 {
        p.sinks.acc[d][0] = 40.0;
    }
    let (mom0, ang0) = (total_momentum(&p), total_angular_momentum(&p));
    let events = accrete(&mut p, &open_box(), 0.5);
    assert_eq!(events.len(), 2);
    assert_eq!(p.len(), 0);
    let sk = &p.sinks;
    assert_eq!(sk.mass[0], 20.0);
    assert_eq!(sk.position(0), [3.0; 3]);
    let v = sk.velocity(0);
    let a = [sk.acc[0][0], sk.acc[1][0], sk.acc[2][0]];
    for d in 0..3 {
        let want = [20.0, 20.0, -30.0][d];
        assert!((v[d] - want).abs() <= f64::EPSILON * 30.0, "v = {v:?}");
        assert!((a[d] - 30.0).abs() <= f64::EPSILON * 30.0, "a = {a:?}");
    }
    let (mom1, ang1) = (total_momentum(&p), total_angular_momentum(&p));
    for d in 0..3 {
        assert!((mom1[d] - mom0[d]).abs() <= 2.0 * f64::EPSILON * 1200.0);
        assert!(
            (ang1[d] - ang0[d]).abs() <= 1e-14 * 1e4,
            "{ang0:?} {ang1:?}"
        );
    }
    assert_eq!(events[0].sink_id, 7);
    assert_eq!(events[1].dv, [160.0, 160.0, 10.0]);
}

/// S2: a cold uniform sphere (r = 0.2, M = 1, cubic lattice Δx = 0.05), densities and
/// accelerations evaluated with self-gravity.
fn cold_sphere(r_acc: f64) -> Simulation {
    cold_sphere_in(r_acc, None)
}

/// The cold sphere, or with `periodic` one condensed about the lattice site c = (Δx/2, Δx/2,
/// Δx/2) (x → c + (x − c)(0.8 + |x − c|), so that the particle at c is the single densest) in
/// the periodic box [−0.5, 0.5]³ and moved by `shift` through its boundary.
fn cold_sphere_in(r_acc: f64, periodic: Option<[f64; 3]>) -> Simulation {
    let mut p = Particles::default();
    let dx = 0.05;
    fill_lattice(&mut p, Lattice::Cubic, [-0.2; 3], [0.2; 3], dx, 1.0, |_| {
        ([0.0; 3], 0.0)
    })
    .unwrap();
    let keep: Vec<bool> = (0..p.len())
        .map(|i| (0..3).map(|d| p.pos[d][i].powi(2)).sum::<f64>() < 0.04)
        .collect();
    p.retain(&keep);
    let m = 1.0 / p.len() as f64;
    p.mass.fill(m);
    let mut params = gravity_params(
        "gravity-sphere",
        lodestar::params::EosKind::Isothermal,
        1.0,
        1.0,
    );
    if let Some(shift) = periodic {
        params.domain = Domain {
            periodic: true,
            min: [-0.5; 3],
            max: [0.5; 3],
        };
        let c = 0.5 * dx;
        for i in 0..p.len() {
            let r = (0..3)
                .map(|d| (p.pos[d][i] - c).powi(2))
                .sum::<f64>()
                .sqrt();
            for d in 0..3 {
                let x = c + (p.pos[d][i] - c) * (0.8 + r) + shift[d];
                p.pos[d][i] = (x + 0.5).rem_euclid(1.0) - 0.5;
            }
        }
    }
    params.viscosity.alpha = 0.0;
    params.viscosity.switch = false;
    params.sinks = Some(SinkParams {
        create: true,
        rho_crit: 1.0,
        ..SinkParams::placed(r_acc)
    });
    let mut sim = Simulation::new(p, params, IntegratorState::START);
    sim.evaluate().unwrap();
    sim
}

fn refusal(sim: &Simulation) -> Option<Refusal> {
    let sp = sim.params.sinks.unwrap();
    creation_candidate(&sim.parts, &sim.params, &sp, &|_| true)
        .err()
        .map(|(r, _)| r)
}

#[test]
fn s2_one_sink_forms_in_a_cold_sphere_conserving_mass_and_momenta() {
    let mut sim = cold_sphere(0.15);
    let p = &sim.parts;
    let densest = (0..p.len())
        .max_by(|&a, &b| p.rho[a].total_cmp(&p.rho[b]))
        .unwrap();
    let sp = sim.params.sinks.unwrap();
    let (cand, clump, e) = creation_candidate(p, &sim.params, &sp, &|_| true).unwrap();
    // the lattice is symmetric: several particles share the highest density to round-off
    assert!((p.rho[cand] - p.rho[densest]).abs() <= f64::EPSILON * p.rho[densest]);
    println!("clump of {}: {e:?}", clump.len());
    let m_clump: f64 = clump.iter().map(|&i| p.mass[i]).sum();
    let (n0, m0) = (p.len(), p.mass.iter().sum::<f64>());
    let (mom0, ang0) = (total_momentum(p), total_angular_momentum(p));
    try_create(&mut sim.parts, &sim.params, 0.0, Active::All).unwrap();
    let p = &sim.parts;
    assert_eq!(p.sinks.len(), 1);
    assert_eq!(p.len(), n0 - clump.len());
    assert_eq!(p.sinks.mass[0], m_clump);
    assert!((p.mass.iter().sum::<f64>() + p.sinks.mass[0] - m0).abs() < 1e-15);
    let (mom1, ang1) = (total_momentum(p), total_angular_momentum(p));
    for d in 0..3 {
        assert!((mom1[d] - mom0[d]).abs() <= f64::EPSILON);
        assert!((ang1[d] - ang0[d]).abs() <= 1e-10);
    }
}

/// Creation, accretion and sink gravity are translation-invariant in a periodic box: the cold
/// sphere moved across the box's corner (the clump split over eight images of the box) forms
/// the same sink, at the shifted position, as the sphere in the middle, then accretes the same
/// particles and pulls each particle the same way.
#[test]
fn sinks_see_through_the_periodic_boundary() {
    use lodestar::sinks::{sink_gravity, Separation};
    let shift = [0.47, 0.45, 0.49];
    let runs = [[0.0; 3], shift].map(|s| {
        let mut sim = cold_sphere_in(0.15, Some(s));
        try_create(&mut sim.parts, &sim.params, 0.0, Active::All).unwrap();
        let created = (sim.parts.sinks.mass[0], sim.parts.sinks.position(0));
        // the pull of the sink on every particle left, by id
        let mut p = sim.parts.clone();
        for a in p.acc.iter_mut() {
            a.fill(0.0);
        }
        let sep = Separation::gravity(&sim.params.domain, sim.params.gravity.as_ref());
        sink_gravity(&mut p, Active::All, sep);
        let mut pull: Vec<(u64, [f64; 3])> = (0..p.len())
            .map(|i| (p.id[i], [p.acc[0][i], p.acc[1][i], p.acc[2][i]]))
            .collect();
        pull.sort_by_key(|&(id, _)| id);
        let sink_acc: [f64; 3] = std::array::from_fn(|d| p.sinks.acc[d][0]);
        // a wider accretion radius swallows the next shell
        sim.parts.sinks.r_acc[0] = 0.193;
        let mut eaten: Vec<u64> = accrete(&mut sim.parts, &sim.params.domain, 0.0)
            .iter()
            .map(|e| e.particle_id)
            .collect();
        eaten.sort_unstable();
        let after = (sim.parts.sinks.mass[0], sim.parts.sinks.position(0));
        (created, pull, sink_acc, eaten, after)
    });
    let [(c0, pull0, acc0, eaten0, after0), (c1, pull1, acc1, eaten1, after1)] = runs;
    // positions compared modulo the box
    let same_place = |a: [f64; 3], b: [f64; 3]| {
        (0..3).all(|d| {
            let x = b[d] - a[d] - shift[d];
            (x - x.round()).abs() < 1e-12
        })
    };
    println!(
        "sink {c0:?} / {c1:?}; accreted {} / {}",
        eaten0.len(),
        eaten1.len()
    );
    assert_eq!(c0.0, c1.0, "mass of the new sink");
    assert!(c0.0 > 0.2, "the clump holds {} of the mass", c0.0);
    assert!(same_place(c0.1, c1.1), "sink at {:?} and {:?}", c0.1, c1.1);
    assert_eq!(pull0.len(), pull1.len());
    let scale = pull0.iter().map(|(_, a)| a[0].abs()).fold(0.0, f64::max);
    for ((id0, a0), (id1, a1)) in pull0.iter().zip(&pull1) {
        assert_eq!(id0, id1);
        for d in 0..3 {
            assert!(
                (a0[d] - a1[d]).abs() < 1e-11 * scale,
                "particle {id0}: {a0:?} vs {a1:?}"
            );
        }
    }
    for d in 0..3 {
        assert!(
            (acc0[d] - acc1[d]).abs() < 1e-11 * scale,
            "{acc0:?} vs {acc1:?}"
        );
    }
    assert!(!eaten0.is_empty());
    assert_eq!(eaten0, eaten1, "accreted particles");
    assert_eq!(after0.0, after1.0);
    assert!(
        same_place(after0.1, after1.1),
        "{:?} and {:?}",
        after0.1,
        after1.1
    );
}

#[test]
fn s2_each_creation_test_refuses_when_its_condition_fails() {
    // h ≥ r_acc/2: h = 1.2 Δx = 0.06
    assert_eq!(
        refusal(&cold_sphere(0.1)),
        Some(Refusal::SmoothingLengthTooLarge)
    );
    // every dense particle within r_crit of an existing sink
    let mut sim = cold_sphere(0.15);
    sim.parts
        .sinks
        .push(0, 1e-6, [0.0; 3], [0.0; 3], 0.15, 0.0, 0.0);
    sim.params.sinks.as_mut().unwrap().r_crit = 1.0;
    assert_eq!(refusal(&sim), Some(Refusal::NoCandidate));
    // below the density threshold
    let mut sim = cold_sphere(0.15);
    sim.params.sinks.as_mut().unwrap().rho_crit = 1e3;
    assert_eq!(refusal(&sim), Some(Refusal::NoCandidate));
    // expanding: v = Δr, evaluated (∇·v = 3 > 0)
    let mut sim = cold_sphere(0.15);
    for i in 0..sim.parts.len() {
        for d in 0..3 {
            sim.parts.vel[d][i] = sim.parts.pos[d][i];
        }
    }
    sim.evaluate().unwrap();
    assert_eq!(refusal(&sim), Some(Refusal::Expanding));
    // ∇·a > 0: accelerations pointing away from the centre
    let mut sim = cold_sphere(0.15);
    for i in 0..sim.parts.len() {
        for d in 0..3 {
            sim.parts.acc[d][i] = sim.parts.pos[d][i];
        }
    }
    assert_eq!(refusal(&sim), Some(Refusal::AccelerationDiverging));
    // hot: E_th = Σ m (3/2) c_s² against |E_grav| ~ 1 (u changes nothing else of the test)
    let mut sim = cold_sphere(0.15);
    sim.parts.u.fill(10.0);
    assert_eq!(refusal(&sim), Some(Refusal::TooHot));
    // Phantom's f_crit_override: above f ρ_crit the hot clump forms a sink all the same, and
    // just below it is still refused
    let rho_max = sim.parts.rho.iter().copied().fold(0.0, f64::max);
    let sp = sim.params.sinks.as_mut().unwrap();
    sp.f_crit_override = 0.99 * rho_max / sp.rho_crit;
    assert_eq!(refusal(&sim), None);
    let sp = sim.params.sinks.as_mut().unwrap();
    sp.f_crit_override = 1.01 * rho_max / sp.rho_crit;
    assert_eq!(refusal(&sim), Some(Refusal::TooHot));
    // fast solid-body spin about z, evaluated (∇·v = 0)
    let mut sim = cold_sphere(0.15);
    for i in 0..sim.parts.len() {
        let (x, y) = (sim.parts.pos[0][i], sim.parts.pos[1][i]);
        sim.parts.vel[0][i] = -50.0 * y;
        sim.parts.vel[1][i] = 50.0 * x;
    }
    sim.evaluate().unwrap();
    assert_eq!(refusal(&sim), Some(Refusal::TooMuchRotation));
    // unbound: a radial outflow fast enough, set after the evaluation so that only the energy
    // test sees it (∇·v stays that of the cold sphere; radial motion has no E_rot)
    let mut sim = cold_sphere(0.15);
    for i in 0..sim.parts.len() {
        for d in 0..3 {
            sim.parts.vel[d][i] = 30.0 * sim.parts.pos[d][i];
        }
    }
    assert_eq!(refusal(&sim), Some(Refusal::Unbound));
}

/// S3: the free-fall sphere with ρ_crit = 10⁴ ρ0 forms its sink at t/t_ff ∈ [0.99, 1.005]
/// (a uniform sphere reaches 10⁴ ρ0 at 0.9957 t_ff) and then conserves mass to 1e-12. 1000
/// particles keep it to 40 s with global steps; 4000 give 1.0015 t_ff, 1000 give 1.0027.
#[test]
fn s3_sink_forms_in_a_collapsing_sphere_at_the_analytic_time() {
    let s3 = sink_formation(1000, false).unwrap();
    let (t_form, dm) = (s3.t_form, s3.mass_error);
    println!("sink formed at t/t_ff = {t_form:.4}; mass error at 1.05 t_ff {dm:.2e}");
    assert!((0.99..=1.005).contains(&t_form), "t_form/t_ff = {t_form}");
    assert!(dm < 1e-12);
}

/// S3 under individual block steps (tests.md S5): the sink forms at the analytic time as
/// with the global step (1.0018 t_ff at 1000 particles) and mass is conserved.
#[test]
fn s3_with_block_steps_the_sink_forms_at_the_analytic_time() {
    let s3 = sink_formation(1000, true).unwrap();
    let (t_form, dm) = (s3.t_form, s3.mass_error);
    println!(
        "block steps: sink formed at t/t_ff = {t_form:.4}; mass error at 1.05 t_ff {dm:.2e}; {} updates",
        s3.counters.particle_updates
    );
    assert!((0.99..=1.005).contains(&t_form), "t_form/t_ff = {t_form}");
    assert!(dm < 1e-12);
}

/// A uniform adiabatic gas lattice at rest in the periodic unit box (nx³ particles, no
/// self-gravity) with one sink of mass `m_sink` at `x_sink`, r_acc half the lattice spacing
/// (returned with the box).
fn lattice_with_sink(
    nx: usize,
    m_sink: f64,
    x_sink: [f64; 3],
) -> (Simulation, f64, lodestar::params::Domain) {
    let (dx, domain) = lodestar::setup::unit_box(nx).unwrap();
    let mut sim = common::lattice_sim(nx, 1.0, |_| ([0.0; 3], 1.0), |_| {});
    sim.parts
        .sinks
        .push(0, m_sink, x_sink, [0.0; 3], 0.5 * dx, 0.0, 0.0);
    (sim, dx, domain)
}

/// Spec §9: a sink between two gas particles, (x_s − x_a)·(x_s − x_b) < 0, switches off
/// their pressure force (and viscosity, MHD force, cleaning, resistivity). In a uniform
/// lattice at rest every pressure force cancels; with a sink inside, the pairs across it are
/// gone: the force on each particle equals the brute-force sum over the pairs the sink does
/// not separate, momentum stays conserved, and particles near the sink are pushed toward it.
/// With `sinks.cut_forces_across = false` every pair acts and the forces cancel again.
#[test]
fn a_sink_between_two_particles_switches_off_their_pressure_force() {
    for cut in [true, false] {
        let (scale, toward) = forces_about_a_sink(cut);
        println!(
            "cut_forces_across = {cut}: largest force {scale:.3e}, {toward} pushed toward the sink"
        );
        if cut {
            assert!(
                scale > 1e-2,
                "the sink must change the forces (largest {scale:.3e})"
            );
            assert_eq!(toward, 8, "the eight particles around the sink");
        } else {
            assert!(scale < 1e-10, "the lattice's forces cancel ({scale:.3e})");
        }
    }
}

/// The lattice about a nearly massless sink, its forces evaluated with the sink rule on or
/// off and held to a brute-force sum to 1e-9: (the largest force component, how many of the
/// particles within 1.5 Δx of the sink are pushed toward it).
fn forces_about_a_sink(cut: bool) -> (f64, usize) {
    use lodestar::eos::pressure_sound_speed;
    use lodestar::tree::wrap;
    use lodestar_kernels::hydro::{hydro_pair, HydroAcc, HydroSide, PairKernel};
    // a (nearly massless) sink at a lattice-cell corner near the centre, off every plane of particles
    let (mut sim, dx, domain) = lattice_with_sink(10, 1e-15, [0.0; 3]);
    let mut sink_params = lodestar::params::SinkParams::placed(0.5 * dx);
    sink_params.cut_forces_across = cut;
    sim.params.sinks = Some(sink_params);
    sim.evaluate().unwrap();
    let p = &sim.parts;
    let size = domain.size();
    let side = |i: usize| {
        let (pr, _) = pressure_sound_speed(&sim.params.eos, p.rho[i], p.u[i]);
        HydroSide {
            p_term: pr / (p.omega[i] * p.rho[i] * p.rho[i]),
            omega_inv: 1.0 / p.omega[i],
            omega_rho_inv: 1.0 / (p.omega[i] * p.rho[i]),
            rho: p.rho[i],
            pressure: pr,
            alpha: p.alpha[i],
            u: p.u[i],
        }
    };
    let diss = lodestar::force::dissipation(&sim.params);
    let xs = p.sinks.position(0);
    let mut scale = 0.0f64;
    let mut toward = 0;
    for i in 0..p.len() {
        let mut acc = HydroAcc::<f64>::default();
        let sa: [f64; 3] = std::array::from_fn(|k| wrap(xs[k] - p.pos[k][i], size[k], true));
        for j in 0..p.len() {
            let d: [f64; 3] =
                std::array::from_fn(|k| wrap(p.pos[k][i] - p.pos[k][j], size[k], true));
            let r = d.iter().map(|c| c * c).sum::<f64>().sqrt();
            if j == i || r >= 2.0 * p.h[i].max(p.h[j]) {
                continue;
            }
            let separated = cut && (0..3).map(|k| sa[k] * (sa[k] + d[k])).sum::<f64>() < 0.0;
            let k = PairKernel::new(d, 1.0 / p.h[i], 1.0 / p.h[j], false);
            let mb = p.mass[j];
            hydro_pair(
                &k,
                mb,
                if separated { 0.0 } else { mb },
                0.0,
                0.0,
                &side(i),
                &side(j),
                &diss,
                &mut acc,
            );
        }
        let a = [p.acc[0][i], p.acc[1][i], p.acc[2][i]];
        scale = scale.max(a.iter().map(|c| c.abs()).fold(0.0, f64::max));
        for k in 0..3 {
            assert!(
                (a[k] - acc.a[k]).abs() < 1e-9,
                "particle {i}: {a:?} vs {:?}",
                acc.a
            );
        }
        if sa.iter().map(|c| c * c).sum::<f64>() < (1.5 * dx).powi(2)
            && (0..3).map(|k| a[k] * sa[k]).sum::<f64>() > 0.0
        {
            toward += 1;
        }
    }
    let total: [f64; 3] =
        std::array::from_fn(|k| (0..p.len()).map(|i| p.mass[i] * p.acc[k][i]).sum());
    assert!(total.iter().all(|t| t.abs() < 1e-15), "momentum {total:?}");
    (scale, toward)
}

/// S4: a test particle (a sink of mass 1e-6) on a Kepler orbit about a sink of mass 1
/// (a = 1, GM = 1, period 2π, as the reference emulation), RKF1(2) with
/// sphNG's step bins (Δt_max = 2π/16) and error control at tolerance `tol`, for 10 orbits:
/// (|ΔE/E|, |ΔL/L|, steps per orbit).
fn kepler(e: f64, tol: f64) -> (f64, f64, f64) {
    use lodestar::diagnostics::totals;
    let mut params = gravity_params("kepler", lodestar::params::EosKind::Isothermal, 1.0, 1.0);
    let period = 2.0 * std::f64::consts::PI;
    params.integrator.dt_max = period / 16.0;
    params.integrator.step_bins = true;
    params.integrator.dt_initial = period / 16.0 / 1024.0;
    params.sinks = Some(SinkParams {
        tol,
        ..SinkParams::placed(1e-6)
    });
    let mut p = Particles::default();
    // at pericentre: separation 1 − e, relative speed sqrt((1 + e)/(1 − e)), centre of
    // mass at rest at the origin
    let (r, v) = (1.0 - e, ((1.0 + e) / (1.0 - e)).sqrt());
    let m = 1e-6;
    let f = m / (1.0 + m);
    p.sinks.push(
        0,
        1.0,
        [-f * r, 0.0, 0.0],
        [0.0, -f * v, 0.0],
        1e-6,
        0.0,
        0.0,
    );
    p.sinks.push(
        1,
        m,
        [(1.0 - f) * r, 0.0, 0.0],
        [0.0, (1.0 - f) * v, 0.0],
        1e-6,
        0.0,
        0.0,
    );
    let mut sim = Simulation::new(p, params, IntegratorState::START);
    sim.evaluate().unwrap();
    let t0 = totals(&sim.parts, &sim.params);
    sim.advance_to(10.0 * period).unwrap();
    let t1 = totals(&sim.parts, &sim.params);
    let energy = |t: &lodestar::diagnostics::Totals| t.ekin + t.epot;
    (
        ((energy(&t1) - energy(&t0)) / energy(&t0)).abs(),
        ((t1.angular_momentum[2] - t0.angular_momentum[2]) / t0.angular_momentum[2]).abs(),
        sim.state.step as f64 / 10.0,
    )
}

#[test]
fn s4_kepler_orbit_drifts_as_the_sphng_scheme() {
    // tests.md S4 reference (emulated sphNG): e, tol, |ΔE/E|, |ΔL/L|, steps per orbit
    let table = [
        (0.0, 1e-5, 2.4e-2, 1.2e-2, 128.0),
        (0.0, 1e-7, 3.0e-3, 1.5e-3, 1024.0),
        (0.0, 1e-9, 2.1e-4, 1.0e-4, 15856.0),
        (0.5, 1e-5, 2.9e-2, 1.6e-2, 146.0),
        (0.5, 1e-7, 2.2e-3, 9.2e-4, 2504.0),
        (0.5, 1e-9, 2.3e-4, 8.0e-5, 30148.0),
    ];
    let within_2x = |x: f64, reference: f64| x <= 2.0 * reference && x >= 0.5 * reference;
    let mut last = (f64::INFINITY, f64::INFINITY);
    for (e, tol, de, dl, steps) in table {
        let (me, ml, ms) = kepler(e, tol);
        println!("e {e}, tol {tol:e}: |ΔE/E| {me:.2e} (ref {de:.1e}), |ΔL/L| {ml:.2e} (ref {dl:.1e}), steps/orbit {ms:.0} (ref {steps})");
        assert!(within_2x(me, de) && within_2x(ml, dl) && within_2x(ms, steps));
        if tol == 1e-5 {
            last = (f64::INFINITY, f64::INFINITY);
        }
        assert!(
            me < last.0 && ml < last.1,
            "the drift shrinks with the tolerance"
        );
        last = (me, ml);
    }
}

/// Without self-gravity a particle's potential is the sinks' alone, set afresh at every
/// evaluation: E_pot = Σ_gas m_a (−M/r_a), half counted on the gas side and half on the
/// sink's, and it must not pile up over repeated evaluations.
#[test]
fn without_self_gravity_the_potential_is_the_sinks_at_every_evaluation() {
    let (m_sink, xs) = (2.0, [0.013, -0.021, 0.007]);
    let (mut sim, ..) = lattice_with_sink(8, m_sink, xs);
    assert!(sim.params.gravity.is_none());
    for _ in 0..3 {
        sim.evaluate().unwrap();
        let p = &sim.parts;
        let mut expected = 0.0;
        for i in 0..p.len() {
            let r = (0..3)
                .map(|d| (p.pos[d][i] - xs[d]).powi(2))
                .sum::<f64>()
                .sqrt();
            let phi = -m_sink / r;
            assert!((p.gpot[i] - phi).abs() <= 1e-13 * phi.abs(), "particle {i}");
            expected += p.mass[i] * phi;
        }
        let epot = lodestar::diagnostics::totals(p, &sim.params).epot;
        assert!(
            (epot - expected).abs() <= 1e-13 * expected.abs(),
            "{epot} vs {expected}"
        );
    }
}

/// Sink–gas gravity is equal and opposite: the gas's pull on the sinks (summed in SIMD
/// batches, with a remainder) against each particle's pull from them (one lane at a time), for an
/// unsoftened sink and a softened one with gas inside its softening length; and each
/// sink's acceleration is the direct sum with the cubic spline's softened force.
#[test]
fn sink_gas_gravity_is_equal_and_opposite() {
    use lodestar::sinks::{sink_gravity, Separation};
    let (mut p, _) = lodestar::setup::gravity::sink_accretion(1003, 0.2, 0.05, 1.0, 1.0).unwrap();
    // an odd count, so that the batches leave a remainder
    let keep: Vec<bool> = (0..p.len()).map(|i| i % 97 != 5).collect();
    p.retain(&keep);
    assert!(p.len() % 8 != 0);
    p.sinks
        .push(99, 0.1, [0.6, -0.4, 0.2], [0.0; 3], 0.02, 0.25, 0.0);
    for a in p.acc.iter_mut() {
        a.fill(0.0);
    }
    p.gpot.fill(0.0);
    sink_gravity(&mut p, Active::All, Separation::gravity(&open_box(), None));
    let sk = &p.sinks;
    assert_eq!(sk.len(), 2);
    let inside = (0..p.len())
        .filter(|&i| {
            let d: f64 = (0..3).map(|k| (p.pos[k][i] - sk.pos[k][1]).powi(2)).sum();
            d.sqrt() < 2.0 * sk.h_soft[1]
        })
        .count();
    assert!(
        inside > 10,
        "gas inside the softened sink's kernel: {inside}"
    );
    let mut scale = 0.0;
    for k in 0..3 {
        let gas: f64 = (0..p.len()).map(|i| p.mass[i] * p.acc[k][i]).sum();
        let sinks: f64 = (0..sk.len()).map(|s| sk.mass[s] * sk.acc[k][s]).sum();
        scale += (0..p.len())
            .map(|i| (p.mass[i] * p.acc[k][i]).abs())
            .sum::<f64>();
        assert!(
            (gas + sinks).abs() < 1e-12 * scale,
            "Σ m a along {k}: gas {gas:.6e}, sinks {sinks:.6e}"
        );
    }
    // each sink's pull from the gas and the other sink, directly: g(r) = Φk'(r/h)/(h² r) inside
    // 2h (the cubic spline's softened force, spec §1), 1/r³ beyond
    let g = |r: f64, h: f64| {
        if h > 0.0 && r < 2.0 * h {
            lodestar_kernels::cubic::phi_and_dphi(r / h).1 / (h * h * r)
        } else {
            1.0 / (r * r * r)
        }
    };
    for s in 0..2 {
        let (xs, hs) = (sk.position(s), sk.h_soft[s]);
        let pull = |x: [f64; 3], m: f64, h: f64, k: usize| {
            let d: [f64; 3] = std::array::from_fn(|c| xs[c] - x[c]);
            let r = d.iter().map(|x| x * x).sum::<f64>().sqrt();
            -m * g(r, h) * d[k]
        };
        for k in 0..3 {
            let gas: f64 = (0..p.len())
                .map(|i| pull([p.pos[0][i], p.pos[1][i], p.pos[2][i]], p.mass[i], hs, k))
                .sum();
            let other = 1 - s;
            let sink = pull(
                sk.position(other),
                sk.mass[other],
                hs.max(sk.h_soft[other]),
                k,
            );
            let direct = gas + sink;
            assert!(
                (sk.acc[k][s] - direct).abs() < 1e-12 * direct.abs().max(1e-3),
                "sink {s}: {} vs {direct}",
                sk.acc[k][s]
            );
        }
    }
}

/// The paper's contrast of §4.2 in the collapse, at 3000 particles in the cloud with a 5 au
/// sink and the artificial resistivity off (α_B = 0; docs/validation.md, P2): after the sink
/// forms (≈ 0.965 t_ff) the standard form (eqs 19–20) flings gas away from the sink faster
/// than 5 km/s (at most 24 particles at once over 1.05–1.10 t_ff here, the fastest at
/// 8.0 km/s; a run by hand gave 2, 8, 14, 16, 24 and 26 at 1.05, …, 1.10), while average-h
/// (eqs 22–23) moves nothing away that fast (at most 0.97 km/s). At 1e4 particles the same
/// flinging grows into the paper's explosion (770 particles, up to 39 km/s). About 8 minutes
/// on 2 threads.
#[test]
fn collapse_without_resistivity_flings_gas_in_the_standard_form_only() {
    use lodestar::analysis::outflow::{outflow, OutflowOptions};
    use lodestar::params::Formalism;
    use lodestar::setup::collapse::{collapse, CollapseOptions, UNITS};
    use lodestar::validate::collapse::Resistivity;
    // everything moving away from the sink faster than 5 km/s
    let options = OutflowOptions {
        v_threshold: 5e5 / UNITS.uvel(),
        disc_radius: 0.0,
        max_radius: f64::INFINITY,
    };
    let fastest_outflow = |formalism| {
        let (p, mut params, summary) = collapse(&CollapseOptions {
            n_sphere: 3000,
            r_acc_au: 5.0,
            formalism,
            t_end_tff: 1.10,
            dt_out_tff: 0.01,
            ..CollapseOptions::default()
        })
        .unwrap();
        Resistivity::Off.apply(&mut params);
        let mut sim = lodestar::setup::start(p, params).unwrap();
        let (mut most, mut v_max) = (0, 0.0f64);
        for k in 0..=110 {
            sim.advance_to(0.01 * k as f64 * summary.t_ff).unwrap();
            if k < 105 {
                continue;
            }
            assert_eq!(sim.parts.sinks.len(), 1, "one sink by 1.05 t_ff");
            let f = outflow(&sim.parts, &sim.params.domain, &options);
            most = most.max((f.mass / sim.parts.mass[0]).round() as usize);
            v_max = v_max.max(f.v_max);
        }
        (most, v_max * UNITS.uvel() / 1e5)
    };
    let (standard, standard_v) = fastest_outflow(Formalism::Standard);
    let (average, average_v) = fastest_outflow(Formalism::AverageH);
    println!(
        "faster than 5 km/s away from the sink at 1.05–1.10 t_ff: standard {standard} \
         (fastest {standard_v:.2} km/s), average-h {average} (fastest {average_v:.2} km/s)"
    );
    assert!(standard >= 8, "standard: {standard} particles flung");
    assert_eq!(average, 0, "average-h flings {average} particles");
    assert!(average_v < 3.0, "average-h: {average_v} km/s");
}
