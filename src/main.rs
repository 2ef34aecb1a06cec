//! The `lodestar` command line (interface.md).

use clap::{Parser, Subcommand};
use lodestar::error::{Error, Result};
use lodestar::params::{Formalism, RunParams};
use lodestar::particles::Particles;
use lodestar::plot::ProfileQuantity;
use lodestar::render::{RenderQuantity, View};
use lodestar::setup::gravity as sg;
use lodestar::setup::mhd;
use lodestar::{bench, setup, simulation, snapshot};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "lodestar",
    version,
    about = "Smoothed particle MHD for star formation"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Write the initial conditions of a problem: DIR/run.toml and DIR/snap_00000.h5
    Setup {
        #[command(subcommand)]
        problem: Problem,
    },
    /// Evolve a run; writes snapshots and DIR/evolution.ev
    Run {
        /// the run's parameter file, DIR/run.toml
        params: PathBuf,
        /// worker threads (default: all cores); results do not depend on it
        #[arg(long)]
        threads: Option<usize>,
        /// continue from the newest complete snapshot in DIR
        #[arg(long)]
        resume: bool,
        /// print nothing while running
        #[arg(long)]
        quiet: bool,
    },
    /// Header, counts, units and conserved totals of a snapshot
    Info { snapshot: PathBuf },
    /// Plot a quantity against a coordinate for every particle (with the exact solution for
    /// sod)
    Plot {
        snapshot: PathBuf,
        #[arg(long, value_enum, default_value = "density")]
        quantity: ProfileQuantity,
        /// the coordinate on the horizontal axis (`--quantity vz --against z`: Fig. 4)
        #[arg(long, value_enum, default_value = "x")]
        against: lodestar::plot::Coordinate,
        /// output PNG
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Picture of a snapshot: a cross-section (--slice AXIS=VALUE, default z=0) or a
    /// projection (--project AXIS; density becomes the column density)
    Render {
        snapshot: PathBuf,
        #[arg(long, value_enum, default_value = "density")]
        quantity: RenderQuantity,
        /// look along this axis through everything: x, y or z
        #[arg(long, conflicts_with = "slice")]
        project: Option<String>,
        /// the plane AXIS=VALUE (code units), e.g. z=0
        #[arg(long)]
        slice: Option<String>,
        /// half-width of the square frame around the origin (code units; default: the
        /// particles' extent)
        #[arg(long)]
        half_width: Option<f64>,
        /// pixels per side
        #[arg(long, default_value_t = 256)]
        pixels: usize,
        /// linear colour scale (default: log10; signed quantities such as vz are always linear)
        #[arg(long)]
        linear: bool,
        /// output PNG
        #[arg(short, long)]
        output: PathBuf,
    },
    /// The paper's figures from run folders: `cylinder` (Figs 1 and 2 from an average-h and
    /// a standard run of `setup cylinder`); `collapse` (Figs 2, 3, 4, 7, 13, 14 from runs of
    /// `setup collapse`, e.g. several angles or both formalisms)
    Figures {
        #[arg(value_parser = ["cylinder", "collapse"])]
        which: String,
        /// the run folders, in the order shown (e.g. the average-h run, then the standard)
        #[arg(long, num_args = 1.., required = true)]
        runs: Vec<PathBuf>,
        /// times of the cross-sections (cylinder, code units)
        #[arg(long, value_delimiter = ',', default_value = "0,1.5,3,4.5")]
        times: Vec<f64>,
        /// times of the maps (collapse) [yr]
        #[arg(long, value_delimiter = ',', default_value = "24000,24940")]
        times_yr: Vec<f64>,
        /// half-width of the collapse maps [au]
        #[arg(long, default_value_t = 600.0)]
        half_width_au: f64,
        /// Fig. 14 shows the gas accreted in this long after the first accretion [yr]
        #[arg(long, default_value_t = 4000.0)]
        accretion_years: f64,
        /// folder for the PNGs
        #[arg(short, long)]
        output: PathBuf,
    },
    /// The collapse at several field angles (paper §5): sets up or resumes OUT/theta_NNN.N
    /// for each angle, runs it, analyses the outflow of every snapshot, and draws the
    /// comparison figures into OUT/figures
    Scan {
        /// field angles to the rotation axis [degrees]
        #[arg(long, value_delimiter = ',', default_value = "0,10,20,45,60,90")]
        theta: Vec<f64>,
        #[arg(long, default_value = "runs/scan")]
        out: PathBuf,
        /// particles in the sphere (accepts 3e4)
        #[arg(long, default_value = "3e4", value_parser = parse_count)]
        n_sphere: usize,
        #[arg(long, default_value_t = 5.0)]
        mu: f64,
        #[arg(long, default_value_t = 1.0)]
        r_acc_au: f64,
        #[arg(long, default_value = "average-h", value_parser = clap::value_parser!(Formalism))]
        formalism: Formalism,
        /// end time [t_ff]
        #[arg(long, default_value_t = 1.1)]
        t_end: f64,
        /// snapshot interval [t_ff]
        #[arg(long, default_value_t = 0.01)]
        dt_out: f64,
        /// times of the maps [yr]
        #[arg(long, value_delimiter = ',', default_value = "25500,27000")]
        times_yr: Vec<f64>,
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Write a snapshot in another code's format: `phantom` (Phantom's native dump, read by
    /// splash, sarracen and plonk) or `swift` (SWIFT-style HDF5, read by yt)
    Export {
        snapshot: PathBuf,
        #[arg(long, value_parser = ["phantom", "swift"])]
        format: String,
        /// output file
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Outflow diagnostics of every snapshot of a run (relative to the most massive sink, or
    /// the densest gas): outflow mass and momentum, maximum speed, the outflow's axis and
    /// opening angle, the disc normal and the angles between jet, disc, rotation and field;
    /// printed and written to DIR/outflow.txt
    Analyse {
        /// the run folder
        dir: PathBuf,
        /// gas moving away from the centre faster than this is outflow [km/s; code units
        /// for dimensionless runs]
        #[arg(long, default_value_t = 1.0)]
        v_threshold: f64,
        /// the disc normal is the angular momentum of the gas within this radius [au; code
        /// units for dimensionless runs]
        #[arg(long, default_value_t = 100.0)]
        disc_radius: f64,
        /// only gas within this distance of the centre counts [au; code units for
        /// dimensionless runs]
        #[arg(long, default_value_t = 2000.0)]
        max_radius: f64,
    },
    /// Run a validation suite at full resolution and print each figure beside its target
    /// (`mhd`: tests.md M1–M7, a few hours on 2 cores, `--quick` ~1/10;
    /// `gravity`: G1, H4, H3, S3, S5 (block against global steps) and P1 (the cylinder's
    /// two formalisms), about 20 minutes, `--quick` a tenth of the particles; `collapse`:
    /// tests.md P2 with both formalisms, with the paper's resistivity and without, N_sphere =
    /// 3e4 and r_acc = 1 au, `--quick` 1e4 and 5 au). Run again after an interruption, each
    /// mhd and collapse run resumes from its newest snapshot in `--out`, and the gravity
    /// suite reads the runs it finished there (`--out`/gravity/*.toml) and redoes the rest
    Validate {
        /// which suite
        #[arg(value_parser = ["mhd", "gravity", "collapse"])]
        suite: String,
        /// folder for the runs
        #[arg(long, default_value = "runs/validate")]
        out: PathBuf,
        /// smaller runs: half the resolutions (mhd), a tenth of the particles (gravity),
        /// 1e4 particles and r_acc = 5 au (collapse)
        #[arg(long)]
        quick: bool,
        #[arg(long, default_value = "average-h", value_parser = clap::value_parser!(Formalism))]
        formalism: Formalism,
        /// the mhd suite's problems to run, e.g. `m2` or `m1,m4` (default: all of M1–M7)
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Throughput of the density, force and gravity passes (SIMD and scalar kernels, same
    /// run); `--physics gravity` times the tree walk at N = 10⁴, 10⁵, 10⁶ (up to --n)
    /// against direct summation
    Bench {
        #[arg(long, default_value = "lattice")]
        problem: String,
        #[arg(long, default_value = "hydro")]
        physics: String,
        /// number of particles (rounded to a cube; accepts 1e6)
        #[arg(long, default_value = "1e6", value_parser = parse_count)]
        n: usize,
        #[arg(long)]
        threads: Option<usize>,
        /// timed evaluations per kernel path (the median is reported)
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// skip the scalar-kernel comparison
        #[arg(long)]
        no_scalar: bool,
    },
}

#[derive(Subcommand)]
enum Problem {
    /// Sod shock tube as a thin periodic 3D slab (tests.md H1)
    Sod {
        #[arg(long)]
        out: PathBuf,
        /// particles per 0.5 in x in the dense left state
        #[arg(long, default_value_t = 128)]
        nx: usize,
        /// slab thickness in y and z, in left-state lattice rows (a multiple of 4)
        #[arg(long, default_value_t = 16)]
        ny: usize,
        #[arg(long, value_enum, default_value = "closepacked")]
        lattice: setup::Lattice,
        #[arg(long, default_value_t = 5.0 / 3.0)]
        gamma: f64,
        #[arg(long, default_value_t = 0.2)]
        t_end: f64,
        #[arg(long, default_value_t = 0.05)]
        dt_out: f64,
        /// replace an existing run in --out (its snapshots and logs are removed)
        #[arg(long)]
        force: bool,
    },
    /// Sedov–Taylor blast wave in a periodic unit box (tests.md H2)
    Sedov {
        #[arg(long)]
        out: PathBuf,
        /// particles along each axis
        #[arg(long, default_value_t = 32)]
        nx: usize,
        #[arg(long, default_value_t = 5.0 / 3.0)]
        gamma: f64,
        #[arg(long, default_value_t = 0.1)]
        t_end: f64,
        #[arg(long, default_value_t = 0.02)]
        dt_out: f64,
        #[arg(long)]
        force: bool,
    },
    /// Brio–Wu MHD shock tube, thin periodic slab (tests.md M1; default --nx 256, t 0.1)
    Briowu(MhdArgs),
    /// Ryu & Jones 2a, seven discontinuities (tests.md M2; default --nx 256, t 0.2)
    #[command(name = "ryu-jones-2a")]
    RyuJones2a(MhdArgs),
    /// Circularly polarised Alfvén wave along x (tests.md M3; default --nx 32 sites per
    /// wavelength along each row, body-centred cubic, t 1 = one period)
    Alfven(MhdArgs),
    /// Orszag–Tang vortex, thin slab (tests.md M4; default --nx 128, t 1)
    OrszagTang(MhdArgs),
    /// Current-loop advection (tests.md M5; default --nx 128 along x in [−1, 1], t 2)
    CurrentLoop(MhdArgs),
    /// Magnetic rotor (tests.md M6; default --nx 128, t 0.15)
    Rotor(MhdArgs),
    /// Non-solenoidal field blob for divergence cleaning (tests.md M7; default --nx 100, t 0.1)
    DivbBlob {
        #[command(flatten)]
        args: MhdArgs,
        /// the blob at rest instead of moving with v = (1, 1)
        #[arg(long = "static")]
        at_rest: bool,
    },
    /// Random uniform sphere, R = M = G = 1, cold (tests.md G1; default --n 1000, t 1)
    GravitySphere {
        #[command(flatten)]
        args: GravityArgs,
        #[arg(long, default_value_t = 7)]
        seed: u64,
    },
    /// Pressure-free collapse of a uniform sphere, R = M = G = 1, t_ff = 1.1107 (tests.md
    /// H4; default --n 10000, t 1); with --rho-crit a sink forms at that density (S3)
    Freefall {
        #[command(flatten)]
        args: GravityArgs,
        #[arg(long, value_enum, default_value = "cubic")]
        lattice: setup::Lattice,
        /// sink creation density in units of the initial density (S3: 1e4)
        #[arg(long)]
        rho_crit: Option<f64>,
    },
    /// Evrard (1988) adiabatic collapse, ρ ∝ 1/r, u = 0.05 (tests.md H3; default --n 10000,
    /// t 3)
    Evrard {
        #[command(flatten)]
        args: GravityArgs,
        #[arg(long, value_enum, default_value = "cubic")]
        lattice: setup::Lattice,
    },
    /// Boss–Bodenheimer rotating isothermal cloud with an m = 2 perturbation (tests.md H5;
    /// default --n 10000; times in units of t_ff, default t 1.3)
    BossBodenheimer {
        #[command(flatten)]
        args: GravityArgs,
        #[arg(long, value_enum, default_value = "cubic")]
        lattice: setup::Lattice,
        /// amplitude A of ρ ∝ 1 + A cos 2φ
        #[arg(long, default_value_t = 0.1)]
        amplitude: f64,
    },
    /// The paper's magnetised, differentially rotating cylinder around a sink (§4.1;
    /// tests.md P1; default --n 8000, t 10)
    Cylinder {
        #[command(flatten)]
        args: GravityArgs,
        #[arg(long, value_enum, default_value = "omega-r2")]
        rotation: sg::RotationLaw,
        /// plasma β = 2ρc²/B²
        #[arg(long, default_value_t = 8.4)]
        beta: f64,
        /// angle of the field from the rotation axis, towards x [degrees]: B = B0 (sin θ, 0,
        /// cos θ); 90 lies in the disc plane, where the shear winds it up
        #[arg(long, default_value_t = 0.0)]
        theta: f64,
        /// gas denser than this [code units] forms new sinks (default: none form)
        #[arg(long)]
        rho_crit: Option<f64>,
        /// the sink alone pulls the gas (the paper: self-gravity on)
        #[arg(long)]
        no_self_gravity: bool,
        /// open space instead of the periodic box [−6, 6]² × [−3, 3], so that gas thrown off
        /// the cylinder can leave
        #[arg(long)]
        open: bool,
        #[arg(long, default_value = "average-h", value_parser = clap::value_parser!(Formalism))]
        formalism: Formalism,
    },
    /// The paper's magnetised, rotating cloud core (§3, r = 4e16 cm): 1 M_sun sphere in a
    /// periodic box of medium 30x less dense, B = B0 (sin θ, 0, cos θ), barotropic EOS,
    /// sinks at 1e-10 g/cm³; prints ρ0, t_ff, B0, β_rot and plasma β
    Collapse {
        #[arg(long)]
        out: PathBuf,
        /// particles in the sphere (accepts 3e4; the medium gets as many as equal masses give)
        #[arg(long, visible_alias = "n", default_value = "3e4", value_parser = parse_count)]
        n_sphere: usize,
        /// angle between the field and the rotation axis [degrees]
        #[arg(long, default_value_t = 0.0)]
        theta: f64,
        /// mass-to-flux ratio in units of the critical value
        #[arg(long, default_value_t = 5.0)]
        mu: f64,
        /// accretion radius of sinks [au]
        #[arg(long, default_value_t = 1.0)]
        r_acc_au: f64,
        /// sink creation density [g/cm³]
        #[arg(long, default_value_t = 1e-10)]
        rho_sink: f64,
        #[arg(long, value_enum, default_value = "cubic")]
        lattice: setup::Lattice,
        /// box side in cloud radii
        #[arg(long, default_value_t = 4.0)]
        box_factor: f64,
        #[arg(long, default_value = "average-h", value_parser = clap::value_parser!(Formalism))]
        formalism: Formalism,
        /// end time [t_ff]
        #[arg(long, default_value_t = 1.05, conflicts_with = "t_end_yr")]
        t_end: f64,
        /// end time [yr] (instead of --t-end)
        #[arg(long)]
        t_end_yr: Option<f64>,
        /// snapshot interval [t_ff]
        #[arg(long, default_value_t = 0.01)]
        dt_out: f64,
        /// timesteps (see the gravity setups)
        #[arg(long, value_enum, default_value = "block")]
        steps: Steps,
        #[arg(long)]
        force: bool,
    },
    /// A sink at the centre of a cold sphere that falls onto it (accretion in a run;
    /// default --n 4000, t 1)
    SinkAccretion {
        #[command(flatten)]
        args: GravityArgs,
        #[arg(long, default_value_t = 1.0)]
        sink_mass: f64,
        #[arg(long, default_value_t = 0.1)]
        r_acc: f64,
    },
    /// Uniform periodic lattice with a smooth velocity field (benchmarks)
    Lattice {
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 32)]
        nx: usize,
        /// add a smooth magnetic field (plasma β ≈ 4) and the paper's MHD settings
        #[arg(long)]
        mhd: bool,
        #[arg(long, default_value_t = 0.1)]
        t_end: f64,
        #[arg(long, default_value_t = 0.05)]
        dt_out: f64,
        #[arg(long)]
        force: bool,
    },
}

/// Options every MHD problem takes; resolution and end time default per problem.
#[derive(clap::Args)]
struct MhdArgs {
    #[arg(long)]
    out: PathBuf,
    /// particles along x (the problem's help gives its default)
    #[arg(long)]
    nx: Option<usize>,
    /// end time (default: the standard one of the test)
    #[arg(long)]
    t_end: Option<f64>,
    /// snapshot interval, also the longest step (default: t_end/4)
    #[arg(long)]
    dt_out: Option<f64>,
    /// particle arrangement (default: body-centred cubic for alfven, the lattice SPH pressure
    /// holds stable; cubic for current-loop, divb-blob, and orszag-tang, where close packing
    /// pairs particles; close packed for the shock tubes and the rotor)
    #[arg(long, value_enum)]
    lattice: Option<setup::Lattice>,
    /// MHD formalism of the anisotropic force and induction equations
    #[arg(long, default_value = "average-h", value_parser = clap::value_parser!(Formalism))]
    formalism: Formalism,
    /// replace an existing run in --out (its snapshots and logs are removed)
    #[arg(long)]
    force: bool,
}

/// Options every self-gravity problem takes; the defaults are per problem (its help says).
#[derive(clap::Args)]
struct GravityArgs {
    #[arg(long)]
    out: PathBuf,
    /// number of particles (accepts 1e4)
    #[arg(long, value_parser = parse_count)]
    n: Option<usize>,
    #[arg(long)]
    t_end: Option<f64>,
    /// snapshot interval (default: t_end/10; /30 evrard, /13 boss-bodenheimer, /20 cylinder)
    #[arg(long)]
    dt_out: Option<f64>,
    /// replace an existing run in --out (its snapshots and logs are removed)
    #[arg(long)]
    force: bool,
    /// timesteps: individual block steps (each particle in its own power-of-two bin of
    /// dt_max) or one global step
    #[arg(long, value_enum, default_value = "block")]
    steps: Steps,
}

/// `--steps` of the gravity setups.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Steps {
    Block,
    Global,
}

/// A gravity problem made with `make(n, t_end, dt_out)` from its options and defaults.
fn gravity_setup(
    a: GravityArgs,
    n: usize,
    t_end: f64,
    out_per_run: f64,
    make: impl FnOnce(usize, f64, f64) -> Result<(Particles, RunParams)>,
) -> Result<(PathBuf, bool, (Particles, RunParams))> {
    let t_end = a.t_end.unwrap_or(t_end);
    let (parts, mut params) = make(
        a.n.unwrap_or(n),
        t_end,
        a.dt_out.unwrap_or(t_end / out_per_run),
    )?;
    params.integrator.block_steps = a.steps == Steps::Block;
    Ok((a.out, a.force, (parts, params)))
}

fn mhd_setup(
    a: MhdArgs,
    nx: usize,
    t_end: f64,
    lattice: setup::Lattice,
    make: impl FnOnce(usize, setup::Lattice, f64, Formalism) -> Result<(Particles, RunParams)>,
) -> Result<(PathBuf, bool, (Particles, RunParams))> {
    let (parts, mut params) = make(
        a.nx.unwrap_or(nx),
        a.lattice.unwrap_or(lattice),
        a.t_end.unwrap_or(t_end),
        a.formalism,
    )?;
    if let Some(dt_out) = a.dt_out {
        params.set_dt_out(dt_out);
    }
    Ok((a.out, a.force, (parts, params)))
}

const CP: setup::Lattice = setup::Lattice::Closepacked;
const CUBIC: setup::Lattice = setup::Lattice::Cubic;
const BCC: setup::Lattice = setup::Lattice::Bcc;

fn parse_count(s: &str) -> std::result::Result<usize, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if !((1.0..=1e10).contains(&v) && v.fract() == 0.0) {
        return Err(format!("`{s}` is not a whole number in [1, 1e10]"));
    }
    Ok(v as usize)
}

fn threads(n: Option<usize>) -> Result<()> {
    if let Some(n) = n {
        if n == 0 {
            return Err(Error::param("--threads", "must be at least 1"));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| Error::Usage(format!("cannot start {n} threads: {e}")))?;
    }
    Ok(())
}

/// The `--threads` of the commands that take one.
fn thread_option(command: &Command) -> Option<usize> {
    match command {
        Command::Run { threads, .. }
        | Command::Scan { threads, .. }
        | Command::Validate { threads, .. }
        | Command::Bench { threads, .. } => *threads,
        _ => None,
    }
}

fn execute(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Setup { problem } => {
            let (out, force, made) = match problem {
                Problem::Sod {
                    out,
                    nx,
                    ny,
                    lattice,
                    gamma,
                    t_end,
                    dt_out,
                    force,
                } => (
                    out,
                    force,
                    setup::sod(nx, ny, lattice, gamma, t_end, dt_out)?,
                ),
                Problem::Sedov {
                    out,
                    nx,
                    gamma,
                    t_end,
                    dt_out,
                    force,
                } => (out, force, setup::sedov(nx, gamma, t_end, dt_out)?),
                Problem::Lattice {
                    out,
                    nx,
                    mhd,
                    t_end,
                    dt_out,
                    force,
                } => (out, force, setup::lattice(nx, mhd, t_end, dt_out)?),
                Problem::GravitySphere { args, seed } => {
                    gravity_setup(args, 1000, 1.0, 10.0, |n, t, dt| {
                        sg::gravity_sphere(n, seed, t, dt)
                    })?
                }
                Problem::Freefall {
                    args,
                    lattice,
                    rho_crit,
                } => gravity_setup(args, 10_000, 1.0, 10.0, |n, t, dt| {
                    sg::freefall(n, lattice, rho_crit, t, dt)
                })?,
                Problem::Evrard { args, lattice } => {
                    gravity_setup(args, 10_000, 3.0, 30.0, |n, t, dt| {
                        sg::evrard(n, lattice, t, dt)
                    })?
                }
                Problem::BossBodenheimer {
                    args,
                    lattice,
                    amplitude,
                } => gravity_setup(args, 10_000, 1.3, 13.0, |n, t, dt| {
                    sg::boss_bodenheimer(n, lattice, amplitude, t, dt)
                })?,
                Problem::Cylinder {
                    args,
                    rotation,
                    beta,
                    theta,
                    rho_crit,
                    no_self_gravity,
                    open,
                    formalism,
                } => {
                    let cylinder = sg::Cylinder {
                        rotation,
                        beta,
                        theta_deg: theta,
                        rho_crit,
                        self_gravity: !no_self_gravity,
                        periodic: !open,
                        formalism,
                    };
                    gravity_setup(args, 8000, 10.0, 20.0, |n, t, dt| {
                        sg::cylinder(n, &cylinder, t, dt)
                    })?
                }
                Problem::Collapse {
                    out,
                    n_sphere,
                    theta,
                    mu,
                    r_acc_au,
                    rho_sink,
                    lattice,
                    box_factor,
                    formalism,
                    t_end,
                    t_end_yr,
                    dt_out,
                    steps,
                    force,
                } => {
                    use lodestar::setup::collapse as sc;
                    let mut o = sc::CollapseOptions {
                        n_sphere,
                        theta_deg: theta,
                        mu,
                        r_acc_au,
                        rho_sink_cgs: rho_sink,
                        lattice,
                        box_factor,
                        formalism,
                        t_end_tff: t_end,
                        dt_out_tff: dt_out,
                    };
                    if let Some(years) = t_end_yr {
                        o.t_end_tff = years / sc::free_fall_years();
                    }
                    let (parts, mut params, summary) = sc::collapse(&o)?;
                    params.integrator.block_steps = steps == Steps::Block;
                    println!("{summary}");
                    (out, force, (parts, params))
                }
                Problem::SinkAccretion {
                    args,
                    sink_mass,
                    r_acc,
                } => gravity_setup(args, 4000, 1.0, 10.0, |n, t, dt| {
                    sg::sink_accretion(n, sink_mass, r_acc, t, dt)
                })?,
                Problem::Briowu(a) => mhd_setup(a, 256, 0.1, CP, mhd::briowu)?,
                Problem::RyuJones2a(a) => mhd_setup(a, 256, 0.2, CP, mhd::ryu_jones_2a)?,
                Problem::Alfven(a) => mhd_setup(a, 32, 1.0, BCC, mhd::alfven)?,
                Problem::OrszagTang(a) => mhd_setup(a, 128, 1.0, CUBIC, mhd::orszag_tang)?,
                Problem::CurrentLoop(a) => mhd_setup(a, 128, 2.0, CUBIC, mhd::current_loop)?,
                Problem::Rotor(a) => mhd_setup(a, 128, 0.15, CP, mhd::rotor)?,
                Problem::DivbBlob { args, at_rest } => {
                    mhd_setup(args, 100, 0.1, CUBIC, |nx, l, t, f| {
                        mhd::divb_blob(nx, l, t, !at_rest, f)
                    })?
                }
            };
            let (parts, params) = made;
            let n = parts.len();
            let problem = params.run.problem.clone();
            setup::write_setup(&out, parts, params, force)?;
            println!(
                "{problem}: {n} particles -> {}/run.toml, {}",
                out.display(),
                snapshot::snapshot_path(&out, 0).display()
            );
        }
        Command::Scan {
            theta,
            out,
            n_sphere,
            mu,
            r_acc_au,
            formalism,
            t_end,
            dt_out,
            times_yr,
            threads: _,
        } => {
            let base = lodestar::setup::collapse::CollapseOptions {
                n_sphere,
                mu,
                r_acc_au,
                formalism,
                t_end_tff: t_end,
                dt_out_tff: dt_out,
                ..Default::default()
            };
            let report = lodestar::scan::scan(
                &out,
                &theta,
                &base,
                &lodestar::analyse::AnalyseOptions {
                    v_threshold_kms: 1.0,
                    disc_radius_au: 100.0,
                    max_radius_au: 2000.0,
                },
                &times_yr,
                true,
            )?;
            println!(
                "{:>8} {:>10} {:>10} {:>9} {:>9} {:>12}  run",
                "theta", "m_sink", "m_out", "v_max", "opening", "jet-field"
            );
            for (th, dir, row) in &report.runs {
                if let Some(r) = row {
                    let f = &r.outflow;
                    println!(
                        "{th:8.1} {:10.4} {:10.3e} {:9.3} {:9.1} {:12.1}  {}",
                        r.sink_mass,
                        f.mass,
                        f.v_max,
                        f.opening_angle,
                        f.angle_jet_field,
                        dir.display()
                    );
                }
            }
            for f in report.figures {
                println!("{}", f.display());
            }
        }
        Command::Export {
            snapshot: path,
            format,
            output,
        } => {
            let snap = snapshot::read(&path)?;
            if format == "phantom" {
                lodestar::export::write_phantom(&snap, &output)?;
            } else {
                lodestar::export::write_swift(&snap, &output)?;
            }
            println!("{} -> {} ({format})", path.display(), output.display());
        }
        Command::Analyse {
            dir,
            v_threshold,
            disc_radius,
            max_radius,
        } => {
            let (rows, path) = lodestar::analyse::analyse_run(
                &dir,
                &lodestar::analyse::AnalyseOptions {
                    v_threshold_kms: v_threshold,
                    disc_radius_au: disc_radius,
                    max_radius_au: max_radius,
                },
            )?;
            println!(
                "{:>12} {:>5} {:>10} {:>10} {:>8} {:>8} {:>10} {:>10} {:>8} {:>8} {:>8}",
                "time",
                "sinks",
                "m_sink",
                "m_out",
                "v_max",
                "v_99",
                "m_above",
                "m_below",
                "vz_peak",
                "open",
                "jet-B"
            );
            for r in &rows {
                let f = &r.outflow;
                println!(
                    "{:12.5e} {:5} {:10.3e} {:10.3e} {:8.3} {:8.3} {:10.3e} {:10.3e} {:8.3} {:8.1} {:8.1}",
                    r.time,
                    r.n_sinks,
                    r.sink_mass,
                    f.mass,
                    f.v_max,
                    f.v_p99,
                    f.mass_above,
                    f.mass_below,
                    f.v_above.max(f.v_below),
                    f.opening_angle,
                    f.angle_jet_field
                );
            }
            println!("-> {}", path.display());
        }
        Command::Run {
            params,
            threads: _,
            resume,
            quiet,
        } => {
            let s = simulation::run(&params, resume, !quiet)?;
            if !quiet {
                let c = s.counters;
                println!(
                    "done: t = {:.6e} after {} steps, {} snapshots, {:.1} s wall; {:.3e} particle-updates/s (density {:.1} s, force {:.1} s, gravity {:.1} s, tree {:.1} s)",
                    s.time,
                    s.steps,
                    s.snapshots.len(),
                    s.wall_seconds,
                    c.particle_updates as f64 / s.wall_seconds,
                    c.density_seconds,
                    c.force_seconds,
                    c.gravity_seconds,
                    c.tree_seconds
                );
            }
        }
        Command::Info { snapshot: path } => {
            let snap = snapshot::read(&path)?;
            let t = lodestar::diagnostics::totals(&snap.parts, &snap.params);
            println!("snapshot   {}", path.display());
            println!("problem    {}", snap.problem);
            println!("time       {:.9e}", snap.state.time);
            println!("step       {}", snap.state.step);
            println!("particles  {}", snap.parts.len());
            println!(
                "units      udist {:.6e} cm, umass {:.6e} g, utime {:.6e} s, umagfd {:.6e} G (G = μ0 = 1)",
                snap.units.udist,
                snap.units.umass,
                snap.units.utime(),
                snap.units.umagfd()
            );
            println!("eos        {:?}, gamma {}", snap.eos.kind, snap.eos.gamma);
            println!(
                "energies   ekin {:.9e}  etherm {:.9e}  emag {:.9e}  epot {:.9e}  epsi {:.9e}  etot {:.9e}",
                t.ekin, t.etherm, t.emag, t.epot, t.epsi, t.etot
            );
            let sk = &snap.parts.sinks;
            for s in 0..sk.len() {
                let x = sk.position(s);
                println!(
                    "sink {:<5} m {:.6e}  r_acc {:.4e}  at ({:.4e}, {:.4e}, {:.4e})  accreted {:.6e}  formed t = {:.6e}",
                    sk.id[s], sk.mass[s], sk.r_acc[s], x[0], x[1], x[2], sk.m_accreted[s], sk.t_form[s]
                );
            }
            if let Some(m) = &snap.params.mhd {
                println!(
                    "mhd        {} formalism; h|div B|/|B| mean {:.3e}, max {:.3e}",
                    m.formalism.name(),
                    t.divb_mean,
                    t.divb_max
                );
            }
            println!(
                "momentum   ({:.6e}, {:.6e}, {:.6e})",
                t.momentum[0], t.momentum[1], t.momentum[2]
            );
            println!("rho_max    {:.6e}   v_max {:.6e}", t.rho_max, t.v_max);
        }
        Command::Render {
            snapshot: path,
            quantity,
            project,
            slice,
            half_width,
            pixels,
            linear,
            output,
        } => {
            let snap = snapshot::read(&path)?;
            let view = lodestar::figures::parse_view(project.as_deref(), slice.as_deref())?;
            let total = lodestar::figures::render_snapshot(
                &snap, quantity, view, half_width, pixels, !linear, &output,
            )?;
            if quantity == RenderQuantity::Density && matches!(view, View::Project { .. }) {
                println!(
                    "{} (mass in frame {total:.6e} code units)",
                    output.display()
                );
            } else {
                println!("{}", output.display());
            }
        }
        Command::Figures {
            which,
            runs,
            times,
            times_yr,
            half_width_au,
            accretion_years,
            output,
        } => {
            let written = if which == "cylinder" {
                lodestar::figures::cylinder(&runs, &times, &output)?
            } else {
                lodestar::figures::collapse(
                    &runs,
                    &times_yr,
                    half_width_au,
                    accretion_years,
                    &output,
                )?
            };
            for path in written {
                println!("{}", path.display());
            }
        }
        Command::Plot {
            snapshot: path,
            quantity,
            against,
            output,
        } => {
            let snap = snapshot::read(&path)?;
            lodestar::plot::profile(&snap, quantity, against, &output)?;
            println!("{}", output.display());
        }
        Command::Validate {
            suite,
            out,
            quick,
            formalism,
            only,
            threads: _,
        } => {
            if !only.is_empty() && suite != "mhd" {
                return Err(Error::param(
                    "--only",
                    format!("selects problems of the mhd suite only, not of `{suite}`"),
                ));
            }
            let report = match suite.as_str() {
                "gravity" => lodestar::validate::gravity::gravity(&out, quick)?,
                "collapse" => {
                    let (n, r_acc) = if quick { (10_000, 5.0) } else { (30_000, 1.0) };
                    lodestar::validate::collapse::validate(&out, n, r_acc)?
                }
                _ => lodestar::validate::mhd(&out, quick, formalism, &only)?,
            };
            let missed = report.checks.iter().filter(|c| !c.pass).count();
            println!(
                "{} of {} figures within their targets",
                report.checks.len() - missed,
                report.checks.len()
            );
            if missed > 0 {
                return Err(Error::Physics(format!(
                    "{missed} figures missed their targets (MISS lines above)"
                )));
            }
        }
        Command::Bench {
            problem,
            physics,
            n,
            threads: _,
            repeats,
            no_scalar,
        } => {
            if problem != "lattice" {
                return Err(Error::param(
                    "--problem",
                    format!("unknown benchmark problem `{problem}` (available: lattice)"),
                ));
            }
            let (mhd, gravity) = match physics.as_str() {
                "hydro" => (false, false),
                "mhd" => (true, false),
                "hydro+gravity" => (false, true),
                "mhd+gravity" => (true, true),
                "gravity" => {
                            let sizes: Vec<usize> = [10_000, 100_000, 1_000_000]
                        .into_iter()
                        .filter(|&s| s <= n.max(10_000))
                        .collect();
                    print!("{}", bench::render_gravity(&bench::gravity(&sizes, repeats)?));
                    return Ok(());
                }
                other => {
                    return Err(Error::param(
                        "--physics",
                        format!("unknown `{other}` (available: hydro, mhd, hydro+gravity, mhd+gravity, gravity)"),
                    ))
                }
            };
            let report = bench::run(n, mhd, gravity, repeats, !no_scalar)?;
            print!("{}", report.render());
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    // a closed stdout (`lodestar analyse RUN | head`) ends the program quietly, as it does
    // any Unix tool, instead of a panic in println!
    // SAFETY: restoring the default disposition of a signal at start-up, before any thread
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    // the command runs on a worker of the pool, so that every parallel loop of the passes
    // starts in-worker instead of handing its work to the pool and putting this thread to
    // sleep until it is done: with block steps a tick has dozens of small loops
    let result = threads(thread_option(&cli.command)).and_then(|()| rayon::scope(|_| execute(cli)));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lodestar: error: {e}");
            ExitCode::FAILURE
        }
    }
}
