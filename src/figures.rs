//! The paper's figures from run folders, and `lodestar render`'s framing and units.

use crate::error::{Error, Result};
use crate::evlog;
use crate::render::{
    draw, quantity_label, render, tick_label, value_range, Axes, Image, RenderQuantity, View,
};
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

/// Whether a snapshot's run has physical units (the collapse) or is dimensionless.
fn physical(snap: &Snapshot) -> bool {
    !snap.units.is_dimensionless()
}

/// The factor from code units to the unit a picture shows a quantity in, and that unit's
/// name: g/cm³ (g/cm² in projection), km/s, G, G/au for physical runs.
fn value_unit(snap: &Snapshot, quantity: RenderQuantity, view: View) -> (f64, &'static str) {
    let u = snap.units;
    if !physical(snap) {
        return (1.0, "");
    }
    match (quantity, view) {
        (RenderQuantity::Density, View::Slice { .. }) => (u.udens(), " [g/cm^3]"),
        (RenderQuantity::Density, View::Project { .. }) => {
            (u.umass / (u.udist * u.udist), " [g/cm^2]")
        }
        (RenderQuantity::Speed | RenderQuantity::Vz, _) => (u.uvel() / 1e5, " [km/s]"),
        (RenderQuantity::Bfield, _) => (u.umagfd(), " [G]"),
        (RenderQuantity::Current, _) => (u.umagfd() * AU_CM / u.udist, " [G/au]"),
        (
            RenderQuantity::PlasmaBeta
            | RenderQuantity::Divb
            | RenderQuantity::Alpha
            | RenderQuantity::Alphab,
            _,
        ) => (1.0, ""),
    }
}

/// A run's time as a title: in years for physical runs.
fn time_label(snap: &Snapshot) -> String {
    if physical(snap) {
        format!(
            "t = {:.0} yr",
            snap.state.time * snap.units.utime() / YEAR_S
        )
    } else {
        format!("t = {:.3}", snap.state.time)
    }
}

/// Lengths in au and times in years where the run has physical units, else code units.
fn axes_for(snap: &Snapshot, view: View, label: &str, log: bool) -> Axes {
    const NAMES: [&str; 3] = ["x", "y", "z"];
    let (across, up) = view.plane();
    let (unit, scale) = if physical(snap) {
        ("au".to_string(), AU_CM / snap.units.udist)
    } else {
        ("code units".to_string(), 1.0)
    };
    Axes {
        coordinates: (NAMES[across], NAMES[up]),
        unit,
        scale,
        title: format!("{} ({})", snap.problem, time_label(snap)),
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
    if quantity.magnetic() && !snap.parts.mhd {
        return Err(Error::Usage(format!(
            "--quantity {}: the snapshot has no magnetic field",
            quantity.name()
        )));
    }
    // a log scale would hide the negative half of a signed quantity
    let log = log && !quantity.signed();
    let mut img = render(
        &snap.parts,
        &snap.eos,
        quantity,
        view,
        frame(snap, view, half_width),
        pixels,
        pixels,
    );
    let held = img.pixels.iter().sum::<f64>() * img.pixel_area();
    let (factor, unit) = value_unit(snap, quantity, view);
    img.pixels.iter_mut().for_each(|v| *v *= factor);
    let label = format!("{}{unit}", quantity_label(quantity, view));
    let axes = axes_for(snap, view, &label, log);
    crate::render::write_png(out, &img, &axes)?;
    Ok(held)
}

/// The snapshot of `dir` closest in time to `t` (code units).
fn snapshot_near(dir: &Path, t: f64) -> Result<Snapshot> {
    let mut best: Option<(f64, PathBuf)> = None;
    for (_, path) in list_snapshots(dir)? {
        let time = snapshot::read_time(&path)?;
        if best
            .as_ref()
            .is_none_or(|b| (time - t).abs() < (b.0 - t).abs())
        {
            best = Some((time, path));
        }
    }
    let (_, path) =
        best.ok_or_else(|| Error::Usage(format!("no snapshot in {}", dir.display())))?;
    snapshot::read(&path)
}

/// Figs 1 and 2 of the paper from cylinder runs (one per formalism): density cross-sections
/// in the x–y plane (and in the x–z plane) at `times` (one row per run, one shared log colour
/// scale), and total energy and |linear momentum| against time. Returns the PNGs written.
pub fn cylinder(runs: &[PathBuf], times: &[f64], out: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let mut written = Vec::new();
    // the paper's x–y plane, and the x–z plane, where gas thrown off the ring's upper and
    // lower edges shows
    for (axis, name) in [(2, "fig1_density.png"), (1, "fig1_density_xz.png")] {
        let path = out.join(name);
        density_panels(runs, times, View::Slice { axis, value: 0.0 }, &path)?;
        written.push(path);
    }
    // the standard run's energy climbs by orders of magnitude once it blows up: its curves
    // end at E_tot = +|E_0|
    let fig2 = out.join("fig2_energy_momentum.png");
    energy_momentum(runs, Some(1.0), &fig2)?;
    written.push(fig2);
    Ok(written)
}

/// Density on `view` within ±4 for each run (rows) at each time (columns), on one colour scale.
fn density_panels(runs: &[PathBuf], times: &[f64], view: View, path: &Path) -> Result<()> {
    let extent = [-4.0, 4.0, -4.0, 4.0];
    let mut panels: Vec<(Image, Axes)> = Vec::new();
    for dir in runs {
        let params = crate::params::RunParams::load(&dir.join("run.toml"))?;
        let formalism = params.mhd.map_or("hydro", |m| m.formalism.name());
        for &t in times {
            let snap = snapshot_near(dir, t)?;
            let img = render(
                &snap.parts,
                &snap.eos,
                RenderQuantity::Density,
                view,
                extent,
                200,
                200,
            );
            let mut axes = axes_for(&snap, view, "density", true);
            axes.title = format!("{formalism}, t = {:.2}", snap.state.time);
            panels.push((img, axes));
        }
    }
    // one colour scale for every panel: up to the densest, and three decades deep, or deeper
    // (five at most) where a panel's typical gas lies lower: the uniform cylinder at t = 0
    // sits 2.3 decades below the clumps that form later
    let top = panels
        .iter()
        .map(|(img, _)| value_range(img, true).1)
        .fold(f64::NEG_INFINITY, f64::max);
    let typical = panels
        .iter()
        .filter_map(|(img, _)| median_log(img))
        .fold(f64::INFINITY, f64::min);
    let range = ((top - 3.0).min(typical - 0.5).max(top - 5.0), top);
    let (cols, rows) = (times.len().max(1), runs.len().max(1));
    write_figure(path, (380 * cols as u32, 330 * rows as u32), |root| {
        for (area, (img, axes)) in root.split_evenly((rows, cols)).iter().zip(&mut panels) {
            axes.range = Some(range);
            draw(area, img, axes)?;
        }
        Ok(())
    })
}

/// The median of log10 of an image's positive pixels (`None` if it has none).
fn median_log(img: &Image) -> Option<f64> {
    let mut v: Vec<f64> = img
        .pixels
        .iter()
        .filter(|&&x| x > 0.0)
        .map(|x| x.log10())
        .collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// The paper's collapse figures from runs of `setup collapse` (one per angle or formalism),
/// at `times_yr`: column density seen edge-on (along x and along y, Figs 3, 5, 6), a
/// cross-section of the speed in the x–z plane (Figs 7, 8), v_z against z (Fig. 4) at the
/// last time, sink mass against time from just before the first sink (Fig. 13), where the
/// sink's accreted gas came from over its first `accretion_years` (Fig. 14), and energy and
/// momentum against time (Fig. 2). Frames are ±`half_width_au`. Returns the PNGs written.
pub fn collapse(
    runs: &[PathBuf],
    times_yr: &[f64],
    half_width_au: f64,
    accretion_years: f64,
    out: &Path,
) -> Result<Vec<PathBuf>> {
    if runs.is_empty() || times_yr.is_empty() || half_width_au.is_nan() || half_width_au <= 0.0 {
        return Err(Error::Usage(
            "figures collapse: need --runs, --times-yr and a positive --half-width-au".into(),
        ));
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    // each run's label and units, from its run.toml: its folder's name, or the whole path
    // where two runs' folders share a name
    let folder = |dir: &Path| dir.file_name().map(|n| n.to_string_lossy().into_owned());
    let names_unique = runs.iter().all(|d| {
        folder(d).is_some() && runs.iter().filter(|e| folder(e) == folder(d)).count() == 1
    });
    let run_info = |dir: &Path| -> Result<(String, crate::units::Units)> {
        let prm = crate::params::RunParams::load(&dir.join("run.toml"))?;
        let formalism = prm.mhd.map_or("hydro", |m| m.formalism.name());
        let name = match folder(dir) {
            Some(name) if names_unique => name,
            _ => dir.display().to_string(),
        };
        Ok((format!("{name} ({formalism})"), prm.units))
    };
    let mut written = Vec::new();
    // maps: rows are runs, columns times
    let mut column = Vec::new();
    let mut column_y = Vec::new();
    let mut speed = Vec::new();
    let mut last = Vec::new();
    for dir in runs {
        let (name, units) = run_info(dir)?;
        for (k, &t_yr) in times_yr.iter().enumerate() {
            let snap = snapshot_near(dir, t_yr * YEAR_S / units.utime())?;
            let w = half_width_au * AU_CM / snap.units.udist;
            let extent = [-w, w, -w, w];
            for (quantity, view, list) in [
                (
                    RenderQuantity::Density,
                    View::Project { axis: 0 },
                    &mut column,
                ),
                // across the plane of a misaligned field (x–z), where along x hides its tilt
                (
                    RenderQuantity::Density,
                    View::Project { axis: 1 },
                    &mut column_y,
                ),
                (
                    RenderQuantity::Speed,
                    View::Slice {
                        axis: 1,
                        value: 0.0,
                    },
                    &mut speed,
                ),
            ] {
                let mut img = render(&snap.parts, &snap.eos, quantity, view, extent, 240, 240);
                let (factor, unit) = value_unit(&snap, quantity, view);
                img.pixels.iter_mut().for_each(|v| *v *= factor);
                let log = quantity == RenderQuantity::Density;
                let mut axes = axes_for(
                    &snap,
                    view,
                    &format!("{}{unit}", quantity_label(quantity, view)),
                    log,
                );
                axes.title = format!("{name}, {}", time_label(&snap));
                list.push((img, axes));
            }
            if k + 1 == times_yr.len() {
                last.push((name.clone(), snap));
            }
        }
    }
    let (cols, rows) = (times_yr.len(), runs.len());
    for (panels, file, log) in [
        (&mut column, "fig3_column_density.png", true),
        (&mut column_y, "fig3_column_density_y.png", true),
        (&mut speed, "fig7_speed_xz.png", false),
    ] {
        // one colour scale: up to the largest value, four decades deep in log
        let range = panels
            .iter()
            .map(|(img, _)| value_range(img, log))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |a, r| {
                (a.0.min(r.0), a.1.max(r.1))
            });
        let range = if log {
            (range.0.max(range.1 - 4.0), range.1)
        } else {
            range
        };
        let path = out.join(file);
        write_figure(&path, (400 * cols as u32, 350 * rows as u32), |root| {
            for (area, (img, axes)) in root
                .split_evenly((rows, cols))
                .iter()
                .zip(panels.iter_mut())
            {
                axes.range = Some(range);
                draw(area, img, axes)?;
            }
            Ok(())
        })?;
        written.push(path);
    }
    // Fig. 4: v_z against z near the axis (cylindrical radius < half the frame)
    let vz: Vec<Series> = last
        .iter()
        .map(|(name, snap)| {
            let u = snap.units;
            let (l, v) = (u.udist / AU_CM, u.uvel() / 1e5);
            let p = &snap.parts;
            let r_max = 0.5 * half_width_au / l;
            let pts = (0..p.len())
                .filter(|&i| p.pos[0][i].hypot(p.pos[1][i]) < r_max)
                .filter(|&i| p.pos[2][i].abs() * l < half_width_au)
                .map(|i| (p.pos[2][i] * l, p.vel[2][i] * v))
                .collect();
            (format!("{name}, {}", time_label(snap)), pts)
        })
        .collect();
    let fig4 = out.join("fig4_vz_z.png");
    write_figure(&fig4, (900, 520), |root| {
        chart(
            root,
            "v_z against z (R < half the frame)",
            "z [au]",
            "v_z [km/s]",
            &vz,
            Marks::Points,
        )
    })?;
    written.push(fig4);
    // Fig. 13: sink mass against time
    let mut masses: Vec<Series> = Vec::new();
    let mut origins = Vec::new();
    for dir in runs {
        let (name, units) = run_info(dir)?;
        let (t_unit, m_unit) = (
            units.utime() / YEAR_S,
            units.umass / crate::units::SOLAR_MASS_G,
        );
        let c = ev_columns(dir, "evolution.ev", &["time", "msink_total"])?;
        masses.push((
            name.clone(),
            (0..c[0].len())
                .map(|k| (c[0][k] * t_unit, c[1][k] * m_unit))
                .collect(),
        ));
        // Fig. 14: latitude and longitude (about the rotation axis z) of the gas accreted
        // within `accretion_years` of the first accretion
        let a = ev_columns(dir, "accretion.ev", &["time", "dx", "dy", "dz"])?;
        let t0 = a[0].first().copied().unwrap_or(0.0);
        let pts = (0..a[0].len())
            .filter(|&k| (a[0][k] - t0) * t_unit <= accretion_years)
            .map(|k| {
                let (x, y, z) = (a[1][k], a[2][k], a[3][k]);
                let lat = z.atan2(x.hypot(y)).to_degrees();
                (y.atan2(x).to_degrees(), lat)
            })
            .collect();
        origins.push((name, pts));
    }
    // from a little before the first sink forms (the paper's Fig. 13), where one has
    let first_sink = masses
        .iter()
        .filter_map(|(_, pts)| pts.iter().find(|p| p.1 > 0.0).map(|p| p.0))
        .fold(f64::INFINITY, f64::min);
    let t_last = masses
        .iter()
        .filter_map(|(_, pts)| pts.last().map(|p| p.0))
        .fold(f64::NEG_INFINITY, f64::max);
    if first_sink < t_last {
        let start = first_sink - 0.1 * (t_last - first_sink);
        for (_, pts) in &mut masses {
            pts.retain(|p| p.0 >= start);
        }
    }
    let fig13 = out.join("fig13_sink_mass.png");
    write_figure(&fig13, (900, 520), |root| {
        chart(
            root,
            "sink mass",
            "t [yr]",
            "M_sink [M_sun]",
            &masses,
            Marks::Lines,
        )
    })?;
    written.push(fig13);
    let fig14 = out.join("fig14_accretion_map.png");
    write_figure(&fig14, (520 * runs.len() as u32, 320), |root| {
        for (area, s) in root.split_evenly((1, runs.len())).iter().zip(&origins) {
            chart(
                area,
                &format!("{}: first {accretion_years:.0} yr of accretion", s.0),
                "longitude [deg]",
                "latitude [deg]",
                std::slice::from_ref(s),
                Marks::Points,
            )?;
        }
        Ok(())
    })?;
    written.push(fig14);
    let fig2 = out.join("fig2_energy_momentum.png");
    energy_momentum(runs, None, &fig2)?;
    written.push(fig2);
    Ok(written)
}

/// A column of `DIR/NAME.ev` by name, with the rows.
fn ev_columns(dir: &Path, name: &str, wanted: &[&str]) -> Result<Vec<Vec<f64>>> {
    let path = dir.join(name);
    let (names, rows) = evlog::read(&path)?;
    let index: Vec<usize> = wanted
        .iter()
        .map(|w| {
            names
                .iter()
                .position(|c| c == w)
                .ok_or_else(|| Error::Usage(format!("{} lacks the column {w}", path.display())))
        })
        .collect::<Result<_>>()?;
    Ok(index
        .iter()
        .map(|&k| rows.iter().map(|r| r[k]).collect())
        .collect())
}

/// Fig. 2 of the paper: total energy and |linear momentum| against time, one curve per run.
/// With `ceiling` = k, a run's curves end where its energy first reaches k times the largest
/// |E_tot(0)| of the runs: a run that blows up would otherwise squash the others flat.
pub fn energy_momentum(runs: &[PathBuf], ceiling: Option<f64>, path: &Path) -> Result<()> {
    let columns = runs
        .iter()
        .map(|dir| ev_columns(dir, "evolution.ev", &["time", "etot", "px", "py", "pz"]))
        .collect::<Result<Vec<_>>>()?;
    let e0 = columns
        .iter()
        .filter_map(|c| c[1].first())
        .fold(0.0f64, |m, e| m.max(e.abs()));
    let top = ceiling.map_or(f64::INFINITY, |k| k * e0);
    let mut energy = Vec::new();
    let mut momentum = Vec::new();
    for (dir, c) in runs.iter().zip(&columns) {
        let label = dir.display().to_string();
        let (kept, crossing) = below_ceiling(&c[0], &c[1], top);
        let mut e: Vec<(f64, f64)> = (0..kept).map(|k| (c[0][k], c[1][k])).collect();
        e.extend(crossing);
        energy.push((label.clone(), e));
        let p = (0..kept)
            .map(|k| {
                (
                    c[0][k],
                    (c[2][k].powi(2) + c[3][k].powi(2) + c[4][k].powi(2)).sqrt(),
                )
            })
            .collect();
        momentum.push((label, p));
    }
    write_figure(path, (900, 420), |root| {
        let halves = root.split_evenly((1, 2));
        chart(&halves[0], "total energy", "t", "", &energy, Marks::Lines)?;
        chart(
            &halves[1],
            "|linear momentum|",
            "t",
            "",
            &momentum,
            Marks::Lines,
        )
    })
}

/// How many samples of `y(x)` come before it first passes `top`, and where it crosses
/// `top` (interpolated linearly) if it does after the first sample.
fn below_ceiling(x: &[f64], y: &[f64], top: f64) -> (usize, Option<(f64, f64)>) {
    let kept = y.iter().take_while(|&&v| v <= top).count();
    let crossing = (kept > 0 && kept < y.len()).then(|| {
        let (x_a, y_a, x_b, y_b) = (x[kept - 1], y[kept - 1], x[kept], y[kept]);
        (x_a + (x_b - x_a) * (top - y_a) / (y_b - y_a), top)
    });
    (kept, crossing)
}

/// How a chart draws its series.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Marks {
    Lines,
    Points,
}

/// One labelled series of (x, y) points.
type Series = (String, Vec<(f64, f64)>);

/// A chart of `series` on `area`, axes fitted to the data.
fn chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    caption: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[Series],
    marks: Marks,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let all = series.iter().flat_map(|s| s.1.iter());
    let (x0, x1, y0, y1) = all.fold(
        (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ),
        |(a, b, c, d), p| (a.min(p.0), b.max(p.0), c.min(p.1), d.max(p.1)),
    );
    let (x0, x1, y0, y1) = if x0.is_finite() {
        (x0, x1, y0, y1)
    } else {
        (0.0, 1.0, 0.0, 1.0)
    };
    let pad = 0.05 * (y1 - y0).abs().max(1e-12);
    let mut c = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1.max(x0 + 1e-12), y0 - pad..y1 + pad)
        .map_err(draw_err)?;
    let y_step = (y1 - y0 + 2.0 * pad) / 10.0;
    c.configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .y_label_formatter(&|v| tick_label(*v, y_step))
        .draw()
        .map_err(draw_err)?;
    for (j, s) in series.iter().enumerate() {
        let colour = Palette99::pick(j).to_rgba();
        let drawn = match marks {
            Marks::Lines => c
                .draw_series(LineSeries::new(s.1.iter().copied(), colour.stroke_width(2)))
                .map_err(draw_err)?,
            Marks::Points => c
                .draw_series(
                    s.1.iter()
                        .map(|&q| Circle::new(q, 1, colour.mix(0.4).filled())),
                )
                .map_err(draw_err)?,
        };
        drawn
            .label(s.0.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(3)));
    }
    c.configure_series_labels()
        .position(emptiest_corner(series, (x0, x1), (y0 - pad, y1 + pad)))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(draw_err)?;
    Ok(())
}

/// The corner of the plot (x in `xs`, y in `ys`) that the fewest points of `series` fall in
/// (a third of the width by a third of the height), for the legend.
fn emptiest_corner(series: &[Series], xs: (f64, f64), ys: (f64, f64)) -> SeriesLabelPosition {
    let (wx, wy) = ((xs.1 - xs.0) / 3.0, (ys.1 - ys.0) / 3.0);
    let corners = [
        (SeriesLabelPosition::UpperRight, xs.1 - wx, ys.1 - wy),
        (SeriesLabelPosition::UpperLeft, xs.0, ys.1 - wy),
        (SeriesLabelPosition::LowerRight, xs.1 - wx, ys.0),
        (SeriesLabelPosition::LowerLeft, xs.0, ys.0),
    ];
    let count = |x0: f64, y0: f64| {
        series
            .iter()
            .flat_map(|s| s.1.iter())
            .filter(|p| (x0..=x0 + wx).contains(&p.0) && (y0..=y0 + wy).contains(&p.1))
            .count()
    };
    corners
        .into_iter()
        .min_by_key(|&(_, x0, y0)| count(x0, y0))
        .map_or(SeriesLabelPosition::UpperRight, |c| c.0)
}

/// Draws into `path` through a temporary file, so the PNG appears complete or not at all.
fn write_figure(
    path: &Path,
    size: (u32, u32),
    paint: impl FnOnce(&DrawingArea<BitMapBackend, plotters::coord::Shift>) -> Result<()>,
) -> Result<()> {
    let tmp = path.with_extension("partial.png");
    let result = (|| {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        paint(&root)?;
        root.present().map_err(draw_err)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

fn draw_err<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> Error {
    Error::Usage(format!("drawing failed: {e}"))
}

#[cfg(test)]
mod tests {
    use super::below_ceiling;

    #[test]
    fn a_curve_ends_where_it_first_reaches_the_ceiling() {
        let (t, e) = ([0.0, 1.0, 2.0, 3.0, 4.0], [-2.0, -1.0, 1.0, 3.0, 1.0]);
        assert_eq!(below_ceiling(&t, &e, 2.0), (3, Some((2.5, 2.0))));
        assert_eq!(below_ceiling(&t, &e, f64::INFINITY), (5, None));
        assert_eq!(below_ceiling(&t, &e, -3.0), (0, None));
    }
}
