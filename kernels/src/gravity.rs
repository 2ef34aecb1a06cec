//! Self-gravity terms (G = 1): the kernel-softened pair force and potential of Price &
//! Monaghan (2007) with the ζ grad-h correction (spec equations.md §8), and the far field of
//! a tree node as monopole plus traceless quadrupole (Hernquist 1987). Each function adds one
//! batch of sources to the accumulators of a target particle a.

#![allow(clippy::needless_range_loop)] // vector components read best indexed

use crate::cubic::{f_and_df, phi_and_dphi, NORM};
use crate::hydro::dot;
use crate::lane::Lane;

/// Per-particle sums of the gravity pass: acceleration and potential.
#[derive(Clone, Copy)]
pub struct GravityAcc<L> {
    pub acc: [L; 3],
    /// Φ_a = Σ_b m_b ½[φ(r, h_a) + φ(r, h_b)] (sphNG's symmetrised form; the b = a term is
    /// the self-potential m_a Φk(0)/h_a)
    pub phi: L,
}

impl<L: Lane> Default for GravityAcc<L> {
    fn default() -> Self {
        let z = L::splat(0.0);
        Self {
            acc: [z; 3],
            phi: z,
        }
    }
}

/// What the pair force needs of one side: 1/h and the grad-h factor ζ/Ω.
#[derive(Clone, Copy)]
pub struct SofteningSide<L> {
    pub h_inv: L,
    /// ζ/Ω, with ζ = (∂h/∂ρ) Σ_b m_b ∂φ_ab/∂h (spec §2)
    pub zeta_omega: L,
}

/// Adds the softened pair gravity of a batch of sources b at separations d = r_a − r_b
/// (paper and spec §8):
/// dv_a/dt = −Σ_b m_b ½[Φk'(q_a)/h_a² + Φk'(q_b)/h_b²] r̂
///           − Σ_b m_b ½[ζ_a F_ab(h_a)/Ω_a + ζ_b F_ab(h_b)/Ω_b] r̂.
/// Beyond 2 max(h_a, h_b) this is Newtonian gravity. Zero-mass
/// lanes (padding) and the self pair (d = 0) add no force.
#[inline(always)]
pub fn softened_pair<L: Lane>(
    d: [L; 3],
    mb: L,
    a: &SofteningSide<L>,
    b: &SofteningSide<L>,
    acc: &mut GravityAcc<L>,
) {
    let half = L::splat(0.5);
    let r = dot(d, d).sqrt();
    let (q_a, q_b) = (r * a.h_inv, r * b.h_inv);
    let (phi_a, dphi_a) = phi_and_dphi(q_a);
    let (phi_b, dphi_b) = phi_and_dphi(q_b);
    let (_, df_a) = f_and_df(q_a);
    let (_, df_b) = f_and_df(q_b);
    let (h2_a, h2_b) = (a.h_inv * a.h_inv, b.h_inv * b.h_inv);
    // F_ab(h) = f'(q)/(π h⁴)
    let grad_a = L::splat(NORM) * df_a * h2_a * h2_a;
    let grad_b = L::splat(NORM) * df_b * h2_b * h2_b;
    let newton = dphi_a * h2_a + dphi_b * h2_b;
    let grad_h = a.zeta_omega * grad_a + b.zeta_omega * grad_b;
    let rinv = L::splat(1.0) / r.max(L::splat(1e-300));
    // the self pair has d = 0, so its (finite) magnitude multiplies a zero vector
    let f = half * mb * (newton + grad_h) * rinv;
    for k in 0..3 {
        acc.acc[k] -= f * d[k];
    }
    acc.phi += half * mb * (phi_a * a.h_inv + phi_b * b.h_inv);
}

/// The lanes of a batch whose pair lies beyond both softening lengths' support, q > 2 on
/// either side (r² h_a⁻² > 4 and r² h_b⁻² > 4), where [`softened_pair`] is [`point_pair`].
/// Takes h_a⁻² (the target's, formed once) and h_b⁻¹.
#[inline(always)]
pub fn beyond_softening<L: Lane>(r2: L, h2_inv_a: L, h_inv_b: L) -> L::Mask {
    let four = L::splat(4.0);
    L::and((r2 * h2_inv_a).gt(four), (r2 * h_inv_b * h_inv_b).gt(four))
}

/// Adds the Newtonian gravity of a batch of point masses at separations d = r_a − r_b:
/// dv_a/dt = −Σ_b m_b r̂/r², Φ_a = −Σ_b m_b/r. This is [`softened_pair`] wherever
/// r ≥ 2 max(h_a, h_b) (both kernel terms vanish there, spec §8), for sources the walk
/// knows to lie that far from every target, at a fraction of the cost. Zero-mass lanes
/// (padding) add nothing wherever they sit.
#[inline(always)]
pub fn point_pair<L: Lane>(d: [L; 3], mb: L, acc: &mut GravityAcc<L>) {
    let r2 = dot(d, d);
    let rinv2 = L::select(mb.gt(L::splat(0.0)), L::splat(1.0) / r2, L::splat(0.0));
    let m_rinv = mb * rinv2.sqrt();
    let f = m_rinv * rinv2;
    for k in 0..3 {
        acc.acc[k] -= f * d[k];
    }
    acc.phi -= m_rinv;
}

/// Multipole moments of a tree node about its centre of mass (the dipole vanishes there).
#[derive(Clone, Copy)]
pub struct NodeSide<L> {
    pub mass: L,
    /// traceless quadrupole Q_ij = Σ m (3 x_i x_j − |x|² δ_ij): xx, xy, xz, yy, yz, zz
    pub quad: [L; 6],
    /// raw third moments M_ijk = Σ m x_i x_j x_k: xxx, xxy, xxz, xyy, xyz, xzz, yyy, yyz,
    /// yzz, zzz
    pub oct: [L; 10],
    /// their traces T_i = M_ijj
    pub oct_trace: [L; 3],
}

/// Values that describe a node to [`node_far_field`]: mass, quadrupole, third moments
/// and their traces.
pub const NODE_FIELDS: usize = 20;

impl<L: Lane> NodeSide<L> {
    /// The node from [`Moments::fields`], one lane per node. Always inlined: when the
    /// batches became 4 wide the compiler stopped inlining it, and the call, which copies
    /// the 20 batches by value, made the tree pass 1.25× slower (10⁵ particles, AMD EPYC).
    #[inline(always)]
    pub fn from_fields(f: [L; NODE_FIELDS]) -> Self {
        NodeSide {
            mass: f[0],
            quad: std::array::from_fn(|k| f[1 + k]),
            oct: std::array::from_fn(|k| f[7 + k]),
            oct_trace: std::array::from_fn(|k| f[17 + k]),
        }
    }
}

/// A batch of nodes' moments contracted with the separations d: what their field and its
/// derivatives share.
struct Contraction<L> {
    /// r⁻¹, r⁻³, …, r⁻¹¹; zero for massless lanes (padding, which may sit anywhere once
    /// wrapped by the minimum image)
    rinv: [L; 6],
    /// q = Qd and A = d·Qd
    qd: [L; 3],
    dqd: L,
    /// G_i = ∂A₃/∂d_i = 3 M_ijk d_j d_k, A₃ = M_ijk d_i d_j d_k, and T·d
    g: [L; 3],
    a3: L,
    td: L,
}

#[inline(always)]
fn contract<L: Lane>(d: [L; 3], n: &NodeSide<L>) -> Contraction<L> {
    let [xx, xy, xz, yy, yz, zz] = n.quad;
    let [xxx, xxy, xxz, xyy, xyz, xzz, yyy, yyz, yzz, zzz] = n.oct;
    let rinv2 = L::select(
        n.mass.gt(L::splat(0.0)),
        L::splat(1.0) / dot(d, d),
        L::splat(0.0),
    );
    let mut rinv = [rinv2.sqrt(); 6];
    for k in 1..6 {
        rinv[k] = rinv[k - 1] * rinv2;
    }
    let qd = [
        xx * d[0] + xy * d[1] + xz * d[2],
        xy * d[0] + yy * d[1] + yz * d[2],
        xz * d[0] + yz * d[1] + zz * d[2],
    ];
    let (x2, y2, z2) = (d[0] * d[0], d[1] * d[1], d[2] * d[2]);
    let two = L::splat(2.0);
    let (xy2, xz2, yz2) = (two * d[0] * d[1], two * d[0] * d[2], two * d[1] * d[2]);
    let three = L::splat(3.0);
    let g = [
        three * (xxx * x2 + xxy * xy2 + xxz * xz2 + xyy * y2 + xyz * yz2 + xzz * z2),
        three * (xxy * x2 + xyy * xy2 + xyz * xz2 + yyy * y2 + yyz * yz2 + yzz * z2),
        three * (xxz * x2 + xyz * xy2 + xzz * xz2 + yyz * y2 + yzz * yz2 + zzz * z2),
    ];
    Contraction {
        rinv,
        qd,
        dqd: dot(d, qd),
        g,
        a3: dot(g, d) / three,
        td: dot(n.oct_trace, d),
    }
}

/// Adds the far field of a batch of nodes at separations d = r_a − r_com, from the
/// Legendre expansion of 1/|d − x| to third order (Hernquist 1987 stops at the quadrupole;
/// the octupole makes the truncation error fall as θ⁴):
/// Φ = −M/r − ½ dᵀQd/r⁵ − (5A − 3r² T·d)/(2r⁷), with A = M_ijk d_i d_j d_k.
#[inline(always)]
pub fn node_far_field<L: Lane>(d: [L; 3], n: &NodeSide<L>, acc: &mut GravityAcc<L>) {
    add_far_field(d, n, &contract(d, n), acc);
}

/// [`node_far_field`] from the contraction.
#[inline(always)]
fn add_far_field<L: Lane>(d: [L; 3], n: &NodeSide<L>, c: &Contraction<L>, acc: &mut GravityAcc<L>) {
    let [rinv, rinv3, rinv5, rinv7, rinv9, _] = c.rinv;
    let Contraction {
        qd, dqd, g, a3, td, ..
    } = *c;
    // a = −∇Φ
    let radial = n.mass * rinv3 + L::splat(2.5) * dqd * rinv7 + L::splat(17.5) * a3 * rinv9
        - L::splat(7.5) * td * rinv7;
    for k in 0..3 {
        acc.acc[k] += qd[k] * rinv5 + L::splat(2.5) * g[k] * rinv7
            - L::splat(1.5) * n.oct_trace[k] * rinv5
            - radial * d[k];
    }
    acc.phi -= n.mass * rinv + L::splat(0.5) * dqd * rinv5 + L::splat(2.5) * a3 * rinv7
        - L::splat(1.5) * td * rinv5;
}

/// The field of tree nodes about the centre of a walk, to third order in the offset δ from
/// it (the cell–node expansion of tree codes; Phantom stops at second order):
/// a(δ) = a₀ + J δ + ½ K δδ + ⅙ L δδδ, Φ(δ) = Φ₀ − a₀·δ − ½ δ·Jδ − ⅙ K δδδ − ¹⁄₂₄ L δδδδ,
/// with J_ij = ∂a_i/∂x_j, K_ijk = ∂²a_i/∂x_j∂x_k and L_ijkl = ∂³a_i/∂x_j∂x_k∂x_l (each
/// symmetric in every index, since a = −∇Φ).
#[derive(Clone, Copy)]
pub struct LocalExpansion<L> {
    /// acceleration and potential at the centre
    pub field: GravityAcc<L>,
    /// J in the [`PAIRS`] layout
    pub grad: [L; 6],
    /// K in the [`TRIPLES`] layout
    pub curv: [L; 10],
    /// L in the [`QUADS`] layout
    pub third: [L; 15],
}

impl<L: Lane> Default for LocalExpansion<L> {
    fn default() -> Self {
        let z = L::splat(0.0);
        Self {
            field: GravityAcc::default(),
            grad: [z; 6],
            curv: [z; 10],
            third: [z; 15],
        }
    }
}

impl<L: Lane> LocalExpansion<L> {
    /// The sum over lanes: one expansion for all the batches' nodes.
    pub fn sum(&self) -> LocalExpansion<f64> {
        LocalExpansion {
            field: GravityAcc {
                acc: self.field.acc.map(|x| x.sum()),
                phi: self.field.phi.sum(),
            },
            grad: self.grad.map(|x| x.sum()),
            curv: self.curv.map(|x| x.sum()),
            third: self.third.map(|x| x.sum()),
        }
    }
}

impl LocalExpansion<f64> {
    /// Acceleration and potential at offset δ from the centre.
    pub fn at(&self, delta: [f64; 3]) -> GravityAcc<f64> {
        let a0 = self.field.acc;
        let mut acc = a0;
        let (mut j_dd, mut k_ddd, mut l_dddd) = (0.0, 0.0, 0.0);
        for i in 0..3 {
            let (mut j_d, mut k_dd, mut l_ddd) = (0.0, 0.0, 0.0);
            for j in 0..3 {
                j_d += self.grad[PAIR_INDEX[i][j]] * delta[j];
                for k in 0..3 {
                    k_dd += self.curv[TRIPLE_INDEX[i][j][k]] * delta[j] * delta[k];
                    for l in 0..3 {
                        l_ddd +=
                            self.third[QUAD_INDEX[i][j][k][l]] * delta[j] * delta[k] * delta[l];
                    }
                }
            }
            acc[i] += j_d + 0.5 * k_dd + l_ddd / 6.0;
            j_dd += delta[i] * j_d;
            k_ddd += delta[i] * k_dd;
            l_dddd += delta[i] * l_ddd;
        }
        GravityAcc {
            acc,
            phi: self.field.phi - dot(a0, delta) - 0.5 * j_dd - k_ddd / 6.0 - l_dddd / 24.0,
        }
    }
}

/// Adds a batch of nodes to the expansion about a centre at separations d = r_centre − r_com:
/// their field there ([`node_far_field`], to octupole order), its first derivative to
/// octupole order too, the second from the monopole and quadrupole, Φ = −M/r − ½ dᵀQd/r⁵,
/// and the third from the monopole. With q = Qd and A = d·q, and for the octupole
/// H_ij = M_ijk d_k, G = 3Hd, A₃ = d·Hd and T (the traces):
/// J_ij = M(3d_i d_j − r² δ_ij)/r⁵ + Q_ij/r⁵ − 5(q_i d_j + q_j d_i)/r⁷ − (5/2)A δ_ij/r⁷
///        + (35/2)A d_i d_j/r⁹ + 15H_ij/r⁷ − (35/2)(G_i d_j + G_j d_i)/r⁹
///        + (315/2)A₃ d_i d_j/r¹¹ − (35/2)A₃ δ_ij/r⁹ + (15/2)(T_i d_j + T_j d_i + T·d δ_ij)/r⁷
///        − (105/2)(T·d) d_i d_j/r⁹,
/// K_ijk = −15M d_i d_j d_k/r⁷ − 5(Q_ij d_k + Q_ik d_j + Q_jk d_i)/r⁷
///        + 35(q_i d_j d_k + q_j d_i d_k + q_k d_i d_j)/r⁹ − (315/2)A d_i d_j d_k/r¹¹
///        + Σ_(3 pairs) δ_ij [3M d_k/r⁵ − 5q_k/r⁷ + (35/2)A d_k/r⁹],
/// L_ijkl = M[105 d_i d_j d_k d_l/r⁹ − 15 Σ_(6 pairs) δ_ij d_k d_l/r⁷ + 3 Σ_(3) δ_ij δ_kl/r⁵].
#[inline(always)]
pub fn node_expansion<L: Lane>(d: [L; 3], n: &NodeSide<L>, e: &mut LocalExpansion<L>) {
    let c = contract(d, n);
    add_far_field(d, n, &c, &mut e.field);
    let q_full = |i: usize, j: usize| n.quad[PAIR_INDEX[i][j]];
    let [_, rinv3, rinv5, rinv7, rinv9, rinv11] = c.rinv;
    let Contraction {
        qd: q,
        dqd: a,
        g: oct_g,
        a3,
        td,
        ..
    } = c;
    let (three, five) = (L::splat(3.0), L::splat(5.0));
    let m_rinv5 = three * n.mass * rinv5;
    let a_rinv9 = L::splat(17.5) * a * rinv9;
    // the octupole's H_ij = M_ijk d_k (G = 3Hd, A₃ and T·d come with the contraction)
    let oct_h: [L; 6] = std::array::from_fn(|k| {
        let (i, j) = PAIRS[k];
        (0..3).fold(L::splat(0.0), |s, l| {
            s + n.oct[TRIPLE_INDEX[i][j][l]] * d[l]
        })
    });
    let oct_dd = L::splat(157.5) * a3 * rinv11 - L::splat(52.5) * td * rinv9;
    for (k, &(i, j)) in PAIRS.iter().enumerate() {
        let mut g = (m_rinv5 + a_rinv9 + oct_dd) * d[i] * d[j] + n.quad[k] * rinv5
            - five * (q[i] * d[j] + q[j] * d[i]) * rinv7
            + L::splat(15.0) * oct_h[k] * rinv7
            - L::splat(17.5) * (oct_g[i] * d[j] + oct_g[j] * d[i]) * rinv9
            + L::splat(7.5) * (n.oct_trace[i] * d[j] + n.oct_trace[j] * d[i]) * rinv7;
        if i == j {
            g += L::splat(7.5) * td * rinv7
                - n.mass * rinv3
                - L::splat(2.5) * a * rinv7
                - L::splat(17.5) * a3 * rinv9;
        }
        e.grad[k] += g;
    }
    // the bracket of the δ terms, for each index
    let delta_term: [L; 3] =
        std::array::from_fn(|k| (m_rinv5 + a_rinv9) * d[k] - five * q[k] * rinv7);
    let c3 = L::splat(15.0) * n.mass * rinv7 + L::splat(157.5) * a * rinv11;
    let c_q = L::splat(35.0) * rinv9;
    let curv = |i: usize, j: usize, k: usize| {
        let mut c = -c3 * d[i] * d[j] * d[k]
            - five * rinv7 * (q_full(i, j) * d[k] + q_full(i, k) * d[j] + q_full(j, k) * d[i])
            + c_q * (q[i] * d[j] * d[k] + q[j] * d[i] * d[k] + q[k] * d[i] * d[j]);
        if i == j {
            c += delta_term[k];
        }
        if i == k {
            c += delta_term[j];
        }
        if j == k {
            c += delta_term[i];
        }
        c
    };
    let (m9, m7) = (
        L::splat(105.0) * n.mass * rinv9,
        L::splat(15.0) * n.mass * rinv7,
    );
    let m5 = three * n.mass * rinv5;
    let third = |i: usize, j: usize, k: usize, l: usize| {
        let idx = [i, j, k, l];
        let mut c = m9 * d[idx[0]] * d[idx[1]] * d[idx[2]] * d[idx[3]];
        // the six ways to pair two indices (δ_ab), leaving the other two (c, d)
        for (a, b, x, y) in [
            (0, 1, 2, 3),
            (0, 2, 1, 3),
            (0, 3, 1, 2),
            (1, 2, 0, 3),
            (1, 3, 0, 2),
            (2, 3, 0, 1),
        ] {
            if idx[a] == idx[b] {
                c -= m7 * d[idx[x]] * d[idx[y]];
                // δ_ab δ_cd, each of the three pairings once
                if idx[x] == idx[y] && a == 0 {
                    c += m5;
                }
            }
        }
        c
    };
    // the components by literal indices (the layouts of TRIPLES and QUADS), so that the
    // lookups and branches fold away: a loop over the tables is not unrolled, and cost
    // twice the instructions
    macro_rules! add {
        ($field:ident, $f:ident, $($t:literal: ($($i:literal),*)),*) => {
            $( e.$field[$t] += $f($($i),*); )*
        };
    }
    add!(curv, curv, 0: (0, 0, 0), 1: (0, 0, 1), 2: (0, 0, 2), 3: (0, 1, 1), 4: (0, 1, 2),
        5: (0, 2, 2), 6: (1, 1, 1), 7: (1, 1, 2), 8: (1, 2, 2), 9: (2, 2, 2));
    add!(third, third, 0: (0, 0, 0, 0), 1: (0, 0, 0, 1), 2: (0, 0, 0, 2), 3: (0, 0, 1, 1),
        4: (0, 0, 1, 2), 5: (0, 0, 2, 2), 6: (0, 1, 1, 1), 7: (0, 1, 1, 2), 8: (0, 1, 2, 2),
        9: (0, 2, 2, 2), 10: (1, 1, 1, 1), 11: (1, 1, 1, 2), 12: (1, 1, 2, 2), 13: (1, 2, 2, 2),
        14: (2, 2, 2, 2));
}

/// Gravitational multipoles of a node: mass, centre of mass, the raw second and third
/// moments about it, and the radius about the centre of mass that holds every particle.
#[derive(Clone, Copy, Debug, Default)]
pub struct Moments {
    pub mass: f64,
    pub com: [f64; 3],
    /// S_ij = Σ m x_i x_j about the centre of mass: xx, xy, xz, yy, yz, zz
    pub second: [f64; 6],
    /// M_ijk = Σ m x_i x_j x_k: xxx, xxy, xxz, xyy, xyz, xzz, yyy, yyz, yzz, zzz
    pub third: [f64; 10],
    pub size: f64,
}

/// Adds m δ_i δ_j and m δ_i δ_j δ_k of a point at offset δ to raw second and third
/// moments ([`Moments`] layout), lane by lane: one point, or one point of each of a batch
/// of nodes.
#[inline(always)]
pub fn add_point_moments<L: Lane>(second: &mut [L; 6], third: &mut [L; 10], m: L, delta: [L; 3]) {
    for (s, &(i, j)) in second.iter_mut().zip(PAIRS.iter()) {
        *s += m * delta[i] * delta[j];
    }
    for (t, &(i, j, k)) in third.iter_mut().zip(TRIPLES.iter()) {
        *t += m * delta[i] * delta[j] * delta[k];
    }
}

/// Index pairs of [`Moments::second`] and triples of [`Moments::third`].
pub const PAIRS: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];
pub const TRIPLES: [(usize, usize, usize); 10] = [
    (0, 0, 0),
    (0, 0, 1),
    (0, 0, 2),
    (0, 1, 1),
    (0, 1, 2),
    (0, 2, 2),
    (1, 1, 1),
    (1, 1, 2),
    (1, 2, 2),
    (2, 2, 2),
];

/// Position of S_ij in [`Moments::second`] for any i, j.
const PAIR_INDEX: [[usize; 3]; 3] = [[0, 1, 2], [1, 3, 4], [2, 4, 5]];

/// Index quadruples of [`LocalExpansion::third`], sorted.
pub const QUADS: [[usize; 4]; 15] = [
    [0, 0, 0, 0],
    [0, 0, 0, 1],
    [0, 0, 0, 2],
    [0, 0, 1, 1],
    [0, 0, 1, 2],
    [0, 0, 2, 2],
    [0, 1, 1, 1],
    [0, 1, 1, 2],
    [0, 1, 2, 2],
    [0, 2, 2, 2],
    [1, 1, 1, 1],
    [1, 1, 1, 2],
    [1, 1, 2, 2],
    [1, 2, 2, 2],
    [2, 2, 2, 2],
];

/// Position of L_ijkl in [`LocalExpansion::third`] for any i, j, k, l.
const QUAD_INDEX: [[[[usize; 3]; 3]; 3]; 3] = {
    let mut table = [[[[0; 3]; 3]; 3]; 3];
    let mut i = 0;
    while i < 81 {
        // the indices, sorted (insertion sort in a const context)
        let mut s = [i / 27, i / 9 % 3, i / 3 % 3, i % 3];
        let mut a = 1;
        while a < 4 {
            let mut b = a;
            while b > 0 && s[b - 1] > s[b] {
                let t = s[b];
                s[b] = s[b - 1];
                s[b - 1] = t;
                b -= 1;
            }
            a += 1;
        }
        let mut t = 0;
        while QUADS[t][0] != s[0]
            || QUADS[t][1] != s[1]
            || QUADS[t][2] != s[2]
            || QUADS[t][3] != s[3]
        {
            t += 1;
        }
        table[i / 27][i / 9 % 3][i / 3 % 3][i % 3] = t;
        i += 1;
    }
    table
};

/// Position of M_ijk in [`Moments::third`] for any i, j, k.
const TRIPLE_INDEX: [[[usize; 3]; 3]; 3] = {
    let mut table = [[[0; 3]; 3]; 3];
    let mut t = 0;
    while t < TRIPLES.len() {
        let (i, j, k) = TRIPLES[t];
        let perms = [
            (i, j, k),
            (i, k, j),
            (j, i, k),
            (j, k, i),
            (k, i, j),
            (k, j, i),
        ];
        let mut p = 0;
        while p < perms.len() {
            let (a, b, c) = perms[p];
            table[a][b][c] = t;
            p += 1;
        }
        t += 1;
    }
    table
};

impl Moments {
    /// Adds a body of mass m whose centre of mass is at offset δ from this one's and which
    /// has raw moments `second`, `third` about its own centre of mass (zero for a point):
    /// the parallel-axis theorem, using that the body's dipole about its centre vanishes.
    pub fn add_shifted(&mut self, m: f64, delta: [f64; 3], second: &[f64; 6], third: &[f64; 10]) {
        for (s, (&(i, j), own)) in self.second.iter_mut().zip(PAIRS.iter().zip(second)) {
            *s += own + m * delta[i] * delta[j];
        }
        for (t, (&(i, j, k), own)) in self.third.iter_mut().zip(TRIPLES.iter().zip(third)) {
            *t += own
                + delta[i] * second[PAIR_INDEX[j][k]]
                + delta[j] * second[PAIR_INDEX[i][k]]
                + delta[k] * second[PAIR_INDEX[i][j]]
                + m * delta[i] * delta[j] * delta[k];
        }
    }

    /// Adds a point of mass m at offset δ from this centre of mass: [`Self::add_shifted`]
    /// without moments of its own, to the same bits.
    pub fn add_point(&mut self, m: f64, delta: [f64; 3]) {
        add_point_moments(&mut self.second, &mut self.third, m, delta);
    }

    /// The traceless quadrupole Q_ij = 3 S_ij − tr(S) δ_ij.
    pub fn quadrupole(&self) -> [f64; 6] {
        let trace = self.second[0] + self.second[3] + self.second[5];
        std::array::from_fn(|k| {
            let (i, j) = PAIRS[k];
            3.0 * self.second[k] - if i == j { trace } else { 0.0 }
        })
    }

    /// The node as the far-field kernel takes it, flat: see [`NodeSide::from_fields`].
    pub fn fields(&self) -> [f64; NODE_FIELDS] {
        let mut f = [0.0; NODE_FIELDS];
        f[0] = self.mass;
        f[1..7].copy_from_slice(&self.quadrupole());
        f[7..17].copy_from_slice(&self.third);
        f[17..].copy_from_slice(&self.third_trace());
        f
    }

    /// T_i = M_ijj.
    pub fn third_trace(&self) -> [f64; 3] {
        let t = &self.third;
        [t[0] + t[3] + t[5], t[1] + t[6] + t[8], t[2] + t[7] + t[9]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Simd;

    #[test]
    fn pair_is_newtonian_beyond_the_softening_and_antisymmetric() {
        let side = |h: f64| SofteningSide {
            h_inv: 1.0 / h,
            zeta_omega: -0.3,
        };
        let mut acc = GravityAcc::<f64>::default();
        softened_pair([3.0, 0.0, 0.0], 2.0, &side(1.0), &side(1.2), &mut acc);
        assert!((acc.acc[0] + 2.0 / 9.0).abs() < 1e-15);
        assert!((acc.phi + 2.0 / 3.0).abs() < 1e-15);
        // the point-mass form is the same beyond 2 max(h_a, h_b), in any direction
        let d = [1.1, -2.3, 0.9];
        let (mut soft, mut point) = (GravityAcc::<f64>::default(), GravityAcc::<f64>::default());
        softened_pair(d, 0.7, &side(0.9), &side(1.35), &mut soft);
        point_pair(d, 0.7, &mut point);
        for k in 0..3 {
            assert!((soft.acc[k] - point.acc[k]).abs() < 1e-15 * soft.acc[k].abs().max(1e-3));
        }
        assert!((soft.phi - point.phi).abs() < 1e-15);
        // and both differ inside it
        let mut near = GravityAcc::<f64>::default();
        softened_pair(d, 0.7, &side(0.9), &side(2.0), &mut near);
        assert!((near.phi - point.phi).abs() > 1e-3);
        let (mut ab, mut ba) = (GravityAcc::<f64>::default(), GravityAcc::<f64>::default());
        let d = [0.3, -0.5, 0.7];
        softened_pair(d, 1.0, &side(0.6), &side(0.9), &mut ab);
        softened_pair(d.map(|x| -x), 1.0, &side(0.9), &side(0.6), &mut ba);
        for k in 0..3 {
            assert!((ab.acc[k] + ba.acc[k]).abs() < 1e-15);
        }
        assert!((ab.phi - ba.phi).abs() < 1e-15);
    }

    #[test]
    fn the_pair_index_table_inverts_the_pairs() {
        for (k, &(i, j)) in PAIRS.iter().enumerate() {
            assert_eq!((PAIR_INDEX[i][j], PAIR_INDEX[j][i]), (k, k));
        }
    }

    #[test]
    fn a_point_adds_as_a_body_without_moments() {
        let (mut point, mut body) = (Moments::default(), Moments::default());
        for (m, d) in [(0.7, [0.3, -1.1, 2.5]), (1.9, [-0.2, 0.45, -0.8])] {
            point.add_point(m, d);
            body.add_shifted(m, d, &[0.0; 6], &[0.0; 10]);
        }
        assert_eq!(point.second, body.second);
        assert_eq!(point.third, body.third);
    }

    /// Moments of point masses about their centre of mass, as the tree computes them.
    fn moments(points: &[(f64, [f64; 3])]) -> ([f64; 3], NodeSide<f64>) {
        let mut m = Moments::default();
        for &(mass, x) in points {
            m.mass += mass;
            for k in 0..3 {
                m.com[k] += mass * x[k];
            }
        }
        m.com = m.com.map(|c| c / m.mass);
        for &(mass, x) in points {
            let y = std::array::from_fn(|k| x[k] - m.com[k]);
            m.add_point(mass, y);
        }
        (m.com, NodeSide::from_fields(m.fields()))
    }

    /// An asymmetric cluster, so every multipole is present.
    const CLUSTER: [(f64, [f64; 3]); 4] = [
        (1.0, [0.1, 0.0, 0.02]),
        (2.0, [-0.05, 0.07, 0.0]),
        (0.5, [0.0, -0.04, 0.09]),
        (1.5, [0.03, 0.02, -0.08]),
    ];

    #[test]
    fn far_field_error_falls_as_the_fourth_power_of_size_over_distance() {
        let cluster = CLUSTER;
        let (com, node) = moments(&cluster);
        let point = SofteningSide {
            h_inv: 1e9,
            zeta_omega: 0.0,
        };
        let err_at = |dist: f64| {
            let x = [0.6 * dist, -0.48 * dist, 0.64 * dist];
            let mut far = GravityAcc::<f64>::default();
            node_far_field(std::array::from_fn(|k| x[k] - com[k]), &node, &mut far);
            let mut exact = GravityAcc::<f64>::default();
            for &(m, p) in &cluster {
                let d = std::array::from_fn(|k| x[k] - p[k]);
                softened_pair(d, m, &point, &point, &mut exact);
            }
            relative_errors(&far, &exact)
        };
        let (f1, p1) = err_at(1.0);
        // the first neglected term is the hexadecapole: relative error ∝ (s/r)⁴
        assert!(f1 < 1e-3 && p1 < 1e-3, "{f1:.3e} {p1:.3e}");
        assert_error_ratios(err_at(1.0), err_at(2.0), (16.0, 16.0));
    }

    /// |Δa|/|a| and |ΔΦ/Φ| of `approx` against `exact`.
    fn relative_errors(approx: &GravityAcc<f64>, exact: &GravityAcc<f64>) -> (f64, f64) {
        let da: [f64; 3] = std::array::from_fn(|k| approx.acc[k] - exact.acc[k]);
        (
            dot(da, da).sqrt() / dot(exact.acc, exact.acc).sqrt(),
            ((approx.phi - exact.phi) / exact.phi).abs(),
        )
    }

    /// The acceleration and potential errors of two evaluations fall by the expected
    /// factors, within 3/16 of them.
    fn assert_error_ratios(first: (f64, f64), second: (f64, f64), expected: (f64, f64)) {
        let ratios = (first.0 / second.0, first.1 / second.1);
        assert!(
            (ratios.0 / expected.0 - 1.0).abs() < 0.1875,
            "acceleration error ratio {:.2}, expected {}",
            ratios.0,
            expected.0
        );
        assert!(
            (ratios.1 / expected.1 - 1.0).abs() < 0.1875,
            "potential error ratio {:.2}, expected {}",
            ratios.1,
            expected.1
        );
    }

    /// A node with mass and a traceless quadrupole but no third moments, whose field the
    /// expansion's derivatives describe exactly.
    fn quadrupole_node(mass: f64) -> NodeSide<f64> {
        NodeSide {
            mass,
            quad: [0.02, -0.01, 0.015, -0.03, 0.005, 0.01].map(|q| q * mass),
            oct: [0.0; 10],
            oct_trace: [0.0; 3],
        }
    }

    impl NodeSide<f64> {
        /// The node without its quadrupole.
        fn monopole(self) -> Self {
            NodeSide {
                quad: [0.0; 6],
                ..self
            }
        }
    }

    #[test]
    fn expansion_derivatives_are_those_of_the_node_field() {
        // J holds every multipole, K the monopole and quadrupole, L the monopole
        let (_, with_octupole) = moments(&CLUSTER);
        assert!(with_octupole.oct.iter().all(|&m| m != 0.0));
        expansion_derivatives_match(&with_octupole, 1);
        let node = quadrupole_node(1.3);
        expansion_derivatives_match(&node, 2);
        expansion_derivatives_match(&node.monopole(), 3);
    }

    /// The first `exact` derivatives (J, K, L) against central differences of the field,
    /// J and K.
    fn expansion_derivatives_match(node: &NodeSide<f64>, exact: usize) {
        let d0 = [0.7, -0.4, 0.5];
        let expansion = |d: [f64; 3]| {
            let mut e = LocalExpansion::<f64>::default();
            node_expansion(d, node, &mut e);
            e
        };
        let e = expansion(d0);
        let eps = 1e-5;
        let close = |value: f64, fd: f64, tol: f64| (fd - value).abs() < tol * value.abs().max(1.0);
        for j in 0..3 {
            let shifted = |s: f64| {
                expansion(std::array::from_fn(|k| {
                    d0[k] + if k == j { s } else { 0.0 }
                }))
            };
            let (p, m) = (shifted(eps), shifted(-eps));
            let fd = |plus: f64, minus: f64| (plus - minus) / (2.0 * eps);
            // a = −∇Φ
            assert!(
                close(-e.field.acc[j], fd(p.field.phi, m.field.phi), 1e-8),
                "∂Φ/∂x_{j}"
            );
            for i in 0..3 {
                let grad = e.grad[PAIR_INDEX[i][j]];
                assert!(
                    close(grad, fd(p.field.acc[i], m.field.acc[i]), 1e-8),
                    "J_{i}{j}"
                );
                for k in 0..3 {
                    let (pk, ik) = (PAIR_INDEX[i][k], TRIPLE_INDEX[i][k][j]);
                    assert!(
                        exact < 2 || close(e.curv[ik], fd(p.grad[pk], m.grad[pk]), 1e-7),
                        "K_{i}{k}{j}"
                    );
                    for l in 0..3 {
                        let t = TRIPLE_INDEX[i][k][l];
                        let value = e.third[QUAD_INDEX[i][k][l][j]];
                        assert!(
                            exact < 3 || close(value, fd(p.curv[t], m.curv[t]), 1e-6),
                            "L_{i}{k}{l}{j}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn expansion_error_falls_as_the_fourth_power_of_the_offset() {
        let node = quadrupole_node(0.8).monopole();
        let centre = [2.0, -1.2, 1.5];
        let mut e = LocalExpansion::<f64>::default();
        node_expansion(centre, &node, &mut e);
        let err_at = |s: f64| {
            let delta = [0.3 * s, 0.5 * s, -0.4 * s];
            let approx = e.at(delta);
            let mut exact = GravityAcc::<f64>::default();
            node_far_field(
                std::array::from_fn(|k| centre[k] + delta[k]),
                &node,
                &mut exact,
            );
            relative_errors(&approx, &exact)
        };
        let (f1, p1) = err_at(0.2);
        // |δ|/|d| = 0.05 at the larger offset; for a point mass the first neglected terms
        // are of fourth order in δ for the acceleration (5 (δ/d)⁴ at most) and of fifth
        // for the potential
        assert!(f1 < 5e-5 && p1 < 3e-7, "{f1:.3e} {p1:.3e}");
        assert_error_ratios(err_at(0.2), err_at(0.1), (16.0, 32.0));
        assert_eq!(e.at([0.0; 3]).acc, e.field.acc);
    }

    #[test]
    fn simd_expansion_equals_the_scalar_reference() {
        let n = Simd::WIDTH;
        let nodes: Vec<NodeSide<f64>> = (0..n)
            .map(|i| {
                let mut node = quadrupole_node(0.5 + 0.3 * i as f64);
                node.oct[i % 10] = 1e-3 * (i as f64 - 1.5);
                node.oct_trace[i % 3] = -2e-3;
                node
            })
            .collect();
        let d: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                [
                    1.5 - 0.4 * i as f64,
                    0.9 + 0.2 * i as f64,
                    -1.1 + 0.05 * i as f64,
                ]
            })
            .collect();
        let mut scalar = LocalExpansion::<f64>::default();
        for (di, node) in d.iter().zip(&nodes) {
            node_expansion(*di, node, &mut scalar);
        }
        let fields: Vec<[f64; NODE_FIELDS]> = nodes
            .iter()
            .map(|node| {
                let mut f = [0.0; NODE_FIELDS];
                f[0] = node.mass;
                f[1..7].copy_from_slice(&node.quad);
                f[7..17].copy_from_slice(&node.oct);
                f[17..].copy_from_slice(&node.oct_trace);
                f
            })
            .collect();
        let lanes = |k: usize| -> Vec<f64> { fields.iter().map(|f| f[k]).collect() };
        let batch_node = NodeSide::from_fields(std::array::from_fn(|k| Simd::load(&lanes(k), 0)));
        let ds =
            std::array::from_fn(|k| Simd::load(&d.iter().map(|x| x[k]).collect::<Vec<_>>(), 0));
        let mut batch = LocalExpansion::<Simd>::default();
        node_expansion(ds, &batch_node, &mut batch);
        let batch = batch.sum();
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-14 * b.abs().max(1e-3);
        for k in 0..3 {
            assert!(close(batch.field.acc[k], scalar.field.acc[k]));
        }
        assert!(close(batch.field.phi, scalar.field.phi));
        for k in 0..6 {
            assert!(close(batch.grad[k], scalar.grad[k]));
        }
        for k in 0..10 {
            assert!(close(batch.curv[k], scalar.curv[k]));
        }
    }

    #[test]
    fn simd_batches_equal_the_scalar_reference() {
        let n = Simd::WIDTH;
        let d: [Vec<f64>; 3] = std::array::from_fn(|k| {
            (0..n)
                .map(|i| 0.13 * (i as f64 + 1.0) * (k as f64 - 1.1))
                .collect()
        });
        let h_inv: Vec<f64> = (0..n).map(|i| 1.0 / (0.2 + 0.07 * i as f64)).collect();
        let zo: Vec<f64> = (0..n).map(|i| -0.1 * i as f64).collect();
        let m: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
        let a = SofteningSide {
            h_inv: 3.0,
            zeta_omega: -0.2,
        };
        let mut scalar = GravityAcc::<f64>::default();
        for i in 0..n {
            let b = SofteningSide {
                h_inv: h_inv[i],
                zeta_omega: zo[i],
            };
            softened_pair([d[0][i], d[1][i], d[2][i]], m[i], &a, &b, &mut scalar);
        }
        let mut batch = GravityAcc::<Simd>::default();
        let a_s = SofteningSide {
            h_inv: Simd::splat(3.0),
            zeta_omega: Simd::splat(-0.2),
        };
        let b_s = SofteningSide {
            h_inv: Simd::load(&h_inv, 0),
            zeta_omega: Simd::load(&zo, 0),
        };
        let ds = std::array::from_fn(|k| Simd::load(&d[k], 0));
        softened_pair(ds, Simd::load(&m, 0), &a_s, &b_s, &mut batch);
        for k in 0..3 {
            let s = batch.acc[k].sum();
            assert!((s - scalar.acc[k]).abs() <= 1e-14 * scalar.acc[k].abs());
        }
        assert!((batch.phi.sum() - scalar.phi).abs() <= 1e-14 * scalar.phi.abs());
        // point masses, one lane of them padding (zero mass at zero separation)
        let mut m_pad = m.clone();
        m_pad[n - 1] = 0.0;
        let mut d_pad = d.clone();
        for dk in &mut d_pad {
            dk[n - 1] = 0.0;
        }
        let mut scalar = GravityAcc::<f64>::default();
        for i in 0..n {
            point_pair(
                [d_pad[0][i], d_pad[1][i], d_pad[2][i]],
                m_pad[i],
                &mut scalar,
            );
        }
        let mut batch = GravityAcc::<Simd>::default();
        let ds = std::array::from_fn(|k| Simd::load(&d_pad[k], 0));
        point_pair(ds, Simd::load(&m_pad, 0), &mut batch);
        for k in 0..3 {
            let s = batch.acc[k].sum();
            assert!(s.is_finite() && (s - scalar.acc[k]).abs() <= 1e-14 * scalar.acc[k].abs());
        }
        assert!((batch.phi.sum() - scalar.phi).abs() <= 1e-14 * scalar.phi.abs());
    }
}
