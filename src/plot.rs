//! Pictures: particle profiles along an axis (with the exact solution where one exists).

use crate::analysis::riemann;
use crate::eos::pressure_sound_speed;
use crate::error::{Error, Result};
use crate::snapshot::Snapshot;
use crate::units::{AU_CM, YEAR_S};
use plotters::prelude::*;
use std::path::Path;

/// Quantities a profile can show.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ProfileQuantity {
    Density,
    Pressure,
    Vx,
    Vz,
    /// |v|
    Speed,
    U,
}

/// The coordinate a profile is plotted against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Coordinate {
    X,
    Y,
    Z,
    /// distance from the origin
    R,
}

impl ProfileQuantity {
    fn label(&self) -> &'static str {
        match self {
            ProfileQuantity::Density => "density",
            ProfileQuantity::Pressure => "pressure",
            ProfileQuantity::Vx => "v_x",
            ProfileQuantity::Vz => "v_z",
            ProfileQuantity::Speed => "|v|",
            ProfileQuantity::U => "specific internal energy",
        }
    }
}

/// Plots `quantity` against a coordinate for every particle (in au, km/s, g/cm³ and years
/// for physical runs, so v_z against z is the paper's Fig. 4); for a Sod snapshot against x
/// also the exact solution. The PNG appears complete or not at all.
pub fn profile(
    snap: &Snapshot,
    quantity: ProfileQuantity,
    against: Coordinate,
    out: &Path,
) -> Result<()> {
    let p = &snap.parts;
    let eos = snap.eos;
    let gamma = eos.gamma;
    let u = snap.units;
    let physical = !u.is_dimensionless();
    let (length, speed, dens, time) = if physical {
        (
            u.udist / AU_CM,
            u.uvel() / 1e5,
            u.udens(),
            u.utime() / YEAR_S,
        )
    } else {
        (1.0, 1.0, 1.0, 1.0)
    };
    let (value_scale, value_unit) = match quantity {
        ProfileQuantity::Density if physical => (dens, " [g/cm^3]"),
        ProfileQuantity::Vx | ProfileQuantity::Vz | ProfileQuantity::Speed if physical => {
            (speed, " [km/s]")
        }
        ProfileQuantity::Pressure | ProfileQuantity::U if physical => (1.0, " [code units]"),
        _ => (1.0, ""),
    };
    let value = |i: usize| {
        value_scale
            * match quantity {
                ProfileQuantity::Density => p.rho[i],
                ProfileQuantity::Pressure => pressure_sound_speed(&eos, p.rho[i], p.u[i]).0,
                ProfileQuantity::Vx => p.vel[0][i],
                ProfileQuantity::Vz => p.vel[2][i],
                ProfileQuantity::Speed => (0..3).map(|d| p.vel[d][i].powi(2)).sum::<f64>().sqrt(),
                ProfileQuantity::U => p.u[i],
            }
    };
    let coordinate = |i: usize| {
        length
            * match against {
                Coordinate::X => p.pos[0][i],
                Coordinate::Y => p.pos[1][i],
                Coordinate::Z => p.pos[2][i],
                Coordinate::R => (0..3).map(|d| p.pos[d][i].powi(2)).sum::<f64>().sqrt(),
            }
    };
    let coordinate_name = format!(
        "{}{}",
        match against {
            Coordinate::X => "x",
            Coordinate::Y => "y",
            Coordinate::Z => "z",
            Coordinate::R => "r",
        },
        if physical { " [au]" } else { "" }
    );
    let pts: Vec<(f64, f64)> = (0..p.len()).map(|i| (coordinate(i), value(i))).collect();
    if pts.is_empty() {
        return Err(Error::Usage("the snapshot holds no gas to plot".into()));
    }
    let (xmin, xmax) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, q| {
        (a.0.min(q.0), a.1.max(q.0))
    });
    let (ymin, ymax) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, q| {
        (a.0.min(q.1), a.1.max(q.1))
    });
    let pad = 0.08 * (ymax - ymin).max(1e-12);
    let exact: Option<Vec<(f64, f64)>> =
        (snap.problem == "sod" && snap.state.time > 0.0 && against == Coordinate::X).then(|| {
            let r = riemann::sod(gamma);
            let t = snap.state.time;
            (0..=2000)
                .map(|k| {
                    let x = xmin + (xmax - xmin) * k as f64 / 2000.0;
                    // the tube's interface is at x = 0; the mirrored one at ±1 is outside |x| < 0.6
                    let s = r.sample(x / t);
                    let y = match quantity {
                        ProfileQuantity::Density => s.rho,
                        ProfileQuantity::Pressure => s.p,
                        ProfileQuantity::Vx => s.v,
                        ProfileQuantity::Vz => 0.0,
                        ProfileQuantity::Speed => s.v.abs(),
                        ProfileQuantity::U => s.p / ((gamma - 1.0) * s.rho),
                    };
                    (x, y)
                })
                .collect()
        });
    let tmp = out.with_extension("partial.png");
    let time_text = if physical {
        format!("{:.0} yr", snap.state.time * time)
    } else {
        format!("{:.4}", snap.state.time)
    };
    let y_desc = format!("{}{value_unit}", quantity.label());
    let draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(&tmp, (1000, 640)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("{}: {} at t = {time_text}", snap.problem, quantity.label()),
                ("sans-serif", 26),
            )
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(70)
            .build_cartesian_2d(xmin..xmax, (ymin - pad)..(ymax + pad))?;
        chart
            .configure_mesh()
            .x_desc(coordinate_name.as_str())
            .y_desc(y_desc.as_str())
            .label_style(("sans-serif", 18))
            .draw()?;
        chart
            .draw_series(
                pts.iter()
                    .map(|&q| Circle::new(q, 1, BLUE.mix(0.3).filled())),
            )?
            .label(format!("Lodestar ({} particles)", p.len()))
            .legend(|(x, y)| Circle::new((x + 10, y), 4, BLUE.filled()));
        if let Some(ex) = &exact {
            chart
                .draw_series(LineSeries::new(ex.iter().cloned(), RED.stroke_width(2)))?
                .label("exact Riemann solution")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 18))
            .draw()?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::Usage(format!("cannot draw {}: {e}", out.display()))
    })?;
    std::fs::rename(&tmp, out).map_err(|e| Error::io(out, e))
}
