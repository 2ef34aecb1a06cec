//! Pictures: particle profiles along an axis (with the exact solution where one exists).

use crate::analysis::riemann;
use crate::eos::pressure_sound_speed;
use crate::error::{Error, Result};
use crate::snapshot::Snapshot;
use plotters::prelude::*;
use std::path::Path;

/// Quantities a profile can show.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ProfileQuantity {
    Density,
    Pressure,
    Vx,
    U,
}

impl ProfileQuantity {
    fn label(&self) -> &'static str {
        match self {
            ProfileQuantity::Density => "density",
            ProfileQuantity::Pressure => "pressure",
            ProfileQuantity::Vx => "v_x",
            ProfileQuantity::U => "specific internal energy",
        }
    }
}

/// Plots `quantity` against x for every particle; for a Sod snapshot also the exact solution.
pub fn profile(snap: &Snapshot, quantity: ProfileQuantity, out: &Path) -> Result<()> {
    let p = &snap.parts;
    let eos = snap.eos;
    let gamma = eos.gamma;
    let value = |i: usize| match quantity {
        ProfileQuantity::Density => p.rho[i],
        ProfileQuantity::Pressure => pressure_sound_speed(&eos, p.rho[i], p.u[i]).0,
        ProfileQuantity::Vx => p.vel[0][i],
        ProfileQuantity::U => p.u[i],
    };
    let pts: Vec<(f64, f64)> = (0..p.len()).map(|i| (p.pos[0][i], value(i))).collect();
    let (xmin, xmax) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, q| {
        (a.0.min(q.0), a.1.max(q.0))
    });
    let (ymin, ymax) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, q| {
        (a.0.min(q.1), a.1.max(q.1))
    });
    let pad = 0.08 * (ymax - ymin).max(1e-12);
    let exact: Option<Vec<(f64, f64)>> =
        (snap.problem == "sod" && snap.state.time > 0.0).then(|| {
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
                        ProfileQuantity::U => s.p / ((gamma - 1.0) * s.rho),
                    };
                    (x, y)
                })
                .collect()
        });
    let draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(out, (1000, 640)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "{}: {} at t = {:.4}",
                    snap.problem,
                    quantity.label(),
                    snap.state.time
                ),
                ("sans-serif", 26),
            )
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(70)
            .build_cartesian_2d(xmin..xmax, (ymin - pad)..(ymax + pad))?;
        chart
            .configure_mesh()
            .x_desc("x")
            .y_desc(quantity.label())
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
    draw().map_err(|e| Error::Usage(format!("cannot draw {}: {e}", out.display())))
}
