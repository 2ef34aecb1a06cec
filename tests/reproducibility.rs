//! Results do not depend on the thread count, and a resumed run equals an uninterrupted one
//! bit for bit (issue: parallelism and determinism; files).
#![allow(clippy::needless_range_loop)]

use lodestar::params::{Formalism, MhdParams, RunParams};
use lodestar::setup::{self, mhd, Lattice};
use lodestar::simulation;
use lodestar::snapshot::{self, list_snapshots, snapshot_path};
use std::path::Path;

/// A small run of each kind: hydrodynamic (Sod), MHD (Orszag–Tang, with cleaning and both
/// switches), and self-gravity with a sink that forms between the first and second outputs
/// and then accretes.
#[derive(Clone, Copy)]
enum Kind {
    Sod,
    OrszagTang,
    SinkCollapse,
    /// the same with individual block steps (and the neighbour limiter)
    SinkCollapseBlocks,
}

impl Kind {
    /// Snapshot interval; runs go to twice it.
    fn dt_out(self) -> f64 {
        match self {
            Kind::SinkCollapse | Kind::SinkCollapseBlocks => 0.56,
            _ => 0.02,
        }
    }
}

fn small_run(dir: &Path, kind: Kind, t_end: f64) {
    let (parts, mut params) = match kind {
        Kind::Sod => setup::sod(32, 16, Lattice::Closepacked, 5.0 / 3.0, t_end, 0.02).unwrap(),
        Kind::OrszagTang => {
            mhd::orszag_tang(24, Lattice::Closepacked, t_end, Formalism::AverageH).unwrap()
        }
        Kind::SinkCollapse | Kind::SinkCollapseBlocks => {
            setup::gravity::freefall(500, Lattice::Cubic, Some(100.0), t_end, 0.1).unwrap()
        }
    };
    params.integrator.block_steps = matches!(kind, Kind::SinkCollapseBlocks);
    params.run.dt_out = kind.dt_out();
    setup::write_setup(dir, parts, params, false).unwrap();
}

fn run_with_threads(dir: &Path, threads: usize, resume: bool) {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| simulation::run(&dir.join("run.toml"), resume, false))
        .unwrap();
}

fn assert_same_run(a: &Path, b: &Path) {
    let sa = list_snapshots(a).unwrap();
    let sb = list_snapshots(b).unwrap();
    assert_eq!(sa.len(), sb.len());
    assert!(sa.len() >= 3);
    for ((ia, pa), (ib, pb)) in sa.iter().zip(&sb) {
        assert_eq!(ia, ib);
        let (x, y) = (snapshot::read(pa).unwrap(), snapshot::read(pb).unwrap());
        assert_eq!(x.state, y.state, "integrator state of snapshot {ia}");
        assert!(x.parts == y.parts, "particle data of snapshot {ia} differs");
    }
    for log in ["evolution.ev", "sinks.ev", "accretion.ev"] {
        let ev = |d: &Path| std::fs::read_to_string(d.join(log)).unwrap();
        assert_eq!(ev(a), ev(b), "{log} differs");
    }
}

#[test]
fn one_and_two_threads_give_identical_snapshots() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    small_run(a.path(), Kind::OrszagTang, 0.04);
    small_run(b.path(), Kind::OrszagTang, 0.04);
    run_with_threads(a.path(), 1, false);
    run_with_threads(b.path(), 2, false);
    assert_same_run(a.path(), b.path());
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    small_run(a.path(), Kind::Sod, 0.04);
    small_run(b.path(), Kind::Sod, 0.04);
    run_with_threads(a.path(), 1, false);
    run_with_threads(b.path(), 2, false);
    assert_same_run(a.path(), b.path());
    // and the slab (periodic, thinner than a group's reach) conserves momentum to round-off
    let last = list_snapshots(a.path()).unwrap().pop().unwrap().1;
    let p = snapshot::read(&last).unwrap().parts;
    let p_rel = lodestar::diagnostics::relative_momentum(&p);
    assert!(p_rel < 1e-13, "|P|/Σm|v| = {p_rel:e}");
}

#[test]
fn resumed_run_equals_uninterrupted_run() {
    for kind in [Kind::Sod, Kind::OrszagTang] {
        resume_matches(kind);
    }
}

/// A snapshot damaged after it was written (here the newest, cut to half its length): `--resume`
/// moves it aside to NAME.unreadable and resumes from the one before, and the run still equals
/// the uninterrupted one.
#[test]
fn resume_passes_over_a_damaged_newest_snapshot() {
    let kind = Kind::Sod;
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    small_run(a.path(), kind, 2.0 * kind.dt_out());
    small_run(b.path(), kind, 2.0 * kind.dt_out());
    run_with_threads(a.path(), 2, false);
    run_with_threads(b.path(), 2, false);
    let newest = b.path().join("snap_00002.h5");
    let good = std::fs::read(&newest).unwrap();
    std::fs::write(&newest, &good[..good.len() / 2]).unwrap();
    run_with_threads(b.path(), 2, true);
    let aside = b.path().join("snap_00002.h5.unreadable");
    assert_eq!(std::fs::read(&aside).unwrap(), &good[..good.len() / 2]);
    assert_same_run(a.path(), b.path());
    // with no readable snapshot at all, the newest's error, and nothing is moved
    let c = tempfile::tempdir().unwrap();
    small_run(c.path(), kind, kind.dt_out());
    std::fs::write(c.path().join("snap_00000.h5"), b"junk").unwrap();
    let err = simulation::run(&c.path().join("run.toml"), true, false).unwrap_err();
    assert!(err.to_string().contains("snap_00000.h5"), "{err}");
    assert!(c.path().join("snap_00000.h5").exists());
}

#[test]
fn self_gravity_and_sinks_are_reproducible_and_resume_exactly() {
    sink_collapse_reproducible(Kind::SinkCollapse);
}

#[test]
fn block_steps_are_reproducible_and_resume_exactly() {
    sink_collapse_reproducible(Kind::SinkCollapseBlocks);
}

fn sink_collapse_reproducible(kind: Kind) {
    let t_end = 2.0 * kind.dt_out();
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    small_run(a.path(), kind, t_end);
    small_run(b.path(), kind, t_end);
    run_with_threads(a.path(), 1, false);
    run_with_threads(b.path(), 2, false);
    assert_same_run(a.path(), b.path());
    let last = list_snapshots(a.path()).unwrap().pop().unwrap().1;
    let snap = snapshot::read(&last).unwrap();
    assert_eq!(snap.parts.sinks.len(), 1, "a sink forms before the end");
    let first = list_snapshots(a.path()).unwrap()[1].1.clone();
    assert!(
        snapshot::read(&first).unwrap().parts.sinks.is_empty(),
        "and after the first output"
    );
    resume_matches(kind);
}

fn resume_matches(kind: Kind) {
    let (t1, t2) = (kind.dt_out(), 2.0 * kind.dt_out());
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    small_run(a.path(), kind, t2);
    run_with_threads(a.path(), 2, false);
    // the interrupted run: stops at the first output, with a half-written snapshot left over
    small_run(b.path(), kind, t2);
    let toml = b.path().join("run.toml");
    let mut params = RunParams::load(&toml).unwrap();
    params.run.t_end = t1;
    std::fs::write(&toml, params.to_toml()).unwrap();
    run_with_threads(b.path(), 2, false);
    std::fs::write(b.path().join("snap_00002.h5.tmp"), b"crashed while writing").unwrap();
    params.run.t_end = t2;
    std::fs::write(&toml, params.to_toml()).unwrap();
    run_with_threads(b.path(), 2, true);
    // the leftover was replaced by the complete snapshot of the same index
    assert!(!b.path().join("snap_00002.h5.tmp").exists());
    assert_same_run(a.path(), b.path());
}

/// ψ of every particle of a snapshot (from its evolved cleaning variable).
fn physical_psi(snap: &snapshot::Snapshot) -> Vec<f64> {
    let mhd = snap.params.mhd.as_ref().unwrap();
    let p = &snap.parts;
    (0..p.len())
        .map(|i| lodestar::magnetic::psi_under_eos(p, i, &snap.params.eos, mhd))
        .collect()
}

/// A run resumed under another `mhd.psi_form` carries ψ over. At the instant of the change
/// both forms give ψ the same rate (dψ/dt = c_h d(ψ/c_h)/dt), so over one short step after
/// it the run must follow the run that kept the ψ/c_h form to far less than ψ changes in
/// that step: measured, 1.2% of it. Overcleaning (c_h = 4 c_fast ≈ 4.7 here) sets ψ/c_h and
/// ψ far apart: read as ψ, the evolved ψ/c_h leaves ψ at a fifth of its value, 10× the
/// step's change apart. (Keeping the stored rates, which are the ψ/c_h form's, gives 2.5%,
/// within the limit; the next test checks that they are recomputed.)
#[test]
fn resume_under_a_changed_psi_form_carries_psi_over() {
    let (dt_out, t1, step) = (0.005, 0.01, 5e-4);
    let run_and_resume = |dir: &Path, psi_form| {
        let (parts, mut params) =
            mhd::orszag_tang(24, Lattice::Closepacked, t1, Formalism::AverageH).unwrap();
        params.run.dt_out = dt_out;
        params.mhd.as_mut().unwrap().f_clean = 4.0;
        setup::write_setup(dir, parts, params.clone(), false).unwrap();
        run_with_threads(dir, 2, false);
        params.run.t_end = t1 + step;
        params.run.dt_out = step;
        params.mhd.as_mut().unwrap().psi_form = psi_form;
        std::fs::write(dir.join("run.toml"), params.to_toml()).unwrap();
        run_with_threads(dir, 2, true);
    };
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    run_and_resume(a.path(), lodestar::params::PsiForm::OverCh);
    run_and_resume(b.path(), lodestar::params::PsiForm::Psi);
    let read = |d: &Path, i| snapshot::read(&snapshot_path(d, i)).unwrap();
    let changed = read(b.path(), 3);
    assert_eq!(
        changed.params.mhd.as_ref().unwrap().psi_form,
        lodestar::params::PsiForm::Psi
    );
    let (before, kept) = (
        physical_psi(&read(a.path(), 2)),
        physical_psi(&read(a.path(), 3)),
    );
    let largest = |x: &[f64], y: &[f64]| {
        x.iter()
            .zip(y)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()))
    };
    let in_the_step = largest(&kept, &before);
    let apart = largest(&kept, &physical_psi(&changed));
    assert!(in_the_step > 0.0);
    assert!(
        apart < 0.1 * in_the_step,
        "ψ differs by {apart:e}; it changed by {in_the_step:e} in the step"
    );
}

/// A run resumed under changed physics steps from derivatives of the new parameters: Sod,
/// resumed with γ = 7/5 instead of 5/3 (so P = (γ−1)ρu drops by 40%), takes its first step
/// exactly as a simulation started at the snapshot's state under the new parameters, with
/// no derivatives, does (measured: bit for bit). Resuming from the stored rates (the γ = 5/3
/// ones) instead puts the two 8.3e-3 of the step's change in v apart (measured with the
/// recomputation removed): the stored rate sets the RKF1(2) midpoint.
#[test]
fn resume_under_changed_physics_recomputes_the_derivatives() {
    let (t1, step) = (0.02, 1e-3);
    let dir = tempfile::tempdir().unwrap();
    let (parts, mut params) =
        setup::sod(32, 16, Lattice::Closepacked, 5.0 / 3.0, t1, 0.02).unwrap();
    params.run.dt_out = t1;
    setup::write_setup(dir.path(), parts, params.clone(), false).unwrap();
    run_with_threads(dir.path(), 2, false);
    params.run.t_end = t1 + step;
    params.run.dt_out = step;
    params.eos.gamma = 7.0 / 5.0;
    std::fs::write(dir.path().join("run.toml"), params.to_toml()).unwrap();
    run_with_threads(dir.path(), 2, true);
    let read = |i| snapshot::read(&snapshot_path(dir.path(), i)).unwrap();
    let (before, resumed) = (read(1), read(2));
    assert!(before.state.have_derivatives && before.state.dt_next > step);
    let mut fresh = simulation::Simulation::new(
        before.parts.clone(),
        params,
        snapshot::IntegratorState {
            have_derivatives: false,
            ..before.state
        },
    );
    rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| fresh.advance_to(t1 + step))
        .unwrap();
    let largest = |x: &[Vec<f64>], y: &[Vec<f64>]| {
        x.iter().zip(y).fold(0.0f64, |m, (p, q)| {
            p.iter().zip(q).fold(m, |m, (a, b)| m.max((a - b).abs()))
        })
    };
    // snapshots hold the particles in id order, the simulation in its Morton order
    let (p0, p1, mut p2) = (&before.parts, &resumed.parts, fresh.parts.clone());
    let mut by_id: Vec<usize> = (0..p2.len()).collect();
    by_id.sort_by_key(|&i| p2.id[i]);
    p2.permute(&by_id);
    assert!(p0.id == p1.id && p1.id == p2.id);
    for (name, start, got, want) in [
        ("v", &p0.vel[..], &p1.vel[..], &p2.vel[..]),
        (
            "u",
            std::slice::from_ref(&p0.u),
            std::slice::from_ref(&p1.u),
            std::slice::from_ref(&p2.u),
        ),
    ] {
        let (in_the_step, apart) = (largest(got, start), largest(got, want));
        assert!(in_the_step > 0.0);
        assert!(
            apart <= 1e-9 * in_the_step,
            "{name}: the resumed run is {apart:e} from a fresh start; the step changed it by {in_the_step:e}"
        );
        println!("{name}: {apart:e} apart, {in_the_step:e} in the step");
    }
}

/// The parameters a resume compares: a round trip through run.toml changes none, and the
/// end time and output intervals do not count.
#[test]
fn physics_differences_name_the_changed_keys() {
    use lodestar::setup::collapse::{collapse, CollapseOptions};
    let (_, params, _) = collapse(&CollapseOptions {
        n_sphere: 1000,
        ..CollapseOptions::default()
    })
    .unwrap();
    let same = RunParams::parse(&params.to_toml()).unwrap();
    assert!(params.physics_differences(&same).is_empty());
    let mut other = same.clone();
    other.run.t_end *= 2.0;
    other.run.dt_out *= 0.5;
    other.integrator.neighbour_limiter = !other.integrator.neighbour_limiter;
    other.mhd.as_mut().unwrap().psi_form = lodestar::params::PsiForm::Psi;
    other.gravity = None;
    assert_eq!(
        params.physics_differences(&other),
        ["gravity", "integrator.neighbour_limiter", "mhd.psi_form"]
    );
}

/// ψ itself is what a change of cleaning parameters keeps: each particle's ψ, read under
/// the new parameters after `carry_psi_over`, equals its ψ under the old ones (ψ/c_h to ψ
/// and back, and a new f_clean under the ψ/c_h form).
#[test]
fn carry_psi_over_keeps_psi_itself() {
    use lodestar::magnetic::{carry_psi_over, psi_under_eos};
    use lodestar::params::PsiForm;
    let snap_dir = tempfile::tempdir().unwrap();
    let (parts, params) =
        mhd::orszag_tang(16, Lattice::Closepacked, 0.1, Formalism::AverageH).unwrap();
    setup::write_setup(snap_dir.path(), parts, params, false).unwrap();
    let snap = snapshot::read(&snapshot_path(snap_dir.path(), 0)).unwrap();
    let eos = snap.params.eos;
    let over_ch = snap.params.mhd.unwrap();
    let psi_form = MhdParams {
        psi_form: PsiForm::Psi,
        ..over_ch
    };
    let cleaner = MhdParams {
        f_clean: 4.0,
        ..over_ch
    };
    let mut p = snap.parts;
    assert!(p.rho.iter().all(|&r| r > 0.0));
    for i in 0..p.len() {
        p.psi[i] = ((i as f64) * 0.37).sin();
    }
    let psi_under = |p: &lodestar::particles::Particles, mhd: &MhdParams| -> Vec<f64> {
        (0..p.len())
            .map(|i| psi_under_eos(p, i, &eos, mhd))
            .collect()
    };
    for (old, new) in [(over_ch, psi_form), (psi_form, over_ch), (over_ch, cleaner)] {
        let (before, evolved) = (psi_under(&p, &old), p.psi.clone());
        carry_psi_over(&mut p, (&eos, &old), (&eos, &new));
        let after = psi_under(&p, &new);
        for (x, y) in before.iter().zip(&after) {
            assert!((x - y).abs() <= 1e-14 * x.abs(), "{x} became {y}");
        }
        // while the evolved variable changed: c_h = f_clean sqrt(c² + v_A²) lies in 1–1.31
        // f_clean here (c = 1)
        let moved = evolved
            .iter()
            .zip(&p.psi)
            .any(|(e, f)| (e - f).abs() > 0.2 * e.abs());
        assert!(moved);
    }
}

/// `validate collapse`'s runs resume (here one without resistivity, in its own folder): with
/// the newest snapshot lost (an interruption as it was written) a second validate goes on
/// from the one before and ends with the same particles, the same outflow at the check, the
/// same peak speed and the same count of particle-updates as the uninterrupted run; a third,
/// with nothing left to do, reads the finished run; a progress log with other columns is an
/// error naming it.
#[test]
fn validate_collapse_run_resumes_where_it_stopped() {
    use lodestar::setup::collapse::CollapseOptions;
    use lodestar::validate::collapse::{collapse_run, Resistivity};
    let tmp = tempfile::tempdir().unwrap();
    let o = CollapseOptions {
        n_sphere: 1000,
        ..CollapseOptions::default()
    };
    let whole = collapse_run(&o, Resistivity::Off, 0.012, 0.02, tmp.path()).unwrap();
    let dir = tmp.path().join("no-resistivity").join("average-h");
    let toml = std::fs::read_to_string(dir.join("run.toml")).unwrap();
    assert!(toml.contains("resistivity_switch = false") && toml.contains("alpha_b = 0.0"));
    let snaps = list_snapshots(&dir).unwrap();
    // outputs at 0.005, 0.010, 0.012 (the check), 0.017 and 0.020 t_ff: the newest two kept
    let kept: Vec<usize> = snaps.iter().map(|s| s.0).collect();
    assert_eq!(kept, [0, 4, 5]);
    assert!(dir.join("check.h5").exists());
    let last = snapshot::read(&snaps[2].1).unwrap();
    std::fs::remove_file(&snaps[2].1).unwrap();
    let modified = |p: &Path| std::fs::metadata(p).unwrap().modified().unwrap();
    let kept_written = [&snaps[1].1, &dir.join("check.h5")].map(|p| modified(p));
    for pass in ["resumed", "read"] {
        let run = collapse_run(&o, Resistivity::Off, 0.012, 0.02, tmp.path()).unwrap();
        // what came before the lost snapshot is not written again
        let now = [&snaps[1].1, &dir.join("check.h5")].map(|p| modified(p));
        assert_eq!(now, kept_written, "{pass}: the run started afresh");
        assert_eq!(run.particle_updates, whole.particle_updates, "{pass}");
        assert_eq!(run.t_reached, whole.t_reached, "{pass}");
        assert_eq!(
            format!("{:?}", run.at_check),
            format!("{:?}", whole.at_check),
            "{pass}"
        );
        assert_eq!(
            run.v_away_peak.to_bits(),
            whole.v_away_peak.to_bits(),
            "{pass}"
        );
        let end = snapshot::read(&snapshot_path(&dir, 5)).unwrap();
        assert!(end.parts == last.parts, "{pass}: the run ends elsewhere");
    }
    assert!(whole.v_away_peak > 0.0, "{}", whole.v_away_peak);
    // a progress log without the speed column (an older lodestar's) is named, not misread
    let progress = dir.join("progress.ev");
    let old: String = std::fs::read_to_string(&progress)
        .unwrap()
        .replace("   [06 vmax_away]", "");
    std::fs::write(&progress, old).unwrap();
    let e = collapse_run(&o, Resistivity::Off, 0.012, 0.02, tmp.path()).unwrap_err();
    assert!(e.to_string().contains("progress.ev: columns"), "{e}");
}
