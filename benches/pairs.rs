//! Microbenchmarks of the pair kernels: one batch routine instantiated for the SIMD lanes
//! (f64x8) and for the scalar reference, over the same candidate arrays.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use lodestar_kernels::hydro::{
    hydro_pair, DensitySums, Dissipation, HydroAcc, HydroSide, PairKernel,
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
        acc.add(d, dv, L::load(&c.mass, i), h_inv);
    }
    acc.finish(0.05).rho_sum
}

fn force<L: Lane>(c: &Cache) -> f64 {
    let side = |v: [L; 3]| HydroSide {
        v,
        h_inv: L::splat(20.0),
        p_term: L::splat(0.7),
        omega_inv: L::splat(1.0),
        rho: L::splat(1.0),
        pressure: L::splat(0.7),
        c_sig: L::splat(1.1),
        alpha: L::splat(1.0),
        u: L::splat(1.0),
    };
    let a = side([L::splat(0.1); 3]);
    let diss = Dissipation {
        alpha_u: 1.0,
        conductivity_vsig_w: false,
    };
    let mut acc = HydroAcc::<L>::default();
    for i in (0..N).step_by(L::WIDTH) {
        let d = std::array::from_fn(|k| L::splat(0.01) - L::load(&c.pos[k], i));
        let b = side(std::array::from_fn(|k| L::load(&c.vel[k], i)));
        let k = PairKernel::new(d, a.h_inv, b.h_inv);
        hydro_pair(&k, L::load(&c.mass, i), &a, &b, &diss, &mut acc);
    }
    acc.a[0].sum() + acc.du.sum()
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
    g.bench_function("hydro force simd", |b| {
        b.iter(|| force::<Simd>(black_box(&c)))
    });
    g.bench_function("hydro force scalar", |b| {
        b.iter(|| force::<f64>(black_box(&c)))
    });
    g.finish();
}

criterion_group!(benches, pairs);
criterion_main!(benches);
