//! `DIR/evolution.ev` in Phantom's `.ev` layout (interface.md): `#` header lines, the last
//! naming the columns as `[NN name]`, then one row of values in scientific notation per
//! log interval. Readable by `sarracen.read_phantom_ev`.

use crate::diagnostics::Totals;
use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

pub const COLUMNS: [&str; 22] = [
    "time",
    "ekin",
    "etherm",
    "emag",
    "epot",
    "epsi",
    "etot",
    "px",
    "py",
    "pz",
    "lx",
    "ly",
    "lz",
    "rhomax",
    "divB_mean",
    "divB_max",
    "vmax",
    "nsink",
    "msink_total",
    "maccreted_total",
    "dt_min",
    "n_active",
];

/// Columns of `DIR/sinks.ev`: one row per sink per log interval.
pub const SINK_COLUMNS: [&str; 15] = [
    "time", "sink_id", "mass", "x", "y", "z", "vx", "vy", "vz", "spinx", "spiny", "spinz", "macc",
    "mdot", "tform",
];

/// Columns of `DIR/accretion.ev`: one row per accreted particle, its position and velocity
/// relative to the sink at accretion (for latitude–longitude maps).
pub const ACCRETION_COLUMNS: [&str; 10] = [
    "time", "sink_id", "iorig", "mass", "dx", "dy", "dz", "dvx", "dvy", "dvz",
];

/// An `.ev` file with fixed columns, appended row by row.
pub struct EvLog {
    path: PathBuf,
    columns: &'static [&'static str],
}

fn header(columns: &[&str]) -> String {
    let cols: Vec<String> = columns
        .iter()
        .enumerate()
        .map(|(i, c)| format!("[{:02} {c}]", i + 1))
        .collect();
    format!(
        "# lodestar {} evolution log\n# {}\n",
        env!("CARGO_PKG_VERSION"),
        cols.join("   ")
    )
}

fn row(time: f64, t: &Totals) -> String {
    let vals = [
        time,
        t.ekin,
        t.etherm,
        t.emag,
        t.epot,
        t.epsi,
        t.etot,
        t.momentum[0],
        t.momentum[1],
        t.momentum[2],
        t.angular_momentum[0],
        t.angular_momentum[1],
        t.angular_momentum[2],
        t.rho_max,
        t.divb_mean,
        t.divb_max,
        t.v_max,
        t.nsink as f64,
        t.msink_total,
        t.maccreted_total,
        t.dt_min,
        t.n_active as f64,
    ];
    format_row(&vals)
}

fn format_cell(v: f64) -> String {
    format!("{v:18.10e}")
}

fn format_row(vals: &[f64]) -> String {
    let cells: Vec<String> = vals.iter().map(|&v| format_cell(v)).collect();
    format!("{}\n", cells.join(" "))
}

/// A value as a row holds it (and reads back).
pub fn printed(v: f64) -> f64 {
    format_cell(v).trim().parse().unwrap_or(v)
}

impl EvLog {
    /// Starts a new log (a fresh run).
    pub fn create(path: &Path, columns: &'static [&'static str]) -> Result<Self> {
        std::fs::write(path, header(columns)).map_err(|e| Error::io(path, e))?;
        Ok(EvLog {
            path: path.to_path_buf(),
            columns,
        })
    }

    /// Continues an existing log from `time`: rows after it (from the interrupted run's
    /// progress past its last snapshot) are dropped, written atomically.
    pub fn resume(path: &Path, columns: &'static [&'static str], time: f64) -> Result<Self> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Self::create(path, columns)
            }
            Err(e) => return Err(Error::io(path, e)),
        };
        let mut kept = header(columns);
        // rows hold 11 digits: the snapshot's own row is the one at its time as printed
        let last = printed(time);
        for line in text.lines().filter(|l| !l.starts_with('#')) {
            let t: f64 = line
                .split_whitespace()
                .next()
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| {
                    Error::Usage(format!("{}: malformed row {line:?}", path.display()))
                })?;
            if t <= last {
                kept.push_str(line);
                kept.push('\n');
            }
        }
        let tmp = path.with_extension("ev.tmp");
        std::fs::write(&tmp, kept).map_err(|e| Error::io(&tmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))?;
        Ok(EvLog {
            path: path.to_path_buf(),
            columns,
        })
    }

    /// Appends one row of evolution.ev.
    pub fn append(&mut self, time: f64, totals: &Totals) -> Result<()> {
        self.append_rows(&[row(time, totals)])
    }

    /// Appends rows of values, one per slice, each as long as the columns.
    pub fn append_values(&mut self, rows: &[Vec<f64>]) -> Result<()> {
        let text: Vec<String> = rows
            .iter()
            .map(|vals| {
                debug_assert_eq!(vals.len(), self.columns.len());
                format_row(vals)
            })
            .collect();
        self.append_rows(&text)
    }

    fn append_rows(&mut self, rows: &[String]) -> Result<()> {
        if rows.is_empty() {
            return Ok(());
        }
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&self.path)
            .map_err(|e| Error::io(&self.path, e))?;
        f.write_all(rows.concat().as_bytes())
            .map_err(|e| Error::io(&self.path, e))
    }
}

/// Reads an .ev file back: column names and rows.
pub fn read(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut names = Vec::new();
    let mut rows = Vec::new();
    for line in text.lines() {
        if let Some(h) = line.strip_prefix('#') {
            if h.contains('[') {
                names = h
                    .split('[')
                    .filter_map(|c| c.split(']').next())
                    .filter_map(|c| c.split_whitespace().nth(1).map(str::to_string))
                    .collect();
            }
        } else {
            let vals: std::result::Result<Vec<f64>, _> =
                line.split_whitespace().map(str::parse).collect();
            rows.push(vals.map_err(|_| {
                Error::Usage(format!("{}: malformed row {line:?}", path.display()))
            })?);
        }
    }
    Ok((names, rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resume_keeps_the_row_of_the_snapshot_even_where_its_time_prints_rounded_up() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sinks.ev");
        const COLUMNS: [&str; 2] = ["time", "value"];
        // 8.70805139996 prints as 8.7080514000e0, above the time itself
        let t_snap = 8.70805139996;
        assert!(printed(t_snap) > t_snap);
        let mut log = EvLog::create(&path, &COLUMNS).unwrap();
        log.append_values(&[vec![1.0, 1.0], vec![t_snap, 2.0], vec![8.8, 3.0]])
            .unwrap();
        EvLog::resume(&path, &COLUMNS, t_snap).unwrap();
        let (_, rows) = read(&path).unwrap();
        let times: Vec<f64> = rows.iter().map(|r| r[0]).collect();
        assert_eq!(times, vec![1.0, printed(t_snap)]);
    }
}
