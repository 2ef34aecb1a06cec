//! HDF5 snapshots in Phantom's layout (interface.md): `/header` holds every value as a
//! dataset, `/particles` the per-particle arrays in id order, and `/integrator` what an
//! exact resume needs. Files are written under a temporary name and renamed when complete.

use crate::eos::ieos;
use crate::error::{Error, Result};
use crate::magnetic::psi_under_eos;
use crate::params::{EosKind, EosParams, RunParams};
use crate::particles::Particles;
use crate::resources::{ensure_memory, STATE_BYTES};
use crate::units::Units;
use hdf5::types::VarLenUnicode;
use hdf5::{File, Group, H5Type};
use std::path::{Path, PathBuf};

/// Integrator state carried between steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IntegratorState {
    pub time: f64,
    /// steps taken so far
    pub step: u64,
    /// length of the next step (0 before the first)
    pub dt_next: f64,
    /// whether the particles' derivatives are those of their current state (FSAL)
    pub have_derivatives: bool,
}

impl IntegratorState {
    /// A run that has not taken a step.
    pub const START: IntegratorState = IntegratorState {
        time: 0.0,
        step: 0,
        dt_next: 0.0,
        have_derivatives: false,
    };
}

pub struct Snapshot {
    pub parts: Particles,
    pub state: IntegratorState,
    pub problem: String,
    /// the equation of state the run used (from the header)
    pub eos: EosParams,
    pub units: Units,
    /// the run's full parameters (the run.toml it was written under)
    pub params: RunParams,
}

/// `DIR/snap_NNNNN.h5`.
pub fn snapshot_path(dir: &Path, index: usize) -> PathBuf {
    dir.join(format!("snap_{index:05}.h5"))
}

/// Index of a snapshot file name (`snap_NNNNN.h5`), if it is one.
pub fn snapshot_index(path: &Path) -> Option<usize> {
    let name = path.file_name()?.to_str()?;
    let digits = name.strip_prefix("snap_")?.strip_suffix(".h5")?;
    if digits.len() == 5 {
        digits.parse().ok()
    } else {
        None
    }
}

/// Complete snapshots in `dir`, sorted by index.
pub fn list_snapshots(dir: &Path) -> Result<Vec<(usize, PathBuf)>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let path = entry.map_err(|e| Error::io(dir, e))?.path();
        if let Some(i) = snapshot_index(&path) {
            out.push((i, path));
        }
    }
    out.sort();
    Ok(out)
}

fn h5err(path: &Path) -> impl Fn(hdf5::Error) -> Error + '_ {
    move |e| Error::snapshot(path, e)
}

fn scalar<T: H5Type>(g: &Group, name: &str, v: T) -> hdf5::Result<()> {
    g.new_dataset::<T>().create(name)?.write_scalar(&v)
}

fn string(g: &Group, name: &str, v: &str) -> hdf5::Result<()> {
    let s: VarLenUnicode = v.parse().expect("no NUL in header strings");
    g.new_dataset::<VarLenUnicode>()
        .create(name)?
        .write_scalar(&s)
}

fn array<T: H5Type>(g: &Group, name: &str, v: &[T]) -> hdf5::Result<()> {
    g.new_dataset::<T>()
        .shape(v.len())
        .create(name)?
        .write_raw(v)
}

fn vectors(g: &Group, name: &str, v: &[Vec<f64>; 3], order: &[usize]) -> hdf5::Result<()> {
    let flat: Vec<f64> = order
        .iter()
        .flat_map(|&i| [v[0][i], v[1][i], v[2][i]])
        .collect();
    g.new_dataset::<f64>()
        .shape((order.len(), 3))
        .create(name)?
        .write_raw(&flat)
}

fn reordered<T: Copy>(v: &[T], order: &[usize]) -> Vec<T> {
    order.iter().map(|&i| v[i]).collect()
}

/// Writes a snapshot atomically: `path.tmp`, then rename.
pub fn write(
    path: &Path,
    parts: &Particles,
    state: &IntegratorState,
    params: &RunParams,
) -> Result<()> {
    hdf5::silence_errors(true);
    let tmp = path.with_extension("h5.tmp");
    let result = write_file(&tmp, parts, state, params)
        .map_err(h5err(path))
        .and_then(|_| std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e)));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn write_file(
    tmp: &Path,
    p: &Particles,
    state: &IntegratorState,
    params: &RunParams,
) -> hdf5::Result<()> {
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_unstable_by_key(|&i| p.id[i]);
    let file = File::create(tmp)?;
    let hdr = file.create_group("header")?;
    let u = params.units;
    scalar(&hdr, "time", state.time)?;
    scalar(&hdr, "udist", u.udist)?;
    scalar(&hdr, "umass", u.umass)?;
    scalar(&hdr, "utime", u.utime())?;
    scalar(&hdr, "umagfd", u.umagfd())?;
    scalar(&hdr, "hfact", params.density.hfact)?;
    scalar(&hdr, "gamma", params.eos.gamma)?;
    scalar(&hdr, "ieos", ieos(&params.eos))?;
    scalar(&hdr, "rho_c1", params.eos.rho_c1)?;
    scalar(&hdr, "rho_c2", params.eos.rho_c2)?;
    scalar(&hdr, "nparttot", p.len() as i64)?;
    scalar(&hdr, "nptmass", p.sinks.len() as i32)?;
    scalar(&hdr, "ntypes", 8i32)?;
    let mut massoftype = [0.0f64; 8];
    let mut npartoftype = [0i32; 8];
    for (i, &t) in p.itype.iter().enumerate() {
        let slot = (t.max(1) - 1) as usize % 8;
        npartoftype[slot] += 1;
        massoftype[slot] = p.mass[i];
    }
    array(&hdr, "massoftype", &massoftype)?;
    array(&hdr, "npartoftype", &npartoftype)?;
    scalar(&hdr, "ndustsmall", 0i32)?;
    scalar(&hdr, "ndustlarge", 0i32)?;
    // what plonk reads besides: Phantom's type numbers, and RK2 = (3/2) polyk with
    // polyk = c_s² = (2/3) u (isothermal and barotropic EOS), i.e. the u of the first
    // particle, for plonk's isothermal pressure (each particle's u is in /particles/u)
    scalar(&hdr, "idust", 7i32)?;
    scalar(&hdr, "idustbound", 18i32)?;
    scalar(&hdr, "RK2", order.first().map_or(0.0, |&i| p.u[i]))?;
    let mhd_tag = if p.mhd { "+MHD" } else { "" };
    string(
        &hdr,
        "fileident",
        &format!("FT:Lodestar{mhd_tag} {}", env!("CARGO_PKG_VERSION")),
    )?;
    string(&hdr, "code", "lodestar")?;
    string(&hdr, "version", env!("CARGO_PKG_VERSION"))?;
    let formalism = params.mhd.as_ref().map_or("none", |m| m.formalism.name());
    string(&hdr, "mhd_formalism", formalism)?;
    string(&hdr, "problem", &params.run.problem)?;
    string(&hdr, "run_toml", &params.to_toml())?;
    scalar(&hdr, "periodic", i32::from(params.domain.periodic))?;
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        scalar(&hdr, &format!("{axis}min"), params.domain.min[k])?;
        scalar(&hdr, &format!("{axis}max"), params.domain.max[k])?;
    }
    let g = file.create_group("particles")?;
    vectors(&g, "xyz", &p.pos, &order)?;
    vectors(&g, "vxyz", &p.vel, &order)?;
    array(&g, "h", &reordered(&p.h, &order))?;
    array(&g, "rho", &reordered(&p.rho, &order))?;
    array(&g, "mass", &reordered(&p.mass, &order))?;
    array(&g, "itype", &reordered(&p.itype, &order))?;
    let iorig: Vec<i64> = order.iter().map(|&i| p.id[i] as i64).collect();
    array(&g, "iorig", &iorig)?;
    array(&g, "u", &reordered(&p.u, &order))?;
    array(&g, "alpha", &reordered(&p.alpha, &order))?;
    array(&g, "dt", &reordered(&p.dt, &order))?;
    // gravitational potential (Phantom's `poten` holds m Φ; this is Φ per unit mass)
    array(&g, "phi", &reordered(&p.gpot, &order))?;
    let ig = file.create_group("integrator")?;
    scalar(&ig, "step", state.step as i64)?;
    scalar(&ig, "dt_next", state.dt_next)?;
    scalar(&ig, "have_derivatives", i32::from(state.have_derivatives))?;
    array(&ig, "omega", &reordered(&p.omega, &order))?;
    // with block steps inactive neighbours keep theirs, so an exact resume needs it
    array(&ig, "zeta", &reordered(&p.zeta, &order))?;
    array(&ig, "divv", &reordered(&p.divv, &order))?;
    vectors(&ig, "curlv", &p.curlv, &order)?;
    vectors(&ig, "axyz", &p.acc, &order)?;
    array(&ig, "du", &reordered(&p.du, &order))?;
    array(&ig, "dalpha", &reordered(&p.dalpha, &order))?;
    if let (true, Some(mhd)) = (p.mhd, &params.mhd) {
        vectors(&g, "Bxyz", &p.bfield, &order)?;
        let psi: Vec<f64> = order
            .iter()
            .map(|&i| psi_under_eos(p, i, &params.eos, mhd))
            .collect();
        array(&g, "psi", &psi)?;
        array(&g, "divB", &reordered(&p.divb, &order))?;
        vectors(&g, "curlBxyz", &p.curlb, &order)?;
        array(&g, "alphaB", &reordered(&p.alpha_b, &order))?;
        vectors(&ig, "b_over_rho", &p.b_rho, &order)?;
        array(&ig, "psi_evolved", &reordered(&p.psi, &order))?;
        array(&ig, "divB_symmetric", &reordered(&p.divb_sym, &order))?;
        vectors(&ig, "dbrho", &p.dbrho, &order)?;
        array(&ig, "dpsi", &reordered(&p.dpsi, &order))?;
    }
    if !p.sinks.is_empty() {
        let sk = &p.sinks;
        let sg = file.create_group("sinks")?;
        let all: Vec<usize> = (0..sk.len()).collect();
        vectors(&sg, "xyz", &sk.pos, &all)?;
        vectors(&sg, "vxyz", &sk.vel, &all)?;
        vectors(&sg, "axyz", &sk.acc, &all)?;
        array(&sg, "m", &sk.mass)?;
        array(&sg, "h", &sk.r_acc)?;
        array(&sg, "hsoft", &sk.h_soft)?;
        array(&sg, "maccreted", &sk.m_accreted)?;
        vectors(&sg, "spinxyz", &sk.spin, &all)?;
        array(&sg, "tlast", &sk.t_form)?;
        array(&sg, "phi", &sk.gpot)?;
        let ids: Vec<i64> = sk.id.iter().map(|&i| i as i64).collect();
        array(&sg, "iorig", &ids)?;
    }
    file.close()?;
    Ok(())
}

/// One dataset of `shape`, converted to `T` by HDF5.
fn read_array<T: H5Type>(
    path: &Path,
    g: &Group,
    gname: &str,
    name: &str,
    shape: &[usize],
) -> Result<Vec<T>> {
    let ds = g
        .dataset(name)
        .map_err(|_| Error::snapshot(path, format!("missing dataset /{gname}/{name}")))?;
    if ds.shape() != shape {
        return Err(Error::snapshot(
            path,
            format!(
                "/{gname}/{name} has shape {:?}, expected {shape:?}",
                ds.shape()
            ),
        ));
    }
    ds.read_raw::<T>()
        .map_err(|e| Error::snapshot(path, format!("/{gname}/{name}: {e}")))
}

/// Writes `bytes` to `path` through `path.partial` and a rename, so the file appears
/// complete or not at all.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// The time in a snapshot's header, without reading its particles.
pub fn read_time(path: &Path) -> Result<f64> {
    hdf5::silence_errors(true);
    let bad = |msg: String| Error::snapshot(path, msg);
    let file = File::open(path).map_err(|e| bad(format!("not a readable HDF5 file ({e})")))?;
    file.dataset("header/time")
        .and_then(|d| d.read_scalar::<f64>())
        .map_err(|_| bad("missing dataset /header/time".into()))
}

/// Reads a snapshot, checking every dataset's presence and shape.
pub fn read(path: &Path) -> Result<Snapshot> {
    hdf5::silence_errors(true);
    if !path.is_file() {
        return Err(Error::snapshot(path, "no such file"));
    }
    let bad = |msg: String| Error::snapshot(path, msg);
    let file = File::open(path).map_err(|e| bad(format!("not a readable HDF5 file ({e})")))?;
    let group = |name: &str| {
        file.group(name)
            .map_err(|_| bad(format!("missing group /{name}")))
    };
    let hdr = group("header")?;
    let pg = group("particles")?;
    let ig = group("integrator")?;
    let get_scalar = |g: &Group, gname: &str, name: &str| -> Result<f64> {
        let ds = g
            .dataset(name)
            .map_err(|_| bad(format!("missing dataset /{gname}/{name}")))?;
        ds.read_scalar::<f64>()
            .or_else(|_| ds.read_scalar::<i64>().map(|v| v as f64))
            .or_else(|_| ds.read_scalar::<i32>().map(f64::from))
            .map_err(|e| bad(format!("/{gname}/{name}: {e}")))
    };
    let n = get_scalar(&hdr, "header", "nparttot")? as usize;
    let what = format!("reading {}", path.display());
    ensure_memory(&what, n as u64, STATE_BYTES, 0)?;
    let time = get_scalar(&hdr, "header", "time")?;
    let problem = hdr
        .dataset("problem")
        .and_then(|d| d.read_scalar::<VarLenUnicode>())
        .map(|s| s.as_str().to_string())
        .map_err(|_| bad("missing dataset /header/problem".into()))?;
    let params = hdr
        .dataset("run_toml")
        .and_then(|d| d.read_scalar::<VarLenUnicode>())
        .map_err(|_| bad("missing dataset /header/run_toml".into()))
        .and_then(|s| {
            RunParams::parse(s.as_str())
                .map_err(|e| bad(format!("/header/run_toml does not parse: {e}")))
        })?;
    let read_vec = |g: &Group, gname: &str, name: &str, cols: usize| -> Result<Vec<f64>> {
        let shape: &[usize] = if cols == 1 { &[n] } else { &[n, cols] };
        read_array(path, g, gname, name, shape)
    };
    let split3 = |flat: Vec<f64>| -> [Vec<f64>; 3] {
        std::array::from_fn(|d| flat.iter().skip(d).step_by(3).cloned().collect())
    };
    let read_ints = |name: &str| read_array::<i64>(path, &pg, "particles", name, &[n]);
    let iorig = read_ints("iorig")?;
    let itype = read_ints("itype")?;
    let mut parts = Particles {
        id: iorig.iter().map(|&i| i as u64).collect(),
        itype: itype.iter().map(|&t| t as i8).collect(),
        mass: read_vec(&pg, "particles", "mass", 1)?,
        pos: split3(read_vec(&pg, "particles", "xyz", 3)?),
        vel: split3(read_vec(&pg, "particles", "vxyz", 3)?),
        u: read_vec(&pg, "particles", "u", 1)?,
        alpha: read_vec(&pg, "particles", "alpha", 1)?,
        h: read_vec(&pg, "particles", "h", 1)?,
        rho: read_vec(&pg, "particles", "rho", 1)?,
        omega: read_vec(&ig, "integrator", "omega", 1)?,
        divv: read_vec(&ig, "integrator", "divv", 1)?,
        curlv: split3(read_vec(&ig, "integrator", "curlv", 3)?),
        acc: split3(read_vec(&ig, "integrator", "axyz", 3)?),
        du: read_vec(&ig, "integrator", "du", 1)?,
        dalpha: read_vec(&ig, "integrator", "dalpha", 1)?,
        dt: read_vec(&pg, "particles", "dt", 1)?,
        // (snapshots written before it was stored: recomputed by the next evaluation)
        zeta: if ig.link_exists("zeta") {
            read_vec(&ig, "integrator", "zeta", 1)?
        } else {
            vec![0.0; n]
        },
        gpot: read_vec(&pg, "particles", "phi", 1)?,
        ..Default::default()
    };
    if ig.link_exists("b_over_rho") {
        parts.mhd = true;
        parts.b_rho = split3(read_vec(&ig, "integrator", "b_over_rho", 3)?);
        parts.psi = read_vec(&ig, "integrator", "psi_evolved", 1)?;
        parts.bfield = split3(read_vec(&pg, "particles", "Bxyz", 3)?);
        parts.divb = read_vec(&pg, "particles", "divB", 1)?;
        parts.divb_sym = read_vec(&ig, "integrator", "divB_symmetric", 1)?;
        parts.curlb = split3(read_vec(&pg, "particles", "curlBxyz", 3)?);
        parts.alpha_b = read_vec(&pg, "particles", "alphaB", 1)?;
        parts.dbrho = split3(read_vec(&ig, "integrator", "dbrho", 3)?);
        parts.dpsi = read_vec(&ig, "integrator", "dpsi", 1)?;
    }
    if let Ok(sg) = file.group("sinks") {
        let ns = get_scalar(&hdr, "header", "nptmass")? as usize;
        let vec1 = |name: &str| read_array::<f64>(path, &sg, "sinks", name, &[ns]);
        let vec3 = |name: &str| read_array::<f64>(path, &sg, "sinks", name, &[ns, 3]).map(split3);
        let sk = &mut parts.sinks;
        sk.id = read_array::<i64>(path, &sg, "sinks", "iorig", &[ns])?
            .into_iter()
            .map(|i| i as u64)
            .collect();
        sk.pos = vec3("xyz")?;
        sk.vel = vec3("vxyz")?;
        sk.acc = vec3("axyz")?;
        sk.mass = vec1("m")?;
        sk.r_acc = vec1("h")?;
        sk.h_soft = vec1("hsoft")?;
        sk.m_accreted = vec1("maccreted")?;
        sk.spin = vec3("spinxyz")?;
        sk.t_form = vec1("tlast")?;
        sk.gpot = vec1("phi")?;
        let values = sk.pos.iter().chain(&sk.vel).chain(&sk.acc).chain(&sk.spin);
        let finite = values
            .chain([&sk.mass, &sk.r_acc, &sk.h_soft, &sk.m_accreted, &sk.t_form])
            .all(|a| a.iter().all(|v| v.is_finite()));
        if !finite || sk.mass.iter().chain(&sk.r_acc).any(|&v| v <= 0.0) {
            return Err(bad(
                "sink data contains NaN, infinity or a non-positive mass or accretion radius"
                    .into(),
            ));
        }
    }
    let finite = parts
        .arrays_mut()
        .iter()
        .all(|a| a.iter().all(|v| v.is_finite()));
    if !finite {
        return Err(bad("particle data contains NaN or infinity".into()));
    }
    if parts.h.iter().chain(&parts.mass).any(|&v| v <= 0.0) {
        return Err(bad("non-positive smoothing length or mass".into()));
    }
    let state = IntegratorState {
        time,
        step: get_scalar(&ig, "integrator", "step")? as u64,
        dt_next: get_scalar(&ig, "integrator", "dt_next")?,
        have_derivatives: get_scalar(&ig, "integrator", "have_derivatives")? != 0.0,
    };
    let kind = match get_scalar(&hdr, "header", "ieos")? as i32 {
        1 => EosKind::Isothermal,
        2 => EosKind::Adiabatic,
        8 => EosKind::Barotropic,
        other => {
            return Err(bad(format!(
                "/header/ieos = {other} is not an EOS Lodestar knows"
            )))
        }
    };
    let eos = EosParams {
        kind,
        gamma: get_scalar(&hdr, "header", "gamma")?,
        rho_c1: get_scalar(&hdr, "header", "rho_c1")?,
        rho_c2: get_scalar(&hdr, "header", "rho_c2")?,
    };
    let units = Units {
        udist: get_scalar(&hdr, "header", "udist")?,
        umass: get_scalar(&hdr, "header", "umass")?,
    };
    if parts.mhd != params.mhd.is_some() {
        return Err(bad(
            "magnetic fields and the header's [mhd] parameters disagree".into(),
        ));
    }
    Ok(Snapshot {
        parts,
        state,
        problem,
        eos,
        units,
        params,
    })
}
