//! `lodestar analyse`: the outflow diagnostics of every snapshot of a run, into
//! DIR/outflow.txt (one row per snapshot, physical units where the run has them).

use crate::analysis::outflow::{outflow, Outflow, OutflowOptions};
use crate::error::{Error, Result};
use crate::snapshot::{self, list_snapshots};
use crate::units::{Units, AU_CM, SOLAR_MASS_G, YEAR_S};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Thresholds in km/s and au (code units for dimensionless runs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnalyseOptions {
    pub v_threshold_kms: f64,
    pub disc_radius_au: f64,
    pub max_radius_au: f64,
}

/// One snapshot's diagnostics, in the run's output units (yr, au, km/s, M_⊙ for physical
/// runs; code units otherwise).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    pub time: f64,
    pub n_sinks: usize,
    pub sink_mass: f64,
    pub outflow: Outflow,
}

/// Scale factors from code units to the output units: (time, length, speed, mass).
pub fn output_scales(units: &Units) -> (f64, f64, f64, f64) {
    if units.is_dimensionless() {
        (1.0, 1.0, 1.0, 1.0)
    } else {
        (
            units.utime() / YEAR_S,
            units.udist / AU_CM,
            units.uvel() / 1e5,
            units.umass / SOLAR_MASS_G,
        )
    }
}

const COLUMNS: [&str; 23] = [
    "time",
    "nsink",
    "msink",
    "mout",
    "pout",
    "vmax",
    "vp99",
    "mout_above",
    "mout_below",
    "vz_above",
    "vz_below",
    "axis_x",
    "axis_y",
    "axis_z",
    "opening_deg",
    "disc_nx",
    "disc_ny",
    "disc_nz",
    "jet_disc_deg",
    "jet_rot_deg",
    "jet_field_deg",
    "disc_field_deg",
    "centre_r",
];

/// Diagnoses every snapshot of `dir` and writes DIR/outflow.txt; returns the rows and the
/// file.
pub fn analyse_run(dir: &Path, o: &AnalyseOptions) -> Result<(Vec<Row>, PathBuf)> {
    if !(o.v_threshold_kms >= 0.0 && o.disc_radius_au > 0.0 && o.max_radius_au > 0.0) {
        return Err(Error::Usage(format!(
            "--v-threshold {}, --disc-radius {}, --max-radius {}: need a threshold ≥ 0 and positive radii",
            o.v_threshold_kms, o.disc_radius_au, o.max_radius_au
        )));
    }
    let snaps = list_snapshots(dir)?;
    if snaps.is_empty() {
        return Err(Error::Usage(format!("no snapshot in {}", dir.display())));
    }
    let mut rows = Vec::with_capacity(snaps.len());
    let mut units_line = String::new();
    for (_, path) in &snaps {
        let s = snapshot::read(path)?;
        let (t_unit, l_unit, v_unit, m_unit) = output_scales(&s.units);
        units_line = if t_unit == 1.0 {
            "# code units".into()
        } else {
            "# time [yr], masses [M_sun], momentum [M_sun km/s], speeds [km/s], centre_r [au]"
                .into()
        };
        let opts = OutflowOptions {
            v_threshold: o.v_threshold_kms / v_unit,
            disc_radius: o.disc_radius_au / l_unit,
            max_radius: o.max_radius_au / l_unit,
        };
        let mut f = outflow(&s.parts, &s.params.domain, &opts);
        f.mass *= m_unit;
        f.mass_above *= m_unit;
        f.mass_below *= m_unit;
        f.momentum *= m_unit * v_unit;
        f.v_max *= v_unit;
        f.v_above *= v_unit;
        f.v_below *= v_unit;
        f.v_p99 *= v_unit;
        f.centre = f.centre.map(|c| c * l_unit);
        rows.push(Row {
            time: s.state.time * t_unit,
            n_sinks: s.parts.sinks.len(),
            sink_mass: s.parts.sinks.mass.iter().fold(0.0, |a, m| a + m) * m_unit,
            outflow: f,
        });
    }
    let mut text = format!(
        "# lodestar outflow diagnostics of {} (v > {} away from the centre, within {}; disc within {})\n{units_line}\n#",
        dir.display(),
        o.v_threshold_kms,
        o.max_radius_au,
        o.disc_radius_au
    );
    for (k, c) in COLUMNS.iter().enumerate() {
        let _ = write!(text, " [{:02} {c}]", k + 1);
    }
    text.push('\n');
    for r in &rows {
        let f = &r.outflow;
        let r_centre = f.centre.iter().map(|c| c * c).sum::<f64>().sqrt();
        let values: [f64; COLUMNS.len()] = [
            r.time,
            r.n_sinks as f64,
            r.sink_mass,
            f.mass,
            f.momentum,
            f.v_max,
            f.v_p99,
            f.mass_above,
            f.mass_below,
            f.v_above,
            f.v_below,
            f.axis[0],
            f.axis[1],
            f.axis[2],
            f.opening_angle,
            f.disc_normal[0],
            f.disc_normal[1],
            f.disc_normal[2],
            f.angle_jet_disc,
            f.angle_jet_rotation,
            f.angle_jet_field,
            f.angle_disc_field,
            r_centre,
        ];
        for v in values {
            let _ = write!(text, " {v:14.6e}");
        }
        text.push('\n');
    }
    let path = dir.join("outflow.txt");
    snapshot::write_atomic(&path, text.as_bytes())?;
    Ok((rows, path))
}
