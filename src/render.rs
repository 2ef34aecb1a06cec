//! Pictures of a snapshot on a pixel grid: cross-sections (the SPH interpolant on a plane)
//! and projections (column integrals of the kernel), as in splash. A particle is smoothed
//! over at least one pixel so that small h still deposits its whole mass.

use crate::eos::pressure_sound_speed;
use crate::error::{Error, Result};
use crate::params::EosParams;
use crate::particles::Particles;
use lodestar_kernels::cubic;
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;
use rayon::prelude::*;
use std::path::Path;

/// What a picture shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RenderQuantity {
    /// ρ on a slice, column density Σ = ∫ρ dz in a projection
    Density,
    /// |v|
    Speed,
    /// v_z
    Vz,
    /// |B|
    Bfield,
    /// current density |J| = |∇×B| (μ0 = 1)
    Current,
    /// plasma β = 2P/B² (μ0 = 1)
    #[value(name = "beta", alias = "plasma-beta")]
    PlasmaBeta,
    /// divergence error h|∇·B|/|B|
    Divb,
    /// viscosity switch α (Morris & Monaghan 1997)
    Alpha,
    /// resistivity switch α_B (Tricco & Price 2013)
    Alphab,
}

impl RenderQuantity {
    fn label(&self, projected: bool) -> &'static str {
        match (self, projected) {
            (RenderQuantity::Density, false) => "density",
            (RenderQuantity::Density, true) => "column density",
            (RenderQuantity::Speed, _) => "|v|",
            (RenderQuantity::Vz, _) => "v_z",
            (RenderQuantity::Bfield, _) => "|B|",
            (RenderQuantity::Current, _) => "|J|",
            (RenderQuantity::PlasmaBeta, _) => "plasma beta",
            (RenderQuantity::Divb, _) => "h |div B| / |B|",
            (RenderQuantity::Alpha, _) => "viscosity alpha",
            (RenderQuantity::Alphab, _) => "resistivity alpha_B",
        }
    }

    /// Whether the quantity takes both signs (its pictures are drawn on a linear scale).
    pub fn signed(&self) -> bool {
        matches!(self, RenderQuantity::Vz)
    }

    /// The quantity's name on the command line.
    pub fn name(&self) -> String {
        use clap::ValueEnum;
        self.to_possible_value()
            .map_or_else(|| format!("{self:?}"), |v| v.get_name().to_string())
    }

    /// Whether the quantity needs the magnetic field.
    pub fn magnetic(&self) -> bool {
        matches!(
            self,
            RenderQuantity::Bfield
                | RenderQuantity::Current
                | RenderQuantity::PlasmaBeta
                | RenderQuantity::Divb
                | RenderQuantity::Alphab
        )
    }

    fn value(&self, p: &Particles, eos: &EosParams, i: usize) -> f64 {
        let norm = |v: &[Vec<f64>; 3]| (0..3).map(|d| v[d][i].powi(2)).sum::<f64>().sqrt();
        match self {
            RenderQuantity::Density => p.rho[i],
            RenderQuantity::Speed => norm(&p.vel),
            RenderQuantity::Vz => p.vel[2][i],
            RenderQuantity::Bfield => norm(&p.bfield),
            RenderQuantity::Current => norm(&p.curlb),
            RenderQuantity::PlasmaBeta => {
                let (pressure, _) = pressure_sound_speed(eos, p.rho[i], p.u[i]);
                2.0 * pressure / norm(&p.bfield).powi(2).max(1e-300)
            }
            RenderQuantity::Divb => crate::diagnostics::divb_error(p, i),
            RenderQuantity::Alpha => p.alpha[i],
            RenderQuantity::Alphab => p.alpha_b[i],
        }
    }
}

/// The plane of a picture: looking along `axis`, either through everything (projection)
/// or at the slice `axis = value`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum View {
    Project { axis: usize },
    Slice { axis: usize, value: f64 },
}

impl View {
    fn axis(&self) -> usize {
        match self {
            View::Project { axis } | View::Slice { axis, .. } => *axis,
        }
    }

    /// The two in-plane axes, z up where it is in the plane (as edge-on maps of a disc are
    /// drawn): x–y looking along z, y–z along x, x–z along y.
    pub fn plane(&self) -> (usize, usize) {
        match self.axis() {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        }
    }
}

/// A rendered field on `nx × ny` pixels covering [x0, x1] × [y0, y1] (row-major, y up).
#[derive(Clone, Debug)]
pub struct Image {
    pub nx: usize,
    pub ny: usize,
    pub extent: [f64; 4],
    pub pixels: Vec<f64>,
}

impl Image {
    pub fn pixel_area(&self) -> f64 {
        (self.extent[1] - self.extent[0]) / self.nx as f64 * (self.extent[3] - self.extent[2])
            / self.ny as f64
    }
}

/// Samples of the cubic spline's column integral Y(R/h) = h² ∫ W(sqrt(R² + z²), h) dz on
/// q = R/h ∈ [0, 2], from which a projected particle deposits m Y(R/h)/h².
struct ColumnKernel {
    samples: Vec<f64>,
}

const COLUMN_SAMPLES: usize = 2000;

impl ColumnKernel {
    fn new() -> Self {
        let samples = (0..=COLUMN_SAMPLES)
            .map(|k| {
                let q = 2.0 * k as f64 / COLUMN_SAMPLES as f64;
                let zmax = (4.0 - q * q).max(0.0).sqrt();
                // Simpson's rule along the line of sight, in units of h
                let steps = 400;
                let dz = zmax / steps as f64;
                let f = |z: f64| cubic::w((q * q + z * z).sqrt(), 1.0);
                let mut s = f(0.0) + f(zmax);
                for j in 1..steps {
                    s += f(j as f64 * dz) * if j % 2 == 1 { 4.0 } else { 2.0 };
                }
                2.0 * s * dz / 3.0
            })
            .collect();
        ColumnKernel { samples }
    }

    fn at(&self, q: f64) -> f64 {
        if q >= 2.0 {
            return 0.0;
        }
        let x = q / 2.0 * COLUMN_SAMPLES as f64;
        let k = x as usize;
        let f = x - k as f64;
        self.samples[k] * (1.0 - f) + self.samples[(k + 1).min(COLUMN_SAMPLES)] * f
    }
}

/// Renders `quantity` in `view` on `nx × ny` pixels over `extent`. Density is the SPH sum
/// (Σ m W on a slice, Σ m Y/h² in projection); other quantities are the normalised
/// interpolant, weighted by m/ρ on a slice and by the column mass in projection. `eos`
/// gives the pressure for the plasma β.
pub fn render(
    p: &Particles,
    eos: &EosParams,
    quantity: RenderQuantity,
    view: View,
    extent: [f64; 4],
    nx: usize,
    ny: usize,
) -> Image {
    let (ax, ay) = view.plane();
    let dx = (extent[1] - extent[0]) / nx as f64;
    let dy = (extent[3] - extent[2]) / ny as f64;
    let column = ColumnKernel::new();
    let values: Vec<f64> = (0..p.len()).map(|i| quantity.value(p, eos, i)).collect();
    // one row of pixels per task: every particle deposits into the rows it covers; each
    // pixel sums Σ m w (the density), Σ c and Σ c q with c = m w/ρ (slice) or m w (projection)
    let rows: Vec<Vec<[f64; 3]>> = (0..ny)
        .into_par_iter()
        .map(|row| {
            let y = extent[2] + (row as f64 + 0.5) * dy;
            let mut out = vec![[0.0; 3]; nx];
            for i in 0..p.len() {
                let h = p.h[i].max(dx.max(dy));
                let (px, py) = (p.pos[ax][i], p.pos[ay][i]);
                if (py - y).abs() >= 2.0 * h {
                    continue;
                }
                let dz2 = match view {
                    View::Project { .. } => 0.0,
                    View::Slice { axis, value } => (p.pos[axis][i] - value).powi(2),
                };
                if dz2 >= 4.0 * h * h {
                    continue;
                }
                let m = p.mass[i];
                let volume = match view {
                    View::Project { .. } => 1.0,
                    View::Slice { .. } => 1.0 / p.rho[i].max(1e-300),
                };
                let q_value = values[i];
                let lo = ((px - 2.0 * h - extent[0]) / dx).floor().max(0.0) as usize;
                let hi = (((px + 2.0 * h - extent[0]) / dx).ceil().max(0.0) as usize).min(nx);
                for (col, cell) in out.iter_mut().enumerate().take(hi).skip(lo) {
                    let x = extent[0] + (col as f64 + 0.5) * dx;
                    let r2 = (x - px).powi(2) + (y - py).powi(2);
                    let w = match view {
                        View::Project { .. } => column.at(r2.sqrt() / h) / (h * h),
                        View::Slice { .. } => cubic::w((r2 + dz2).sqrt(), h),
                    };
                    let c = m * w * volume;
                    cell[0] += m * w;
                    cell[1] += c;
                    cell[2] += c * q_value;
                }
            }
            out
        })
        .collect();
    let pixels = rows
        .into_iter()
        .flatten()
        .map(|[mass, norm, weighted]| match quantity {
            RenderQuantity::Density => mass,
            _ if norm > 0.0 => weighted / norm,
            _ => 0.0,
        })
        .collect();
    Image {
        nx,
        ny,
        extent,
        pixels,
    }
}

/// How the axes of a picture are labelled: the coordinates across and up, the length unit's
/// name and its size in code units.
#[derive(Clone, Debug)]
pub struct Axes {
    /// the horizontal and vertical coordinates (x, y or z)
    pub coordinates: (&'static str, &'static str),
    pub unit: String,
    pub scale: f64,
    pub title: String,
    pub colour_label: String,
    /// colour range (of log10 values when `log`); None fits the image
    pub range: Option<(f64, f64)>,
    pub log: bool,
}

/// The colour range of an image: of log10(v) over positive pixels when `log`.
pub fn value_range(img: &Image, log: bool) -> (f64, f64) {
    let vals = img
        .pixels
        .iter()
        .filter(|v| !log || **v > 0.0)
        .map(|&v| if log { v.log10() } else { v });
    let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if !lo.is_finite() {
        (0.0, 1.0)
    } else if log {
        // show three decades below the peak at most
        (lo.max(hi - 3.0), hi.max(lo + 1e-12))
    } else {
        (lo, hi.max(lo + 1e-12))
    }
}

/// An axis tick's label for ticks about `step` apart: decimals enough to tell neighbours apart
/// where the values are of order 1e-2 to 1e5, else two significant digits in scientific form
/// ("1.8e-3"), and zero as "0".
pub(crate) fn tick_label(v: f64, step: f64) -> String {
    let scale = v.abs().max(step.abs());
    if v.abs() < 1e-3 * step.abs() {
        "0".to_string()
    } else if (1e-2..1e5).contains(&scale) {
        let decimals = (-step.abs().log10()).ceil().clamp(0.0, 6.0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.1e}")
    }
}

/// Draws `img` with axes and a labelled colour bar into `area`.
pub fn draw<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    img: &Image,
    axes: &Axes,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| Error::Usage(format!("drawing failed: {e}"));
    let (lo, hi) = axes.range.unwrap_or_else(|| value_range(img, axes.log));
    let (w, _) = area.dim_in_pixel();
    let (main, bar) = area.split_horizontally(w.saturating_sub(90).max(10));
    let s = 1.0 / axes.scale;
    let e = img.extent;
    let mut chart = ChartBuilder::on(&main)
        .caption(&axes.title, ("sans-serif", 16))
        .margin(6)
        .x_label_area_size(32)
        .y_label_area_size(48)
        .build_cartesian_2d(e[0] * s..e[1] * s, e[2] * s..e[3] * s)
        .map_err(err)?;
    // five labels across, six up, with the decimals their spacing needs ("-8000", not
    // "-8000.0" running into its neighbours)
    let (x_step, y_step) = ((e[1] - e[0]) * s / 5.0, (e[3] - e[2]) * s / 6.0);
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(5)
        .y_labels(6)
        .x_label_formatter(&|v| tick_label(*v, x_step))
        .y_label_formatter(&|v| tick_label(*v, y_step))
        .x_desc(format!("{} [{}]", axes.coordinates.0, axes.unit))
        .y_desc(format!("{} [{}]", axes.coordinates.1, axes.unit))
        .draw()
        .map_err(err)?;
    let (dx, dy) = (
        (e[1] - e[0]) / img.nx as f64 * s,
        (e[3] - e[2]) / img.ny as f64 * s,
    );
    let colour = |v: f64| {
        let v = if axes.log {
            if v > 0.0 {
                v.log10()
            } else {
                lo
            }
        } else {
            v
        };
        ViridisRGB.get_color_normalized(v.clamp(lo, hi) as f32, lo as f32, hi as f32)
    };
    chart
        .draw_series((0..img.ny).flat_map(|r| {
            (0..img.nx).map(move |c| {
                let x = e[0] * s + c as f64 * dx;
                let y = e[2] * s + r as f64 * dy;
                Rectangle::new(
                    [(x, y), (x + dx, y + dy)],
                    colour(img.pixels[r * img.nx + c]).filled(),
                )
            })
        }))
        .map_err(err)?;
    let mut cbar = ChartBuilder::on(&bar)
        .margin_top(28)
        .margin_bottom(38)
        .margin_right(6)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(err)?;
    cbar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 13))
        .y_label_formatter(&|v| format!("{v:.2}"))
        .y_desc(axes.colour_label.clone())
        .draw()
        .map_err(err)?;
    let steps = 100;
    cbar.draw_series((0..steps).map(|k| {
        let v0 = lo + (hi - lo) * k as f64 / steps as f64;
        let v1 = lo + (hi - lo) * (k + 1) as f64 / steps as f64;
        Rectangle::new(
            [(0.0, v0), (1.0, v1)],
            ViridisRGB
                .get_color_normalized(v0 as f32, lo as f32, hi as f32)
                .filled(),
        )
    }))
    .map_err(err)?;
    Ok(())
}

/// Renders one picture of a snapshot into a PNG.
pub fn write_png(path: &Path, img: &Image, axes: &Axes) -> Result<()> {
    let tmp = path.with_extension("partial.png");
    {
        let root = BitMapBackend::new(&tmp, (720, 620)).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| Error::Usage(format!("drawing failed: {e}")))?;
        draw(&root, img, axes)?;
        root.present()
            .map_err(|e| Error::Usage(format!("cannot write {}: {e}", path.display())))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// The label of a quantity in a view.
pub fn quantity_label(quantity: RenderQuantity, view: View) -> &'static str {
    quantity.label(matches!(view, View::Project { .. }))
}
