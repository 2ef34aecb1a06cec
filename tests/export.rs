//! Export (issue 6): a Phantom dump of a collapse snapshot reads back in Lodestar's own
//! reader with identical values; the SWIFT-style file holds the same particles; and, where
//! Python has them, sarracen reads the dump, yt the SWIFT file and plonk the snapshot
//! (scripts/check-export.py).

use lodestar::export::{read_phantom, write_phantom, write_swift, Values};
use lodestar::setup::collapse::{collapse, CollapseOptions};
use lodestar::setup::write_setup;
use lodestar::snapshot::{self, snapshot_path};

fn reals(v: &Values) -> &[f64] {
    match v {
        Values::Real(x) | Values::Real8(x) => x,
        other => panic!("expected reals, got {other:?}"),
    }
}

#[test]
fn phantom_dump_and_swift_file_hold_the_snapshot() {
    let dir = tempfile::tempdir().unwrap();
    let (parts, params, summary) = collapse(&CollapseOptions {
        n_sphere: 1000,
        ..CollapseOptions::default()
    })
    .unwrap();
    write_setup(dir.path(), parts, params, false).unwrap();
    let mut snap = snapshot::read(&snapshot_path(dir.path(), 0)).unwrap();
    // a sink, so that the second block is exercised
    snap.parts
        .sinks
        .push(7, 0.01, [0.1, 0.2, 0.3], [0.0, 0.5, 0.0], 1.5e-3, 0.0, 2.5);
    let p = &snap.parts;

    let dump_path = dir.path().join("snap.dump");
    write_phantom(&snap, &dump_path).unwrap();
    let d = read_phantom(&dump_path).unwrap();
    assert!(d.file_id.starts_with("FT:"), "{}", d.file_id);
    assert_eq!(d.header_value("nparttot"), Some(p.len() as f64));
    assert_eq!(d.header_value("nptmass"), Some(1.0));
    assert_eq!(d.header_value("massoftype"), Some(p.mass[0]));
    assert_eq!(d.header_value("time"), Some(snap.state.time));
    assert_eq!(d.header_value("udist"), Some(1e16));
    assert_eq!(d.header_value("umagfd"), Some(snap.units.umagfd()));
    assert_eq!(d.blocks.len(), 4, "gas, sinks, empty, MHD");
    assert_eq!(d.blocks[0].n, p.len());
    for (tag, want) in [
        ("x", &p.pos[0]),
        ("y", &p.pos[1]),
        ("z", &p.pos[2]),
        ("vx", &p.vel[0]),
        ("vy", &p.vel[1]),
        ("vz", &p.vel[2]),
        ("h", &p.h),
        ("u", &p.u),
        ("rho", &p.rho),
    ] {
        assert_eq!(reals(d.array(0, tag).unwrap()), &want[..], "gas {tag}");
    }
    match d.array(0, "iorig").unwrap() {
        Values::Int8(ids) => assert!(ids.iter().zip(&p.id).all(|(&a, &b)| a as u64 == b)),
        other => panic!("iorig {other:?}"),
    }
    assert_eq!(reals(d.array(1, "m").unwrap()), &[0.01]);
    assert_eq!(reals(d.array(1, "y").unwrap()), &[0.2]);
    assert_eq!(reals(d.array(1, "vy").unwrap()), &[0.5]);
    assert_eq!(reals(d.array(1, "h").unwrap()), &[1.5e-3]);
    assert_eq!(reals(d.array(1, "tlast").unwrap()), &[2.5]);
    assert_eq!(reals(d.array(3, "Bz").unwrap()), &p.bfield[2][..]);
    // the field of the setup: B0 = 162.6 μG along z
    let b0 = d.array(3, "Bz").unwrap().to_f64()[0] * d.header_value("umagfd").unwrap();
    assert!((b0 * 1e6 / summary.b0_microgauss - 1.0).abs() < 1e-12);

    // a truncated dump is refused with its name, not a panic
    let bytes = std::fs::read(&dump_path).unwrap();
    let cut = dir.path().join("cut.dump");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = read_phantom(&cut).unwrap_err().to_string();
    assert!(e.contains("cut.dump") && e.contains("truncated"), "{e}");

    let swift_path = dir.path().join("snap.hdf5");
    write_swift(&snap, &swift_path).unwrap();
    let f = hdf5::File::open(&swift_path).unwrap();
    let pos = f
        .dataset("PartType0/Coordinates")
        .unwrap()
        .read_2d::<f64>()
        .unwrap();
    assert_eq!(pos.shape(), &[p.len(), 3]);
    // shifted so the box starts at the origin
    let lo = snap.params.domain.min;
    assert_eq!(pos[[5, 2]], p.pos[2][5] - lo[2]);
    let h = f
        .dataset("PartType0/SmoothingLength")
        .unwrap()
        .read_raw::<f64>()
        .unwrap();
    assert_eq!(h, p.h);
    let code: hdf5::types::FixedAscii<8> = f
        .group("Header")
        .unwrap()
        .attr("Code")
        .unwrap()
        .read_scalar()
        .unwrap();
    assert_eq!(code.as_str(), "SWIFT");

    // the header values plonk.load_snap needs besides interface.md's (it fails without
    // idust; its isothermal pressure reads RK2)
    let hdr = hdf5::File::open(snapshot_path(dir.path(), 0))
        .unwrap()
        .group("header")
        .unwrap();
    let int = |k: &str| hdr.dataset(k).unwrap().read_scalar::<i32>().unwrap();
    assert_eq!(
        (int("idust"), int("idustbound"), int("ndustlarge")),
        (7, 18, 0)
    );
    let rk2 = hdr.dataset("RK2").unwrap().read_scalar::<f64>().unwrap();
    let first_u = p.id.iter().zip(&p.u).min_by_key(|(id, _)| **id).unwrap().1;
    assert_eq!(rk2, *first_u);

    // sarracen, yt and plonk (which reads the snapshot itself), where installed; the
    // interpreter is LODESTAR_PYTHON if set (a virtual environment with the tools)
    let python = std::env::var("LODESTAR_PYTHON").unwrap_or_else(|_| "python3".into());
    let status = std::process::Command::new(python)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scripts/check-export.py"
        ))
        .arg(&dump_path)
        .arg(&swift_path)
        .arg(p.len().to_string())
        .arg(p.mass.iter().sum::<f64>().to_string())
        .arg((summary.b0_microgauss * 1e-6).to_string())
        .arg(snapshot_path(dir.path(), 0))
        .status();
    match status.map(|s| s.code()) {
        Ok(Some(0)) => println!("the installed tools read the files"),
        Ok(Some(2)) | Err(_) => println!("none of sarracen, yt, plonk installed: skipped"),
        Ok(code) => panic!("scripts/check-export.py failed ({code:?})"),
    }
}
