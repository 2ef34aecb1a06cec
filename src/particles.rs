//! The particle store: structure of arrays, one contiguous `Vec` per component, with
//! stable ids. Every per-particle array is listed once, in [`Particles::arrays_mut`], so
//! reordering (Morton sort) and I/O cannot miss one.

use crate::error::Result;
use crate::resources::{ensure_memory, STATE_BYTES};
use rayon::prelude::*;
use std::ops::Range;

/// Gas particle type (Phantom's igas = 1).
pub const TYPE_GAS: i8 = 1;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Particles {
    /// stable particle id (`iorig`)
    pub id: Vec<u64>,
    /// particle type (1 = gas)
    pub itype: Vec<i8>,
    pub mass: Vec<f64>,
    pub pos: [Vec<f64>; 3],
    pub vel: [Vec<f64>; 3],
    /// specific internal energy; for isothermal and barotropic runs it fixes c_s² = (2/3) u
    pub u: Vec<f64>,
    /// viscosity parameter α (Morris & Monaghan switch)
    pub alpha: Vec<f64>,
    /// smoothing length
    pub h: Vec<f64>,
    // --- from the density pass ---
    pub rho: Vec<f64>,
    /// grad-h term Ω (paper eq. 16)
    pub omega: Vec<f64>,
    pub divv: Vec<f64>,
    pub curlv: [Vec<f64>; 3],
    /// gravitational grad-h term ζ = (∂h/∂ρ) Σ_b m_b ∂φ_ab/∂h (spec §2; self-gravity only)
    pub zeta: Vec<f64>,
    /// gravitational potential Φ_a of the gas and sinks at the particle (E_grav = ½ Σ m Φ)
    pub gpot: Vec<f64>,
    // --- derivatives: the latest evaluation (FSAL k1 of the next step) ---
    pub acc: [Vec<f64>; 3],
    pub du: Vec<f64>,
    pub dalpha: Vec<f64>,
    /// the particle's current timestep
    pub dt: Vec<f64>,
    // --- magnetic fields (empty unless `mhd`) ---
    /// whether the MHD arrays below are allocated
    pub mhd: bool,
    /// B/ρ, the evolved field variable (paper eq. 20)
    pub b_rho: [Vec<f64>; 3],
    /// the evolved cleaning field: ψ/c_h (default) or ψ (`mhd.psi_form`)
    pub psi: Vec<f64>,
    /// B = ρ (B/ρ), set after the density pass
    pub bfield: [Vec<f64>; 3],
    /// ∇·B, difference form (the one the cleaning uses)
    pub divb: Vec<f64>,
    /// ∇·B, symmetric form (the Børve source term ρ D_a)
    pub divb_sym: Vec<f64>,
    /// ∇×B (μ0 J)
    pub curlb: [Vec<f64>; 3],
    /// resistivity parameter α_B (Tricco & Price 2013 switch, set each evaluation)
    pub alpha_b: Vec<f64>,
    pub dbrho: [Vec<f64>; 3],
    pub dpsi: Vec<f64>,
    /// the sink particles (not gas: none of the arrays above holds them)
    pub sinks: crate::sinks::Sinks,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    /// Empty store with room for `n` particles, refused where this machine's memory cannot
    /// hold them.
    pub fn with_capacity(n: usize) -> Result<Self> {
        let mut p = Particles::default();
        p.reserve(n, &format!("allocating {n} particles"))?;
        Ok(p)
    }

    /// Room for `n` more particles (`what` names them in the error), refused before it is
    /// allocated where this machine's memory cannot hold them.
    pub fn reserve(&mut self, n: usize, what: &str) -> Result<()> {
        let total = self.len() as u64 + n as u64;
        let held = self.len() as u64 * STATE_BYTES;
        ensure_memory(what, total, STATE_BYTES, held)?;
        self.id.reserve(n);
        self.itype.reserve(n);
        for a in self.arrays_mut() {
            a.reserve(n);
        }
        Ok(())
    }

    /// Appends a gas particle at rest-frame state; derived fields start at zero.
    pub fn push(&mut self, id: u64, mass: f64, pos: [f64; 3], vel: [f64; 3], u: f64, h: f64) {
        self.id.push(id);
        self.itype.push(TYPE_GAS);
        for a in self.arrays_mut() {
            a.push(0.0);
        }
        let i = self.len() - 1;
        self.mass[i] = mass;
        self.u[i] = u;
        self.h[i] = h;
        self.omega[i] = 1.0;
        for k in 0..3 {
            self.pos[k][i] = pos[k];
            self.vel[k][i] = vel[k];
        }
    }

    /// Every f64 per-particle array, each exactly once.
    pub fn arrays_mut(&mut self) -> Vec<&mut Vec<f64>> {
        let [px, py, pz] = &mut self.pos;
        let [vx, vy, vz] = &mut self.vel;
        let [cx, cy, cz] = &mut self.curlv;
        let [ax, ay, az] = &mut self.acc;
        let mut arrays: Vec<&mut Vec<f64>> = vec![
            &mut self.mass,
            px,
            py,
            pz,
            vx,
            vy,
            vz,
            &mut self.u,
            &mut self.alpha,
            &mut self.h,
            &mut self.rho,
            &mut self.omega,
            &mut self.divv,
            &mut self.zeta,
            &mut self.gpot,
            cx,
            cy,
            cz,
            ax,
            ay,
            az,
            &mut self.du,
            &mut self.dalpha,
            &mut self.dt,
        ];
        if self.mhd {
            let [bx, by, bz] = &mut self.b_rho;
            let [fx, fy, fz] = &mut self.bfield;
            let [jx, jy, jz] = &mut self.curlb;
            let [dx, dy, dz] = &mut self.dbrho;
            arrays.extend([
                bx,
                by,
                bz,
                &mut self.psi,
                fx,
                fy,
                fz,
                &mut self.divb,
                &mut self.divb_sym,
                jx,
                jy,
                jz,
                &mut self.alpha_b,
                dx,
                dy,
                dz,
                &mut self.dpsi,
            ]);
        }
        arrays
    }

    /// |B|² of particle i (0 without MHD arrays).
    pub fn b2(&self, i: usize) -> f64 {
        if self.mhd {
            (0..3).map(|d| self.bfield[d][i].powi(2)).sum()
        } else {
            0.0
        }
    }

    /// Allocates the MHD arrays (zero field) for the current particles.
    pub fn enable_mhd(&mut self) {
        if self.mhd {
            return;
        }
        self.mhd = true;
        let n = self.len();
        for a in self.arrays_mut() {
            a.resize(n, 0.0);
        }
    }

    /// Keeps the particles with `keep[i]` (in order) and drops the rest (accretion).
    pub fn retain(&mut self, keep: &[bool]) {
        self.rearrange(&Removal::new(keep));
    }

    /// Reorders every array so that new index i holds old index `order[i]`.
    pub fn permute(&mut self, order: &[usize]) {
        self.rearrange(&Reorder::new(order));
    }

    fn rearrange(&mut self, r: &impl Rearrangement) {
        r.apply(&mut self.id);
        r.apply(&mut self.itype);
        self.arrays_mut().into_par_iter().for_each(|a| r.apply(a));
    }

    /// Bytes of particle state per particle.
    pub fn bytes_per_particle(&mut self) -> usize {
        8 + 1 + 8 * self.arrays_mut().len()
    }
}

/// A change of the particle set applied alike to each of its arrays.
pub(crate) trait Rearrangement: Sync {
    fn apply<T: Copy>(&self, v: &mut Vec<T>);
}

/// Dropping the entries without `keep[i]` from arrays of one entry per flag, the others kept
/// in order. Accretion drops a few particles of many: each array moves only what lies
/// after the first of them, a run at a time.
pub(crate) struct Removal {
    /// the dropped indices, in order
    dropped: Vec<usize>,
}

impl Removal {
    pub(crate) fn new(keep: &[bool]) -> Self {
        Removal {
            dropped: (0..keep.len()).filter(|&i| !keep[i]).collect(),
        }
    }
}

impl Rearrangement for Removal {
    fn apply<T: Copy>(&self, v: &mut Vec<T>) {
        let Some(&first) = self.dropped.first() else {
            return;
        };
        let mut write = first;
        for (k, &d) in self.dropped.iter().enumerate() {
            let run_end = self.dropped.get(k + 1).copied().unwrap_or(v.len());
            v.copy_within(d + 1..run_end, write);
            write += run_end - d - 1;
        }
        v.truncate(write);
    }
}

/// A reordering of arrays (new index i holds old index `order[i]`). A re-sort of particles
/// that have drifted a little leaves most of them where they were: each array is touched
/// only where an entry moves.
pub(crate) struct Reorder<'a> {
    order: &'a [usize],
    /// the indices whose entry changes
    moved: Vec<usize>,
}

impl<'a> Reorder<'a> {
    pub(crate) fn new(order: &'a [usize]) -> Self {
        Reorder {
            order,
            moved: (0..order.len()).filter(|&i| order[i] != i).collect(),
        }
    }
}

impl Rearrangement for Reorder<'_> {
    fn apply<T: Copy>(&self, v: &mut Vec<T>) {
        let values: Vec<T> = self.moved.iter().map(|&i| v[self.order[i]]).collect();
        for (&i, x) in self.moved.iter().zip(values) {
            v[i] = x;
        }
    }
}

/// Which particles an evaluation gives new derivatives (spec §11): all of them (global
/// steps) or the active set of a block step. Inactive particles serve as neighbours only,
/// with their predicted state, and keep their derivatives.
#[derive(Clone, Copy, Debug)]
pub enum Active<'a> {
    All,
    Only(&'a [bool]),
}

impl Active<'_> {
    /// Whether particle i is active.
    pub fn has(&self, i: usize) -> bool {
        match self {
            Active::All => true,
            Active::Only(flags) => flags[i],
        }
    }

    /// Whether any particle of the index range is active.
    pub fn any(&self, range: Range<usize>) -> bool {
        match self {
            Active::All => !range.is_empty(),
            Active::Only(flags) => flags[range].iter().any(|&a| a),
        }
    }

    /// Active particles among the first n.
    pub fn count(&self, n: usize) -> usize {
        match self {
            Active::All => n,
            Active::Only(flags) => flags[..n].iter().filter(|&&a| a).count(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn removal_keeps_the_others_in_order() {
        let v: Vec<u32> = (0..50).collect();
        for dropped in [
            vec![],
            vec![0],
            vec![49],
            vec![3, 4, 5, 17, 40, 49],
            vec![0, 1, 2],
        ] {
            let keep: Vec<bool> = (0..50).map(|i| !dropped.contains(&i)).collect();
            let mut w = v.clone();
            Removal::new(&keep).apply(&mut w);
            let expected: Vec<u32> = v.iter().copied().filter(|&x| keep[x as usize]).collect();
            assert_eq!(w, expected, "dropping {dropped:?}");
        }
    }

    #[test]
    fn reorder_is_the_gather_by_order() {
        let v: Vec<u32> = (100..140).collect();
        let mut order: Vec<usize> = (0..40).collect();
        order.swap(3, 30);
        order[10..14].rotate_left(1);
        order.reverse();
        let mut w = v.clone();
        Reorder::new(&order).apply(&mut w);
        let expected: Vec<u32> = order.iter().map(|&i| v[i]).collect();
        assert_eq!(w, expected);
    }
}
