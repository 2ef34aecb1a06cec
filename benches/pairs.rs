//! Microbenchmarks of the pair kernels: one batch routine instantiated for the SIMD lanes
//! (`Simd`: f64x8 with AVX-512, f64x4 elsewhere) and for the scalar reference, over the same candidate arrays.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use lodestar_kernels::hydro::{
    dot, hydro_pair, DensitySums, Dissipation, HydroAcc, HydroSide, PairKernel,
};
use lodestar_kernels::mhd::{
    fast_speed, mhd_pair, Formalism, MhdAcc, MhdSide, MhdTerms, ResistivitySignal,
};
use lodestar_kernels::{Lane, Simd};

const N: usize = 256;

struct Cache {
    pos: [Vec<f64>; 3],
    vel: [Vec<f64>; 3],
    mass: Vec<f64>,
}

fn cache() -> Cache {
    let r = |k: usize, s: f64| -> Vec<f64> {
        (0..N)
            .map(|i| ((i * 7 + k * 13) as f64 * 0.618_034).fract() * s - 0.5 * s)
            .collect()
    };
    Cache {
        pos: [r(0, 0.2), r(1, 0.2), r(2, 0.2)],
        vel: [r(3, 1.0), r(4, 1.0), r(5, 1.0)],
        mass: vec![1e-4; N],
    }
}

fn density<L: Lane>(c: &Cache) -> f64 {
    let mut acc = DensitySums::<L>::default();
    let h_inv = L::splat(1.0 / 0.05);
    for i in (0..N).step_by(L::WIDTH) {
        let d = std::array::from_fn(|k| L::splat(0.01) - L::load(&c.pos[k], i));
        let dv = std::array::from_fn(|k| L::splat(0.1) - L::load(&c.vel[k], i));
        let _ = acc.add(d, dv, L::load(&c.mass, i), h_inv);
    }
    acc.finish(0.05).rho_sum
}

fn hydro_side<L: Lane>() -> HydroSide<L> {
    HydroSide {
        p_term: L::splat(0.7),
        omega_inv: L::splat(1.0),
        omega_rho_inv: L::splat(1.0),
        rho: L::splat(1.0),
        pressure: L::splat(0.7),
        alpha: L::splat(1.0),
        u: L::splat(1.0),
    }
}

fn mhd_side<L: Lane>(b: [L; 3]) -> MhdSide<L> {
    MhdSide {
        b,
        omega_rho2_inv: L::splat(1.0),
        omega_inv: L::splat(1.0),
        aniso: L::splat(1.0),
        pmag_term: L::splat(0.3),
        psi_term: L::splat(0.01),
        cw2: L::splat(1.8),
        four_c2_rho_inv: L::splat(4.4),
        rho: L::splat(1.0),
        alpha_b: L::splat(0.5),
    }
}

/// One force-pass batch: hydro alone, or hydro with every MHD term (average-h).
fn force<L: Lane>(c: &Cache, mhd: bool) -> f64 {
    let (a, b) = (hydro_side::<L>(), hydro_side::<L>());
    let va = [L::splat(0.1); 3];
    let ma = mhd_side([L::splat(0.5), L::splat(0.2), L::splat(-0.1)]);
    let diss = Dissipation {
        alpha_u: 1.0,
        conductivity_vsig_w: false,
    };
    let terms = MhdTerms {
        formalism: Formalism::AverageH,
        chi: 1.0,
        resistivity: ResistivitySignal::Fast,
    };
    let h_inv = L::splat(20.0);
    let mut acc = HydroAcc::<L>::default();
    let mut macc = MhdAcc::<L>::default();
    for i in (0..N).step_by(L::WIDTH) {
        let d = std::array::from_fn(|k| L::splat(0.01) - L::load(&c.pos[k], i));
        let dv: [L; 3] = std::array::from_fn(|k| va[k] - L::load(&c.vel[k], i));
        let k = PairKernel::new(d, h_inv, h_inv, mhd);
        let w = dot(dv, k.rhat);
        let mb = L::load(&c.mass, i);
        let v_sig = if mhd {
            let mb_side = mhd_side(std::array::from_fn(|k| L::load(&c.vel[k], i)));
            let v_sig = L::splat(0.5)
                * (fast_speed(&ma, dot(ma.b, k.rhat))
                    + fast_speed(&mb_side, dot(mb_side.b, k.rhat)));
            mhd_pair(&k, mb, mb, dv, w, v_sig, &ma, &mb_side, &terms, &mut macc);
            v_sig
        } else {
            L::splat(1.1)
        };
        hydro_pair(&k, mb, mb, w, v_sig, &a, &b, &diss, &mut acc);
    }
    acc.a[0].sum() + acc.du.sum() + macc.force[0].sum() + macc.dbrho[1].sum()
}

fn pairs(cr: &mut Criterion) {
    let c = cache();
    let mut g = cr.benchmark_group("256 pairs");
    g.bench_function("density simd", |b| {
        b.iter(|| density::<Simd>(black_box(&c)))
    });
    g.bench_function("density scalar", |b| {
        b.iter(|| density::<f64>(black_box(&c)))
    });
    for (name, mhd) in [("hydro", false), ("mhd", true)] {
        g.bench_function(format!("{name} force simd"), |b| {
            b.iter(|| force::<Simd>(black_box(&c), mhd))
        });
        g.bench_function(format!("{name} force scalar"), |b| {
            b.iter(|| force::<f64>(black_box(&c), mhd))
        });
    }
    g.finish();
}

criterion_group!(benches, pairs);
criterion_main!(benches);
