//! Pure per-pair maths for Lodestar: the M4 cubic-spline kernel, its gravitational
//! softening, and the SPH pair terms, each written once over [`Lane`] so the same
//! formula serves the SIMD batches ([`Simd`]: `f64x8` where the build targets AVX-512,
//! `f64x4` elsewhere) and the scalar reference (`f64`).
//! No allocation, no threads.

pub mod cubic;
pub mod gravity;
pub mod hydro;
pub mod lane;
pub mod mhd;

pub use lane::{min_image, Lane, Simd};
