//! The paper's figures from run folders, and `lodestar render`'s framing and units.

use crate::error::{Error, Result};
use crate::evlog;
use crate::render::{draw, quantity_label, render, value_range, Axes, Image, RenderQuantity, View};
use crate::snapshot::{self, list_snapshots, Snapshot};
use crate::units::{AU_CM, YEAR_S};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// `--project AXIS` or `--slice AXIS=VALUE` (default: the slice z = 0).
pub fn parse_view(project: Option<&str>, slice: Option<&str>) -> Result<View> {
    let axis = |s: &str| match s.trim() {
        "x" => Ok(0),
        "y" => Ok(1),
        "z" => Ok(2),
        other => Err(Error::Usage(format!(
            "unknown axis `{other}`: use x, y or z"
        ))),
    };
    match (project, slice) {
        (Some(a), None) => Ok(View::Project { axis: axis(a)? }),
        (None, Some(s)) => {
            let (a, v) = s.split_once('=').ok_or_else(|| {
                Error::Usage(format!("--slice `{s}`: expected AXIS=VALUE, e.g. z=0"))
            })?;
            let value = v
                .trim()
                .parse()
                .map_err(|_| Error::Usage(format!("--slice `{s}`: `{v}` is not a number")))?;
            Ok(View::Slice {
                axis: axis(a)?,
                value,
            })
        }
        (None, None) => Ok(View::Slice {
            axis: 2,
            value: 0.0,
        }),
        (Some(_), Some(_)) => Err(Error::Usage(
            "give either --project or --slice, not both".into(),
        )),
    }
}

/// Lengths in au and times in years where the run has physical units, else code units.
fn axes_for(snap: &Snapshot, label: &str, log: bool) -> Axes {
    let physical = snap.units.udist != 1.0;
    let (unit, scale) = if physical {
        ("au".to_string(), AU_CM / snap.units.udist)
    } else {
        ("code units".to_string(), 1.0)
    };
    let time = if physical {
        format!(
            "t = {:.0} yr",
            snap.state.time * snap.units.utime() / YEAR_S
        )
    } else {
        format!("t = {:.3}", snap.state.time)
    };
    Axes {
        unit,
        scale,
        title: format!("{} ({})", snap.problem, time),
        colour_label: if log {
            format!("log10 {label}")
        } else {
            label.to_string()
        },
        range: None,
        log,
    }
}

/// The square frame: ±half_width about the origin, or the particles' extent in the plane.
fn frame(snap: &Snapshot, view: View, half_width: Option<f64>) -> [f64; 4] {
    if let Some(w) = half_width {
        return [-w, w, -w, w];
    }
    let p = &snap.parts;
    let axis = match view {
        View::Project { axis } | View::Slice { axis, .. } => axis,
    };
    let w = (0..3)
        .filter(|&d| d != axis)
        .flat_map(|d| p.pos[d].iter().map(|x| x.abs()))
        .fold(0.0f64, f64::max)
        .max(1e-30);
    [-w, w, -w, w]
}

/// `lodestar render`: one picture into `out`; returns the mass the image holds (for
/// densities: Σ pixels × pixel area, the column density's integral in projection).
pub fn render_snapshot(
    snap: &Snapshot,
    quantity: RenderQuantity,
    view: View,
    half_width: Option<f64>,
    pixels: usize,
    log: bool,
    out: &Path,
) -> Result<f64> {
    if !(16..=4096).contains(&pixels) {
        return Err(Error::Usage(format!(
            "--pixels {pixels}: choose between 16 and 4096"
        )));
    }
    let img = render(
        &snap.parts,
        quantity,
        view,
        frame(snap, view, half_width),
        pixels,
        pixels,
    );
    let axes = axes_for(snap, quantity_label(quantity, view), log);
    crate::render::write_png(out, &img, &axes)?;
    Ok(img.pixels.iter().sum::<f64>() * img.pixel_area())
}

/// The snapshot of `dir` closest in time to `t`.
fn snapshot_near(dir: &Path, t: f64) -> Result<Snapshot> {
    let mut best: Option<Snapshot> = None;
    for (_, path) in list_snapshots(dir)? {
        let s = snapshot::read(&path)?;
        if best
            .as_ref()
            .is_none_or(|b| (s.state.time - t).abs() < (b.state.time - t).abs())
        {
            best = Some(s);
        }
    }
    best.ok_or_else(|| Error::Usage(format!("no snapshot in {}", dir.display())))
}

/// Figs 1 and 2 of the paper from cylinder runs (one per formalism): density cross-sections
/// in the x–y plane at `times` (one row per run, one shared log colour scale), and total
/// energy and |linear momentum| against time. Returns the PNGs written.
pub fn cylinder(runs: &[PathBuf], times: &[f64], out: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let view = View::Slice {
        axis: 2,
        value: 0.0,
    };
    let extent = [-4.0, 4.0, -4.0, 4.0];
    let mut panels: Vec<(Image, Axes)> = Vec::new();
    for dir in runs {
        let params = crate::params::RunParams::load(&dir.join("run.toml"))?;
        let formalism = params
            .mhd
            .map_or("hydro".to_string(), |m| format!("{:?}", m.formalism));
        for &t in times {
            let snap = snapshot_near(dir, t)?;
            let img = render(&snap.parts, RenderQuantity::Density, view, extent, 200, 200);
            let mut axes = axes_for(&snap, "density", true);
            axes.title = format!("{formalism}, t = {:.2}", snap.state.time);
            panels.push((img, axes));
        }
    }
    // one colour scale for every panel: up to the densest, three decades deep at most
    let range = panels
        .iter()
        .map(|(img, _)| value_range(img, true))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, r| {
            (a.0.min(r.0), a.1.max(r.1))
        });
    let range = (range.0.max(range.1 - 3.0), range.1);
    let fig1 = out.join("fig1_density.png");
    {
        let (cols, rows) = (times.len().max(1), runs.len().max(1));
        let root =
            BitMapBackend::new(&fig1, (380 * cols as u32, 330 * rows as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        for (area, (img, axes)) in root.split_evenly((rows, cols)).iter().zip(&mut panels) {
            axes.range = Some(range);
            draw(area, img, axes)?;
        }
        root.present().map_err(draw_err)?;
    }
    // Fig. 2: total energy and |P| against time
    let fig2 = out.join("fig2_energy_momentum.png");
    let mut series = Vec::new();
    for dir in runs {
        let (names, rows) = evlog::read(&dir.join("evolution.ev"))?;
        let col = |n: &str| {
            names
                .iter()
                .position(|c| c == n)
                .ok_or_else(|| Error::Usage(format!("evolution.ev lacks column {n}")))
        };
        let (t, e, px, py, pz) = (
            col("time")?,
            col("etot")?,
            col("px")?,
            col("py")?,
            col("pz")?,
        );
        let energy: Vec<(f64, f64)> = rows.iter().map(|r| (r[t], r[e])).collect();
        let momentum: Vec<(f64, f64)> = rows
            .iter()
            .map(|r| (r[t], (r[px].powi(2) + r[py].powi(2) + r[pz].powi(2)).sqrt()))
            .collect();
        series.push((dir.display().to_string(), energy, momentum));
    }
    {
        let root = BitMapBackend::new(&fig2, (900, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let halves = root.split_evenly((1, 2));
        for (k, area) in halves.iter().enumerate() {
            let pick = |s: &RunCurves| {
                if k == 0 {
                    s.1.clone()
                } else {
                    s.2.clone()
                }
            };
            let all: Vec<(f64, f64)> = series.iter().flat_map(pick).collect();
            let (t0, t1) = all
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p.0), b.max(p.0))
                });
            let (y0, y1) = all
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p.1), b.max(p.1))
                });
            let pad = 0.05 * (y1 - y0).abs().max(1e-12);
            let mut chart = ChartBuilder::on(area)
                .caption(
                    if k == 0 {
                        "total energy"
                    } else {
                        "|linear momentum|"
                    },
                    ("sans-serif", 16),
                )
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(64)
                .build_cartesian_2d(t0..t1.max(t0 + 1e-12), y0 - pad..y1 + pad)
                .map_err(draw_err)?;
            chart
                .configure_mesh()
                .x_desc("t")
                .y_label_formatter(&|v| format!("{v:.3e}"))
                .draw()
                .map_err(draw_err)?;
            for (j, s) in series.iter().enumerate() {
                let colour = Palette99::pick(j).to_rgba();
                chart
                    .draw_series(LineSeries::new(pick(s), colour.stroke_width(2)))
                    .map_err(draw_err)?
                    .label(s.0.clone())
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(draw_err)?;
        }
        root.present().map_err(draw_err)?;
    }
    Ok(vec![fig1, fig2])
}

/// A run's label and its (t, E_tot) and (t, |P|) curves.
type RunCurves = (String, Vec<(f64, f64)>, Vec<(f64, f64)>);

fn draw_err<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> Error {
    Error::Usage(format!("drawing failed: {e}"))
}
