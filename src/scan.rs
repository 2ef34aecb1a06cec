//! `lodestar scan`: the collapse at several field angles (paper §5), one run folder per
//! angle, each resumed where a previous scan left it, then the outflow diagnostics of every
//! run and the comparison figures (Figs 2–4, 7, 13, 14).

use crate::analyse::{analyse_run, AnalyseOptions, Row};
use crate::error::{Error, Result};
use crate::setup::collapse::{collapse, CollapseOptions};
use crate::setup::write_setup;
use crate::simulation;
use crate::snapshot::list_snapshots;
use std::path::{Path, PathBuf};

/// What a scan did: each angle's folder and its last diagnostics row, and the figures.
pub struct ScanReport {
    pub runs: Vec<(f64, PathBuf, Option<Row>)>,
    pub figures: Vec<PathBuf>,
}

/// The folder of angle `theta` in `out`.
pub fn run_dir(out: &Path, theta: f64) -> PathBuf {
    out.join(format!("theta_{theta:05.1}"))
}

/// Sets up (or resumes) and runs the collapse at each of `thetas` with the other options
/// of `base`, then analyses and draws them together at `times_yr`.
pub fn scan(
    out: &Path,
    thetas: &[f64],
    base: &CollapseOptions,
    analyse: &AnalyseOptions,
    times_yr: &[f64],
    verbose: bool,
) -> Result<ScanReport> {
    if thetas.is_empty() {
        return Err(Error::Usage("--theta: give at least one angle".into()));
    }
    let mut runs = Vec::new();
    for &theta in thetas {
        let dir = run_dir(out, theta);
        let resume = dir.join("run.toml").exists() && !list_snapshots(&dir)?.is_empty();
        if !resume {
            let (parts, params, summary) = collapse(&CollapseOptions {
                theta_deg: theta,
                ..*base
            })?;
            if verbose {
                println!("theta = {theta} deg: {summary}");
            }
            write_setup(&dir, parts, params, false)?;
        }
        if verbose {
            println!(
                "theta = {theta} deg: {} {}",
                if resume { "resuming" } else { "running" },
                dir.display()
            );
        }
        simulation::run(&dir.join("run.toml"), resume, verbose)?;
        let (rows, _) = analyse_run(&dir, analyse)?;
        runs.push((theta, dir, rows.last().copied()));
    }
    let dirs: Vec<PathBuf> = runs.iter().map(|r| r.1.clone()).collect();
    let figures = crate::figures::collapse(&dirs, times_yr, 600.0, 4000.0, &out.join("figures"))?;
    Ok(ScanReport { runs, figures })
}
