//! Initial conditions: `sod`, `sedov` and `lattice` (tests.md H1, H2; the benchmark box).
//! A setup writes DIR/run.toml with every parameter of the run and DIR/snap_00000.h5 with
//! converged smoothing lengths and densities.

use crate::error::{Error, Result};
use crate::params::{
    Conductivity, DensityParams, Domain, EosKind, EosParams, IntegratorParams, RunParams,
    RunSection, Viscosity,
};
use crate::particles::Particles;
use crate::resources;
use crate::simulation::{Simulation, ACCRETION_LOG, EVOLUTION_LOG, SINK_LOG};
use crate::snapshot::{self, snapshot_path, IntegratorState};
use crate::units::Units;
use lodestar_kernels::cubic;
use std::path::Path;

pub mod collapse;
pub mod gravity;
pub mod mhd;

pub const HFACT: f64 = 1.2;

/// Parameters shared by the dimensionless adiabatic verification problems.
pub fn adiabatic_params(
    problem: &str,
    gamma: f64,
    domain: Domain,
    t_end: f64,
    dt_out: f64,
) -> RunParams {
    let mut params = RunParams {
        run: RunSection {
            problem: problem.to_string(),
            t_end,
            dt_out,
            dt_log: 0.0,
        },
        units: Units::DIMENSIONLESS,
        domain,
        eos: EosParams {
            kind: EosKind::Adiabatic,
            gamma,
            rho_c1: 0.0,
            rho_c2: 0.0,
        },
        // tests.md H1: α = 1 (β = 2α), α_u = 1, no switch, for the reference solutions
        viscosity: Viscosity {
            switch: false,
            alpha: 1.0,
            alpha_min: 0.1,
            alpha_max: 1.0,
        },
        conductivity: Conductivity { alpha_u: 1.0 },
        density: DensityParams {
            hfact: HFACT,
            tol: 1e-4,
        },
        integrator: IntegratorParams {
            tol: 1e-5,
            c_courant: 0.3,
            c_force: 0.3,
            // set with the interval below
            dt_max: t_end,
            dt_initial: 0.0,
            step_bins: false,
            block_steps: false,
            neighbour_limiter: true,
        },
        mhd: None,
        gravity: None,
        sinks: None,
    };
    params.set_dt_out(dt_out);
    params
}

/// Particle arrangement of a uniform region.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Lattice {
    /// simple cubic, spacing Δx
    Cubic,
    /// hexagonal close packed (ABAB layers of triangular rows), nearest neighbours at Δx
    Closepacked,
    /// body-centred cubic, cube axes along x, y, z, nearest neighbours at Δx (cube side
    /// 2Δx/√3): SPH pressure holds it stable at η = 1.2, where the simple cubic (and fcc)
    /// lattice has modes that grow (docs/validation.md, M3)
    Bcc,
}

impl Lattice {
    /// Spacing between rows (y) and layers (z) in units of Δx.
    pub fn row_layer(self) -> (f64, f64) {
        match self {
            Lattice::Cubic => (1.0, 1.0),
            Lattice::Closepacked => (0.75f64.sqrt(), (2.0f64 / 3.0).sqrt()),
            Lattice::Bcc => (2.0 / 3f64.sqrt(), 1.0 / 3f64.sqrt()),
        }
    }

    /// Spacing of the sites along a row (x) in units of Δx.
    pub fn along_row(self) -> f64 {
        match self {
            Lattice::Cubic | Lattice::Closepacked => 1.0,
            Lattice::Bcc => 2.0 / 3f64.sqrt(),
        }
    }

    /// Volume per particle in units of Δx³.
    pub fn cell_volume(self) -> f64 {
        let (r, l) = self.row_layer();
        self.along_row() * r * l
    }

    /// The even number of rows (`spacing` = the row or layer spacing in units of Δx) nearest
    /// to `n` mean particle spacings: a slab `n` particles thick on any lattice.
    pub fn rows_for(self, n: usize, spacing: f64) -> usize {
        let rows = n as f64 * self.cell_volume().cbrt() / spacing;
        ((rows / 2.0).round() as usize).max(1) * 2
    }
}

/// Appends a lattice of nearest-neighbour spacing `dx` filling [lo, hi), periodic over that
/// region: the row and layer spacings are stretched slightly so that whole numbers fit;
/// mass `m` each;
/// `state(x)` gives each particle's velocity and u. Refuses a lattice too large for this
/// machine's memory before allocating it.
pub fn fill_lattice(
    p: &mut Particles,
    kind: Lattice,
    lo: [f64; 3],
    hi: [f64; 3],
    dx: f64,
    m: f64,
    state: impl Fn([f64; 3]) -> ([f64; 3], f64),
) -> Result<()> {
    let (row, layer) = kind.row_layer();
    let nominal = [kind.along_row() * dx, row * dx, layer * dx];
    let len: [f64; 3] = std::array::from_fn(|d| hi[d] - lo[d]);
    // whole (and, close packed, even) numbers of rows and layers, stretched to fit exactly
    let n: [usize; 3] = std::array::from_fn(|d| {
        let n = (len[d] / nominal[d]).round().max(1.0) as usize;
        match kind {
            Lattice::Closepacked if d > 0 => n.div_ceil(2) * 2,
            Lattice::Bcc if d == 2 => n.div_ceil(2) * 2,
            _ => n,
        }
    });
    let sites = n.iter().fold(1usize, |a, &b| a.saturating_mul(b));
    p.reserve(
        sites,
        &format!("a lattice of {}×{}×{} sites", n[0], n[1], n[2]),
    )?;
    let step: [f64; 3] = std::array::from_fn(|d| len[d] / n[d] as f64);
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                let (ox, oy) = match kind {
                    Lattice::Cubic => (0.5, 0.5),
                    Lattice::Closepacked => (
                        0.25 + 0.5 * (j % 2) as f64 + 0.5 * (k % 2) as f64,
                        0.25 + (k % 2) as f64 / 3.0,
                    ),
                    // square layers of side 2Δx/√3, every other one shifted to the centres
                    Lattice::Bcc => {
                        let shift = 0.25 + 0.5 * (k % 2) as f64;
                        (shift, shift)
                    }
                };
                let local = [
                    (i as f64 + ox) * step[0],
                    (j as f64 + oy) * step[1],
                    (k as f64 + 0.5) * step[2],
                ];
                let x: [f64; 3] = std::array::from_fn(|d| lo[d] + local[d].rem_euclid(len[d]));
                let (v, u) = state(x);
                let id = p.len() as u64;
                p.push(id, m, x, v, u, HFACT * dx * kind.cell_volume().cbrt());
            }
        }
    }
    Ok(())
}

/// Appends a cubic lattice of spacing `dx` filling [lo, hi) (cell-centred).
pub fn cubic_lattice(
    p: &mut Particles,
    lo: [f64; 3],
    hi: [f64; 3],
    dx: f64,
    m: f64,
    state: impl Fn([f64; 3]) -> ([f64; 3], f64),
) -> Result<()> {
    fill_lattice(p, Lattice::Cubic, lo, hi, dx, m, state)
}

/// The particles of `outer` outside a region and those of `inner` inside it (`inside(x)`),
/// each keeping its lattice's mass and h, with (v, u, B) from `state(x, inside)`: a region
/// of another density on its own lattice (MHD enabled).
pub fn combine_regions(
    outer: &Particles,
    inner: &Particles,
    inside: impl Fn([f64; 3]) -> bool,
    state: impl Fn([f64; 3], bool) -> ([f64; 3], f64, [f64; 3]),
) -> Particles {
    let mut p = Particles::default();
    p.enable_mhd();
    for (src, in_region) in [(outer, false), (inner, true)] {
        for i in 0..src.len() {
            let x = [src.pos[0][i], src.pos[1][i], src.pos[2][i]];
            if inside(x) != in_region {
                continue;
            }
            let (v, u, b) = state(x, in_region);
            let id = p.len();
            p.push(id as u64, src.mass[i], x, v, u, src.h[i]);
            for (component, &b_d) in p.bfield.iter_mut().zip(&b) {
                component[id] = b_d;
            }
        }
    }
    p
}

/// One side of a shock tube.
#[derive(Clone, Copy, Debug)]
pub struct TubeState {
    pub rho: f64,
    pub pressure: f64,
    pub v: [f64; 3],
    /// B (code units, μ0 = 1); ignored by hydrodynamic tubes
    pub b: [f64; 3],
}

/// A shock tube as a thin periodic 3D slab: `left` for −1 ≤ x < 0, `right` for 0 ≤ x < 1.
/// The box is periodic, so a mirrored Riemann problem sits at x = ±1; its waves stay
/// outside |x| < 0.6 over the standard run times of Sod and Brio–Wu (Ryu–Jones 2a's fast
/// wave from x = −1 reaches x = −0.41 by t = 0.2). `nx` counts particles per 0.5 in x on the
/// left; the slab is `ny` left rows (and layers) thick in y and z. Where ρ_L/ρ_R is a cube
/// (8 for Sod and Brio–Wu) the masses are equal and the right lattice is coarser; otherwise
/// both sides share the lattice and the masses differ. A tube with a field has MHD arrays;
/// the caller adds the [`crate::params::MhdParams`].
#[allow(clippy::too_many_arguments)]
pub fn shock_tube(
    problem: &str,
    left: TubeState,
    right: TubeState,
    gamma: f64,
    nx: usize,
    ny: usize,
    lattice: Lattice,
    t_end: f64,
    dt_out: f64,
) -> Result<(Particles, RunParams)> {
    if nx < 8 || !nx.is_multiple_of(2) {
        return Err(Error::param(
            "--nx",
            format!("need an even number ≥ 8, got {nx}"),
        ));
    }
    if ny < 12 || !ny.is_multiple_of(4) {
        return Err(Error::param(
            "--ny",
            format!("need a multiple of 4, ≥ 12, got {ny}"),
        ));
    }
    let dx = 0.5 / nx as f64;
    let (row, layer) = lattice.row_layer();
    let (wy, wz) = (ny as f64 * row * dx, ny as f64 * layer * dx);
    let domain = Domain {
        periodic: true,
        min: [-1.0, -0.5 * wy, -0.5 * wz],
        max: [1.0, 0.5 * wy, 0.5 * wz],
    };
    let ratio = (left.rho / right.rho).cbrt();
    let (coarsen, mass_ratio) = if (ratio - 2.0).abs() < 1e-9 {
        (2.0, 1.0)
    } else {
        (1.0, right.rho / left.rho)
    };
    let m = left.rho * lattice.cell_volume() * dx.powi(3);
    let mut p = Particles::with_capacity(4 * nx * ny * ny + nx * ny * ny / 2)?;
    let (lo, hi) = (domain.min, domain.max);
    let u = |s: &TubeState| s.pressure / ((gamma - 1.0) * s.rho);
    fill_lattice(&mut p, lattice, lo, [0.0, hi[1], hi[2]], dx, m, |_| {
        (left.v, u(&left))
    })?;
    let n_left = p.len();
    fill_lattice(
        &mut p,
        lattice,
        [0.0, lo[1], lo[2]],
        hi,
        coarsen * dx,
        m * mass_ratio,
        |_| (right.v, u(&right)),
    )?;
    if left.b.iter().chain(&right.b).any(|&b| b != 0.0) {
        p.enable_mhd();
        for i in 0..p.len() {
            let s = if i < n_left { &left } else { &right };
            for d in 0..3 {
                p.bfield[d][i] = s.b[d];
            }
        }
    }
    let params = adiabatic_params(problem, gamma, domain, t_end, dt_out);
    Ok((p, params))
}

/// Sod shock tube (tests.md H1): (ρ, P) = (1, 1) | (0.125, 0.1), at rest.
pub fn sod(
    nx: usize,
    ny: usize,
    lattice: Lattice,
    gamma: f64,
    t_end: f64,
    dt_out: f64,
) -> Result<(Particles, RunParams)> {
    let state = |rho, pressure| TubeState {
        rho,
        pressure,
        v: [0.0; 3],
        b: [0.0; 3],
    };
    shock_tube(
        "sod",
        state(1.0, 1.0),
        state(0.125, 0.1),
        gamma,
        nx,
        ny,
        lattice,
        t_end,
        dt_out,
    )
}

/// Lattice spacing and domain of an nx³ lattice filling the periodic unit box [−½, ½]³.
pub fn unit_box(nx: usize) -> Result<(f64, Domain)> {
    if nx < 8 {
        return Err(Error::param("--nx", format!("need at least 8, got {nx}")));
    }
    let domain = Domain {
        periodic: true,
        min: [-0.5; 3],
        max: [0.5; 3],
    };
    Ok((1.0 / nx as f64, domain))
}

/// Sedov–Taylor blast (tests.md H2): ρ = 1 on an nx³ cubic lattice in the periodic unit box,
/// E = 1 of thermal energy kernel-weighted over r < 2ηΔx (W with h = ηΔx), u ≈ 0 elsewhere.
pub fn sedov(nx: usize, gamma: f64, t_end: f64, dt_out: f64) -> Result<(Particles, RunParams)> {
    let (dx, domain) = unit_box(nx)?;
    let m = dx.powi(3);
    let mut p = Particles::with_capacity(nx * nx * nx)?;
    let h_dep = HFACT * dx;
    cubic_lattice(&mut p, domain.min, domain.max, dx, m, |_| ([0.0; 3], 0.0))?;
    let r = |i: usize| (0..3).map(|d| p.pos[d][i].powi(2)).sum::<f64>().sqrt();
    let weights: Vec<f64> = (0..p.len()).map(|i| cubic::w(r(i), h_dep)).collect();
    let wsum: f64 = weights.iter().sum();
    let u_floor = 1e-8;
    for (i, w) in weights.iter().enumerate() {
        p.u[i] = u_floor + w / (wsum * m);
    }
    let mut params = adiabatic_params("sedov", gamma, domain, t_end, dt_out);
    // the absolute RKF tolerance is set for u ~ 1; the blast starts with u ~ 10³
    params.integrator.tol = 1e-3;
    Ok((p, params))
}

/// Uniform periodic box for benchmarks: ρ = 1, u = 1, a smooth velocity field with
/// compression (so viscosity and the switch work), nx³ particles on a cubic lattice; with
/// `mhd`, a smooth field of plasma β ≈ 4 and the paper's MHD settings.
pub fn lattice(nx: usize, mhd: bool, t_end: f64, dt_out: f64) -> Result<(Particles, RunParams)> {
    let (dx, domain) = unit_box(nx)?;
    let tau = 2.0 * std::f64::consts::PI;
    let mut p = Particles::with_capacity(nx * nx * nx)?;
    cubic_lattice(&mut p, domain.min, domain.max, dx, dx.powi(3), |x| {
        let v = [
            0.1 * (tau * x[1]).sin(),
            0.1 * (tau * x[2]).sin(),
            0.1 * (tau * x[0]).sin() + 0.05 * (tau * x[2]).sin(),
        ];
        (v, 1.0)
    })?;
    let mut params = adiabatic_params("lattice", 5.0 / 3.0, domain, t_end, dt_out);
    params.viscosity.switch = true;
    if mhd {
        params.mhd = Some(crate::params::MhdParams::paper(
            crate::params::Formalism::AverageH,
        ));
        p.enable_mhd();
        for i in 0..p.len() {
            let x = [p.pos[0][i], p.pos[1][i], p.pos[2][i]];
            p.bfield[0][i] = 0.4 + 0.1 * (tau * x[1]).sin();
            p.bfield[1][i] = 0.1 * (tau * x[2]).cos();
            p.bfield[2][i] = 0.2 + 0.1 * (tau * x[0]).sin();
        }
    }
    Ok((p, params))
}

/// A uniform field B = B0 (sin θ, 0, cos θ), θ = `theta_deg` from the rotation axis (z)
/// towards x, on every particle; `--theta` must lie in [0, 180] degrees.
pub(crate) fn tilted_field(p: &mut Particles, b0: f64, theta_deg: f64) -> Result<()> {
    if !(0.0..=180.0).contains(&theta_deg) {
        return Err(Error::param(
            "--theta",
            format!("must lie in [0, 180] degrees, got {theta_deg}"),
        ));
    }
    let theta = theta_deg.to_radians();
    p.enable_mhd();
    p.bfield[0].fill(b0 * theta.sin());
    p.bfield[2].fill(b0 * theta.cos());
    Ok(())
}

/// The state a run starts from, as `setup` writes it: viscosity α at its initial value, the
/// particles in Morton order, the field's initial ψ and ∇B, h and ρ converged and the
/// derivatives evaluated.
pub fn start(mut parts: Particles, params: RunParams) -> Result<Simulation> {
    parts.alpha.fill(params.viscosity.alpha);
    let mut sim = Simulation::new(parts, params, IntegratorState::START);
    sim.reorder();
    if sim.parts.mhd {
        sim.init_field()?;
    }
    sim.evaluate()?;
    Ok(sim)
}

/// Converges h and ρ, then writes DIR/run.toml and DIR/snap_00000.h5 (refusing to overwrite
/// an existing run).
pub fn write_setup(dir: &Path, parts: Particles, params: RunParams, force: bool) -> Result<()> {
    params.validate()?;
    let toml_path = dir.join("run.toml");
    if !force && (toml_path.exists() || snapshot_path(dir, 0).exists()) {
        return Err(Error::Usage(format!(
            "{} already holds a run; choose another --out or pass --force",
            dir.display()
        )));
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    resources::ensure_simulation_fits("setting up", parts.len())?;
    let sim = start(parts, params)?;
    if force {
        clear_run(dir)?;
    }
    snapshot::write(&snapshot_path(dir, 0), &sim.parts, &sim.state, &sim.params)?;
    snapshot::write_atomic(&toml_path, sim.params.to_toml().as_bytes())
}

/// Removes what an earlier run left in `dir` (its snapshots after the first and its logs),
/// so that a forced setup starts a fresh run: `run` would otherwise refuse the directory,
/// and `run --resume` would continue the old run.
fn clear_run(dir: &Path) -> Result<()> {
    let stale = snapshot::list_snapshots(dir)?
        .into_iter()
        .filter(|(i, _)| *i > 0)
        .map(|(_, path)| path);
    let logs = [EVOLUTION_LOG, SINK_LOG, ACCRETION_LOG].map(|name| dir.join(name));
    for path in stale.chain(logs.into_iter().filter(|p| p.exists())) {
        std::fs::remove_file(&path).map_err(|e| Error::io(&path, e))?;
    }
    Ok(())
}
