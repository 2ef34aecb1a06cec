//! Pictures: a column-density projection is the kernel integral of the particles, so it
//! holds the mass in the frame; a slice through a uniform medium reads its density.

use lodestar::render::{render, RenderQuantity, View};
use lodestar::setup::{gravity::freefall, Lattice};
use lodestar::simulation::Simulation;
use lodestar::snapshot::IntegratorState;

#[test]
fn projection_holds_the_mass_and_a_slice_reads_the_density() {
    let (p, params) = freefall(4000, Lattice::Cubic, None, 1.0, 1.0).unwrap();
    let mut sim = Simulation::new(p, params, IntegratorState::START);
    sim.density().unwrap();
    let p = &sim.parts;
    let mass: f64 = p.mass.iter().sum();
    for pixels in [64, 200] {
        let img = render(
            p,
            &sim.params.eos,
            RenderQuantity::Density,
            View::Project { axis: 2 },
            [-1.5, 1.5, -1.5, 1.5],
            pixels,
            pixels,
        );
        let held = img.pixels.iter().sum::<f64>() * img.pixel_area();
        println!("{pixels}² pixels: column density integrates to {held:.6} of {mass:.6}");
        assert!((held / mass - 1.0).abs() < 0.01, "{held} vs {mass}");
    }
    // the centre of a slice through the sphere: the SPH density there
    let img = render(
        p,
        &sim.params.eos,
        RenderQuantity::Density,
        View::Slice {
            axis: 2,
            value: 0.0,
        },
        [-0.2, 0.2, -0.2, 0.2],
        16,
        16,
    );
    let centre: Vec<f64> = (0..p.len())
        .filter(|&i| (0..3).map(|d| p.pos[d][i].powi(2)).sum::<f64>() < 0.04)
        .map(|i| p.rho[i])
        .collect();
    let rho = centre.iter().sum::<f64>() / centre.len() as f64;
    let mean = img.pixels.iter().sum::<f64>() / img.pixels.len() as f64;
    println!("slice density {mean:.5}, particles {rho:.5}");
    assert!((mean / rho - 1.0).abs() < 0.02, "{mean} vs {rho}");
}

/// The collapse pipeline at its smallest: setup, a short run, `analyse` and every picture
/// of `figures collapse`; the column density of the cloud holds its mass (issue 6: within
/// 1 %).
#[test]
fn collapse_pictures_and_diagnostics_from_a_short_run() {
    use lodestar::analyse::{analyse_run, AnalyseOptions};
    use lodestar::setup::collapse::{collapse, CollapseOptions};
    let dir = tempfile::tempdir().unwrap();
    let (parts, params, summary) = collapse(&CollapseOptions {
        n_sphere: 1000,
        t_end_tff: 0.02,
        dt_out_tff: 0.01,
        ..CollapseOptions::default()
    })
    .unwrap();
    lodestar::setup::write_setup(dir.path(), parts, params, false).unwrap();
    lodestar::simulation::run(&dir.path().join("run.toml"), false, false).unwrap();
    let snaps = lodestar::snapshot::list_snapshots(dir.path()).unwrap();
    assert_eq!(snaps.len(), 3);
    let (rows, log) = analyse_run(
        dir.path(),
        &AnalyseOptions {
            v_threshold_kms: 1.0,
            disc_radius_au: 100.0,
            max_radius_au: 2000.0,
        },
    )
    .unwrap();
    assert_eq!(rows.len(), 3);
    let text = std::fs::read_to_string(log).unwrap();
    assert!(text.lines().count() == 3 + 3);
    // the header names every column of the rows, with the Phantom-style `.ev` reader
    let (names, values) = lodestar::evlog::read(&dir.path().join("outflow.txt")).unwrap();
    assert_eq!(values.len(), 3);
    assert!(values.iter().all(|v| v.len() == names.len()), "{names:?}");
    // in years: snapshots 0.01 t_ff apart
    assert!((rows[1].time - 0.01 * summary.t_ff_yr).abs() < 1e-6 * summary.t_ff_yr);
    assert_eq!(rows[2].n_sinks, 0);
    // the column density, in a frame that holds every kernel of the box, holds its mass
    let snap = lodestar::snapshot::read(&snaps[2].1).unwrap();
    let h_max = snap.parts.h.iter().copied().fold(0.0, f64::max);
    let half = snap.params.domain.max[0] + 2.0 * h_max;
    let out = dir.path().join("column.png");
    let held = lodestar::figures::render_snapshot(
        &snap,
        RenderQuantity::Density,
        View::Project { axis: 0 },
        Some(half),
        128,
        true,
        &out,
    )
    .unwrap();
    let mass: f64 = snap.parts.mass.iter().sum();
    println!("column density holds {held:.6} of {mass:.6} (code units)");
    assert!((held / mass - 1.0).abs() < 0.01, "{held} vs {mass}");
    // every quantity of the command-line contract (spec interface.md) draws a slice
    let slice = View::Slice {
        axis: 1,
        value: 0.0,
    };
    for name in [
        "density", "speed", "vz", "bfield", "current", "beta", "divb", "alpha", "alphab",
    ] {
        let quantity = <RenderQuantity as clap::ValueEnum>::from_str(name, false).unwrap();
        let out = dir.path().join(format!("{name}.png"));
        lodestar::figures::render_snapshot(&snap, quantity, slice, Some(2.0), 32, true, &out)
            .unwrap();
        assert_eq!(&std::fs::read(&out).unwrap()[1..4], b"PNG", "{name}");
    }
    // v_z of the infall takes both signs, which is why its pictures are linear
    let vz = render(
        &snap.parts,
        &snap.eos,
        RenderQuantity::Vz,
        slice,
        [-2.0, 2.0, -2.0, 2.0],
        32,
        32,
    );
    assert!(RenderQuantity::Vz.signed() && !RenderQuantity::Speed.signed());
    assert!(vz.pixels.iter().any(|&v| v < 0.0) && vz.pixels.iter().any(|&v| v > 0.0));
    let figs = lodestar::figures::collapse(
        &[dir.path().to_path_buf()],
        &[0.0, 0.02 * summary.t_ff_yr],
        600.0,
        4000.0,
        &dir.path().join("figs"),
    )
    .unwrap();
    assert_eq!(figs.len(), 7);
    for f in figs {
        let bytes = std::fs::read(&f).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{}", f.display());
    }
}

/// `lodestar scan` end to end at its smallest: two field angles, each set up, run and
/// analysed, then resumed (nothing left to do) by a second scan, with the comparison figures.
#[test]
fn scan_runs_each_angle_and_resumes() {
    use lodestar::analyse::AnalyseOptions;
    use lodestar::setup::collapse::CollapseOptions;
    let dir = tempfile::tempdir().unwrap();
    let base = CollapseOptions {
        n_sphere: 1000,
        t_end_tff: 0.01,
        dt_out_tff: 0.01,
        ..CollapseOptions::default()
    };
    let analyse = AnalyseOptions {
        v_threshold_kms: 1.0,
        disc_radius_au: 100.0,
        max_radius_au: 2000.0,
    };
    let thetas = [0.0, 90.0];
    for _ in 0..2 {
        let report =
            lodestar::scan::scan(dir.path(), &thetas, &base, &analyse, &[0.0, 244.0], false)
                .unwrap();
        assert_eq!(report.runs.len(), 2);
        assert_eq!(report.figures.len(), 7);
        for (theta, run, row) in &report.runs {
            assert_eq!(run, &lodestar::scan::run_dir(dir.path(), *theta));
            assert!(row.is_some());
            assert_eq!(lodestar::snapshot::list_snapshots(run).unwrap().len(), 2);
        }
    }
    // the field of each run follows its angle
    let snap = lodestar::snapshot::read(&lodestar::snapshot::snapshot_path(
        &lodestar::scan::run_dir(dir.path(), 90.0),
        0,
    ))
    .unwrap();
    assert!(snap.parts.bfield[2][0].abs() < 1e-12 * snap.parts.bfield[0][0].abs());
}
