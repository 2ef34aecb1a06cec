//! `lodestar export`: a snapshot in the formats astronomers' tools read.
//!
//! - **Phantom's native dump** (the sphNG/Phantom tagged format, read by splash, sarracen
//!   and plonk): Fortran sequential records (a 4-byte length before and after each) of a
//!   capture pattern, a 100-character file id, a header of tagged scalars in eight kinds
//!   (default int, int1, int2, int4, int8, default real, real4, real8), then array blocks:
//!   1 the gas (npart), 2 the sinks (nptmass), 3 empty, 4 the magnetic arrays (MHD only),
//!   each array a record of its 16-character tag followed by a record of its values. Every
//!   real is written as a default (8-byte) real, so a dump reads back exactly (Phantom
//!   itself writes h, α and the field as real4; its readers accept either).
//! - **SWIFT-style HDF5** (read by yt's SWIFT frontend): /Header, /Units, /RuntimePars,
//!   /Policy attributes and /PartType0 (gas) and /PartType3 (sinks) datasets, positions
//!   shifted so the box starts at the origin, each dataset carrying its factor to cgs.

use crate::error::{Error, Result};
use crate::params::EosKind;
use crate::snapshot::Snapshot;
use std::path::Path;

/// The eight kinds of a dump's header entries and arrays, in the file's order.
#[derive(Clone, Debug, PartialEq)]
pub enum Values {
    Int(Vec<i32>),
    Int1(Vec<i8>),
    Int2(Vec<i16>),
    Int4(Vec<i32>),
    Int8(Vec<i64>),
    Real(Vec<f64>),
    Real4(Vec<f32>),
    Real8(Vec<f64>),
}

impl Values {
    fn kind(&self) -> usize {
        match self {
            Values::Int(_) => 0,
            Values::Int1(_) => 1,
            Values::Int2(_) => 2,
            Values::Int4(_) => 3,
            Values::Int8(_) => 4,
            Values::Real(_) => 5,
            Values::Real4(_) => 6,
            Values::Real8(_) => 7,
        }
    }

    fn len(&self) -> usize {
        match self {
            Values::Int(v) | Values::Int4(v) => v.len(),
            Values::Int1(v) => v.len(),
            Values::Int2(v) => v.len(),
            Values::Int8(v) => v.len(),
            Values::Real(v) | Values::Real8(v) => v.len(),
            Values::Real4(v) => v.len(),
        }
    }

    fn bytes(&self) -> Vec<u8> {
        fn le<T: Copy, const N: usize>(v: &[T], f: impl Fn(T) -> [u8; N]) -> Vec<u8> {
            v.iter().flat_map(|&x| f(x)).collect()
        }
        match self {
            Values::Int(v) | Values::Int4(v) => le(v, i32::to_le_bytes),
            Values::Int1(v) => le(v, i8::to_le_bytes),
            Values::Int2(v) => le(v, i16::to_le_bytes),
            Values::Int8(v) => le(v, i64::to_le_bytes),
            Values::Real(v) | Values::Real8(v) => le(v, f64::to_le_bytes),
            Values::Real4(v) => le(v, f32::to_le_bytes),
        }
    }

    const SIZES: [usize; 8] = [4, 1, 2, 4, 8, 8, 4, 8];

    fn from_bytes(kind: usize, b: &[u8]) -> Values {
        fn get<const N: usize, T>(b: &[u8], f: impl Fn([u8; N]) -> T) -> Vec<T> {
            b.chunks_exact(N)
                .map(|c| f(c.try_into().expect("chunk of N bytes")))
                .collect()
        }
        match kind {
            0 => Values::Int(get(b, i32::from_le_bytes)),
            1 => Values::Int1(get(b, i8::from_le_bytes)),
            2 => Values::Int2(get(b, i16::from_le_bytes)),
            3 => Values::Int4(get(b, i32::from_le_bytes)),
            4 => Values::Int8(get(b, i64::from_le_bytes)),
            5 => Values::Real(get(b, f64::from_le_bytes)),
            6 => Values::Real4(get(b, f32::from_le_bytes)),
            _ => Values::Real8(get(b, f64::from_le_bytes)),
        }
    }

    /// The values as f64 (for comparisons and the sarracen-style reading of a column).
    pub fn to_f64(&self) -> Vec<f64> {
        match self {
            Values::Int(v) | Values::Int4(v) => v.iter().map(|&x| x as f64).collect(),
            Values::Int1(v) => v.iter().map(|&x| x as f64).collect(),
            Values::Int2(v) => v.iter().map(|&x| x as f64).collect(),
            Values::Int8(v) => v.iter().map(|&x| x as f64).collect(),
            Values::Real(v) | Values::Real8(v) => v.clone(),
            Values::Real4(v) => v.iter().map(|&x| x as f64).collect(),
        }
    }
}

/// A tagged value list: a header entry (one value) or a particle array.
pub type Tagged = (String, Values);

/// One array block: `n` entries per array.
#[derive(Clone, Debug, PartialEq)]
pub struct Block {
    pub n: usize,
    pub arrays: Vec<Tagged>,
}

/// A Phantom dump in memory: entries and arrays in the file's order (by kind).
#[derive(Clone, Debug, PartialEq)]
pub struct PhantomDump {
    pub file_id: String,
    pub header: Vec<Tagged>,
    pub blocks: Vec<Block>,
}

impl PhantomDump {
    /// The header entry `tag` (the first of that name).
    pub fn header_value(&self, tag: &str) -> Option<f64> {
        self.header
            .iter()
            .find(|(t, _)| t == tag)
            .and_then(|(_, v)| v.to_f64().first().copied())
    }

    /// The array `tag` of block `block` (0-based).
    pub fn array(&self, block: usize, tag: &str) -> Option<&Values> {
        self.blocks
            .get(block)?
            .arrays
            .iter()
            .find(|(t, _)| t == tag)
            .map(|(_, v)| v)
    }
}

const MAGIC1: i32 = 60769;
const MAGIC2: i32 = 60878;
const MAGIC3: i32 = 690706;
const TAG_LEN: usize = 16;
const ID_LEN: usize = 100;

fn record(out: &mut Vec<u8>, data: &[u8]) {
    let len = (data.len() as u32).to_le_bytes();
    out.extend_from_slice(&len);
    out.extend_from_slice(data);
    out.extend_from_slice(&len);
}

fn padded(s: &str, len: usize) -> Vec<u8> {
    let mut b: Vec<u8> = s.bytes().take(len).collect();
    b.resize(len, b' ');
    b
}

/// The bytes of a dump file.
pub fn encode(d: &PhantomDump) -> Vec<u8> {
    let mut out = Vec::new();
    let mut magic = Vec::new();
    magic.extend_from_slice(&MAGIC1.to_le_bytes());
    magic.extend_from_slice(&f64::from(MAGIC2).to_le_bytes());
    magic.extend_from_slice(&MAGIC2.to_le_bytes());
    magic.extend_from_slice(&1i32.to_le_bytes());
    magic.extend_from_slice(&MAGIC3.to_le_bytes());
    record(&mut out, &magic);
    record(&mut out, &padded(&d.file_id, ID_LEN));
    for kind in 0..8 {
        let entries: Vec<&Tagged> = d.header.iter().filter(|(_, v)| v.kind() == kind).collect();
        record(&mut out, &(entries.len() as i32).to_le_bytes());
        if !entries.is_empty() {
            let tags: Vec<u8> = entries
                .iter()
                .flat_map(|(t, _)| padded(t, TAG_LEN))
                .collect();
            record(&mut out, &tags);
            let values: Vec<u8> = entries.iter().flat_map(|(_, v)| v.bytes()).collect();
            record(&mut out, &values);
        }
    }
    record(&mut out, &(d.blocks.len() as i32).to_le_bytes());
    for b in &d.blocks {
        let mut head = (b.n as i64).to_le_bytes().to_vec();
        for kind in 0..8 {
            let count = b.arrays.iter().filter(|(_, v)| v.kind() == kind).count() as i32;
            head.extend_from_slice(&count.to_le_bytes());
        }
        record(&mut out, &head);
    }
    for b in &d.blocks {
        for kind in 0..8 {
            for (tag, v) in b.arrays.iter().filter(|(_, v)| v.kind() == kind) {
                record(&mut out, &padded(tag, TAG_LEN));
                record(&mut out, &v.bytes());
            }
        }
    }
    out
}

/// Reads a dump of 4-byte-int, 8-byte-real defaults (as Lodestar and double-precision
/// Phantom write them).
pub fn decode(bytes: &[u8], path: &Path) -> Result<PhantomDump> {
    let bad = |msg: String| Error::snapshot(path, msg);
    let mut at = 0usize;
    let mut next = |what: &str| -> Result<&[u8]> {
        let len_at = |k: usize| -> Option<u32> {
            Some(u32::from_le_bytes(bytes.get(k..k + 4)?.try_into().ok()?))
        };
        let len = len_at(at).ok_or_else(|| bad(format!("truncated before the {what}")))? as usize;
        let data = bytes
            .get(at + 4..at + 4 + len)
            .ok_or_else(|| bad(format!("truncated in the {what}")))?;
        if len_at(at + 4 + len) != Some(len as u32) {
            return Err(bad(format!("record markers of the {what} do not match")));
        }
        at += len + 8;
        Ok(data)
    };
    let magic = next("capture pattern")?;
    let int = |b: &[u8], k: usize| i32::from_le_bytes(b[k..k + 4].try_into().expect("4 bytes"));
    if magic.len() != 24
        || int(magic, 0) != MAGIC1
        || int(magic, 12) != MAGIC2
        || int(magic, 20) != MAGIC3
    {
        return Err(bad(
            "not a Phantom dump with 4-byte ints and 8-byte reals (capture pattern)".into(),
        ));
    }
    let file_id = String::from_utf8_lossy(next("file id")?)
        .trim_end()
        .to_string();
    let tags_of = |b: &[u8]| -> Vec<String> {
        b.chunks(TAG_LEN)
            .map(|c| String::from_utf8_lossy(c).trim_end().to_string())
            .collect()
    };
    let mut header = Vec::new();
    for kind in 0..8 {
        let count = next("header counts")?;
        let n = if count.len() == 4 { int(count, 0) } else { -1 };
        if !(0..=100_000).contains(&n) {
            return Err(bad(format!("header of kind {kind}: bad count {n}")));
        }
        if n > 0 {
            let tags = tags_of(next("header tags")?);
            let values = Values::from_bytes(kind, next("header values")?);
            if tags.len() != n as usize || values.len() != n as usize {
                return Err(bad(format!("header of kind {kind}: {n} entries expected")));
            }
            for (k, t) in tags.into_iter().enumerate() {
                let one = Values::from_bytes(
                    kind,
                    &values.bytes()[k * Values::SIZES[kind]..][..Values::SIZES[kind]],
                );
                header.push((t, one));
            }
        }
    }
    let nblocks = next("block count")?;
    let nblocks = if nblocks.len() == 4 {
        int(nblocks, 0)
    } else {
        -1
    };
    if !(0..=64).contains(&nblocks) {
        return Err(bad(format!("bad number of array blocks {nblocks}")));
    }
    let mut heads = Vec::new();
    for _ in 0..nblocks {
        let h = next("array block header")?;
        if h.len() != 40 {
            return Err(bad("array block header is not 40 bytes".into()));
        }
        let n = i64::from_le_bytes(h[0..8].try_into().expect("8 bytes"));
        let nums: Vec<i32> = (0..8).map(|k| int(h, 8 + 4 * k)).collect();
        if n < 0 || nums.iter().any(|&c| c < 0) {
            return Err(bad("negative count in an array block header".into()));
        }
        heads.push((n as usize, nums));
    }
    let mut blocks = Vec::new();
    for (n, nums) in heads {
        let mut arrays = Vec::new();
        for (kind, &count) in nums.iter().enumerate() {
            for _ in 0..count {
                let tag = tags_of(next("array tag")?).concat();
                let data = next("array values")?;
                if data.len() != n * Values::SIZES[kind] {
                    return Err(bad(format!(
                        "array {tag}: {} bytes for {n} values",
                        data.len()
                    )));
                }
                arrays.push((tag, Values::from_bytes(kind, data)));
            }
        }
        blocks.push(Block { n, arrays });
    }
    Ok(PhantomDump {
        file_id,
        header,
        blocks,
    })
}

/// Reads a Phantom dump file.
pub fn read_phantom(path: &Path) -> Result<PhantomDump> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    decode(&bytes, path)
}

/// The dump of a snapshot (ids sorted, as the snapshot stores them).
pub fn phantom_dump(s: &Snapshot) -> Result<PhantomDump> {
    let p = &s.parts;
    let n = p.len();
    let m = p.mass.first().copied().unwrap_or(0.0);
    if p.mass.iter().any(|&x| x != m) {
        return Err(Error::Usage(
            "a Phantom dump holds one mass per particle type; this snapshot's gas masses differ"
                .into(),
        ));
    }
    let prm = &s.params;
    let int = |t: &str, v: i32| (t.to_string(), Values::Int(vec![v]));
    let real = |t: &str, v: f64| (t.to_string(), Values::Real(vec![v]));
    const NTYPES: usize = 8;
    let mut header = vec![
        int("nblocks", 1),
        int("nptmass", p.sinks.len() as i32),
        int("ndustlarge", 0),
        int("ndustsmall", 0),
        int("ntypes", NTYPES as i32),
        int("isink", 0),
        int("ieos", crate::eos::ieos(&s.eos)),
        int("majorv", 2025),
        int("minorv", 0),
        int("microv", 0),
    ];
    header.push(("nparttot".into(), Values::Int8(vec![n as i64])));
    for t in 0..NTYPES {
        header.push((
            "npartoftype".into(),
            Values::Int8(vec![if t == 0 { n as i64 } else { 0 }]),
        ));
    }
    header.extend([
        real("time", s.state.time),
        real("dtmax", prm.integrator.dt_max),
        real(
            "gamma",
            if s.eos.kind == EosKind::Adiabatic {
                s.eos.gamma
            } else {
                1.0
            },
        ),
        real("rhozero", 0.0),
        real("RK2", 0.0),
        real("hfact", prm.density.hfact),
        real("tolh", prm.density.tol),
        real("C_cour", prm.integrator.c_courant),
        real("C_force", prm.integrator.c_force),
        real("alpha", prm.viscosity.alpha),
        real("alphau", prm.conductivity.alpha_u),
        real("alphaB", prm.mhd.map_or(0.0, |m| m.alpha_b_max)),
        real("rhocrit1", s.eos.rho_c1),
        real("rhocrit2", s.eos.rho_c2),
    ]);
    for t in 0..NTYPES {
        header.push(real("massoftype", if t == 0 { m } else { 0.0 }));
    }
    let d = prm.domain;
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        header.push(real(&format!("{axis}min"), d.min[k]));
        header.push(real(&format!("{axis}max"), d.max[k]));
    }
    let u = s.units;
    for (t, v) in [
        ("udist", u.udist),
        ("umass", u.umass),
        ("utime", u.utime()),
        ("umagfd", u.umagfd()),
    ] {
        header.push((t.into(), Values::Real8(vec![v])));
    }
    let reals = |t: &str, v: &[f64]| (t.to_string(), Values::Real(v.to_vec()));
    let mut gas = vec![
        (
            "iorig".to_string(),
            Values::Int8(p.id.iter().map(|&i| i as i64).collect()),
        ),
        ("itype".to_string(), Values::Int1(vec![1; n])),
        reals("x", &p.pos[0]),
        reals("y", &p.pos[1]),
        reals("z", &p.pos[2]),
        reals("vx", &p.vel[0]),
        reals("vy", &p.vel[1]),
        reals("vz", &p.vel[2]),
        reals("u", &p.u),
        reals("h", &p.h),
        reals("alpha", &p.alpha),
        reals("dt", &p.dt),
    ];
    // rho is not a Phantom array (readers compute it from h), but plonk and sarracen keep
    // extra columns: the SPH density the run computed
    gas.push(reals("rho", &p.rho));
    let k = &p.sinks;
    let sinks = vec![
        reals("x", &k.pos[0]),
        reals("y", &k.pos[1]),
        reals("z", &k.pos[2]),
        reals("m", &k.mass),
        reals("h", &k.r_acc),
        reals("hsoft", &k.h_soft),
        reals("maccreted", &k.m_accreted),
        reals("spinx", &k.spin[0]),
        reals("spiny", &k.spin[1]),
        reals("spinz", &k.spin[2]),
        reals("tlast", &k.t_form),
        reals("vx", &k.vel[0]),
        reals("vy", &k.vel[1]),
        reals("vz", &k.vel[2]),
    ];
    let mut blocks = vec![
        Block { n, arrays: gas },
        Block {
            n: k.len(),
            arrays: sinks,
        },
    ];
    if p.mhd {
        blocks.push(Block {
            n: 0,
            arrays: Vec::new(),
        });
        blocks.push(Block {
            n,
            arrays: vec![
                reals("Bx", &p.bfield[0]),
                reals("By", &p.bfield[1]),
                reals("Bz", &p.bfield[2]),
                reals("psi", &p.psi),
                reals("divB", &p.divb),
                reals("curlBx", &p.curlb[0]),
                reals("curlBy", &p.curlb[1]),
                reals("curlBz", &p.curlb[2]),
                reals("alphaB", &p.alpha_b),
            ],
        });
    }
    for b in &mut blocks {
        b.arrays.sort_by_key(|(_, v)| v.kind());
    }
    header.sort_by_key(|(_, v)| v.kind());
    Ok(PhantomDump {
        file_id: format!(
            "FT:Phantom-compatible dump from Lodestar {}: {}",
            env!("CARGO_PKG_VERSION"),
            s.problem
        ),
        header,
        blocks,
    })
}

/// `lodestar export --format phantom`.
pub fn write_phantom(s: &Snapshot, path: &Path) -> Result<()> {
    crate::snapshot::write_atomic(path, &encode(&phantom_dump(s)?))
}

/// `lodestar export --format swift`.
pub fn write_swift(s: &Snapshot, path: &Path) -> Result<()> {
    use hdf5::types::VarLenUnicode;
    let tmp = path.with_extension("partial.hdf5");
    let h5 = |e: hdf5::Error| Error::snapshot(path, e);
    {
        let f = hdf5::File::create(&tmp).map_err(|e| Error::snapshot(&tmp, e))?;
        let p = &s.parts;
        let d = s.params.domain;
        let (lo, hi) = if d.periodic {
            (d.min, d.max)
        } else {
            // an open run: the box around its particles
            let ext = |k: usize, f: fn(f64, f64) -> f64, start: f64| {
                p.pos[k].iter().copied().fold(start, f)
            };
            (
                std::array::from_fn(|k| ext(k, f64::min, d.min[k])),
                std::array::from_fn(|k| ext(k, f64::max, d.max[k])),
            )
        };
        let u = s.units;
        let header = f.create_group("Header").map_err(h5)?;
        let attr_f64 = |g: &hdf5::Group, name: &str, v: &[f64]| -> hdf5::Result<()> {
            g.new_attr::<f64>().shape(v.len()).create(name)?.write(v)
        };
        let attr_i64 = |g: &hdf5::Group, name: &str, v: &[i64]| -> hdf5::Result<()> {
            g.new_attr::<i64>().shape(v.len()).create(name)?.write(v)
        };
        let counts = [p.len() as i64, 0, 0, p.sinks.len() as i64, 0, 0, 0];
        (|| -> hdf5::Result<()> {
            let code: hdf5::types::FixedAscii<8> =
                hdf5::types::FixedAscii::from_ascii(b"SWIFT").expect("ASCII");
            header
                .new_attr::<hdf5::types::FixedAscii<8>>()
                .create("Code")?
                .write_scalar(&code)?;
            attr_f64(
                &header,
                "BoxSize",
                &std::array::from_fn::<f64, 3, _>(|k| hi[k] - lo[k]),
            )?;
            header
                .new_attr::<i32>()
                .create("Dimension")?
                .write_scalar(&3)?;
            for (name, v) in [
                ("Time", s.state.time),
                ("Redshift", 0.0),
                ("Scale-factor", 1.0),
            ] {
                header.new_attr::<f64>().create(name)?.write_scalar(&v)?;
            }
            attr_i64(&header, "NumPart_ThisFile", &counts)?;
            attr_i64(&header, "NumPart_Total", &counts)?;
            attr_i64(&header, "NumPart_Total_HighWord", &[0; 7])?;
            attr_f64(&header, "MassTable", &[0.0; 7])?;
            header
                .new_attr::<i32>()
                .create("NumFilesPerSnapshot")?
                .write_scalar(&1)?;
            let problem: VarLenUnicode = s.problem.parse().expect("no NUL");
            header
                .new_attr::<VarLenUnicode>()
                .create("Lodestar problem")?
                .write_scalar(&problem)?;
            let units = f.create_group("Units")?;
            for (name, v) in [
                ("Unit length in cgs (U_L)", u.udist),
                ("Unit mass in cgs (U_M)", u.umass),
                ("Unit time in cgs (U_t)", u.utime()),
                ("Unit current in cgs (U_I)", 1.0),
                ("Unit temperature in cgs (U_T)", 1.0),
            ] {
                units.new_attr::<f64>().create(name)?.write_scalar(&v)?;
            }
            let runtime = f.create_group("RuntimePars")?;
            runtime
                .new_attr::<i32>()
                .create("PeriodicBoundariesOn")?
                .write_scalar(&i32::from(d.periodic))?;
            let policy = f.create_group("Policy")?;
            policy
                .new_attr::<i32>()
                .create("cosmological integration")?
                .write_scalar(&0)?;
            for g in ["Parameters", "HydroScheme", "SubgridScheme", "Cosmology"] {
                f.create_group(g)?;
            }
            let vectors =
                |g: &hdf5::Group, name: &str, v: [&[f64]; 3], shift: [f64; 3], cgs: f64| {
                    let n = v[0].len();
                    let flat: Vec<f64> = (0..n)
                        .flat_map(|i| (0..3).map(move |k| v[k][i] - shift[k]))
                        .collect();
                    let ds = g.new_dataset::<f64>().shape((n, 3)).create(name)?;
                    ds.write_raw(&flat)?;
                    ds.new_attr::<f64>()
                        .create(
                            "Conversion factor to CGS (not including cosmological corrections)",
                        )?
                        .write_scalar(&cgs)
                };
            let scalars = |g: &hdf5::Group, name: &str, v: &[f64], cgs: f64| {
                let ds = g.new_dataset::<f64>().shape(v.len()).create(name)?;
                ds.write_raw(v)?;
                ds.new_attr::<f64>()
                    .create("Conversion factor to CGS (not including cosmological corrections)")?
                    .write_scalar(&cgs)
            };
            let gas = f.create_group("PartType0")?;
            vectors(
                &gas,
                "Coordinates",
                [&p.pos[0], &p.pos[1], &p.pos[2]],
                lo,
                u.udist,
            )?;
            vectors(
                &gas,
                "Velocities",
                [&p.vel[0], &p.vel[1], &p.vel[2]],
                [0.0; 3],
                u.uvel(),
            )?;
            scalars(&gas, "Masses", &p.mass, u.umass)?;
            scalars(&gas, "SmoothingLengths", &p.h, u.udist)?;
            // yt's SWIFT reader looks for the older singular name
            gas.link_hard("SmoothingLengths", "SmoothingLength")?;
            scalars(&gas, "Densities", &p.rho, u.udens())?;
            scalars(&gas, "InternalEnergies", &p.u, u.uvel() * u.uvel())?;
            let ids = gas
                .new_dataset::<u64>()
                .shape(p.len())
                .create("ParticleIDs")?;
            ids.write_raw(&p.id)?;
            if p.mhd {
                vectors(
                    &gas,
                    "MagneticFluxDensities",
                    [&p.bfield[0], &p.bfield[1], &p.bfield[2]],
                    [0.0; 3],
                    u.umagfd(),
                )?;
            }
            let k = &p.sinks;
            let sinks = f.create_group("PartType3")?;
            vectors(
                &sinks,
                "Coordinates",
                [&k.pos[0], &k.pos[1], &k.pos[2]],
                lo,
                u.udist,
            )?;
            vectors(
                &sinks,
                "Velocities",
                [&k.vel[0], &k.vel[1], &k.vel[2]],
                [0.0; 3],
                u.uvel(),
            )?;
            scalars(&sinks, "Masses", &k.mass, u.umass)?;
            let ids = sinks
                .new_dataset::<u64>()
                .shape(k.len())
                .create("ParticleIDs")?;
            ids.write_raw(&k.id)?;
            Ok(())
        })()
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            h5(e)
        })?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}
