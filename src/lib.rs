//! Lodestar: smoothed particle magnetohydrodynamics of star formation, after Lewis, Bate &
//! Price (2015, MNRAS 451, 288).
//!
//! Data flows one way: particles → tree → density → forces → integrator → output.
//! Code units: G = 1 and μ0 = 1, with the length and mass units of each run (see
//! [`units`]); physical units appear only at the edges (setup, headers, pictures).

// Loops over the three axes index several per-axis arrays at once; iterators hide that.
#![allow(clippy::needless_range_loop)]

pub mod analyse;
pub mod analysis;
pub mod bench;
pub mod block;
pub mod density;
pub mod diagnostics;
pub mod eos;
pub mod error;
pub mod evlog;
pub mod export;
pub mod figures;
pub mod force;
pub mod gravity;
pub mod integrator;
pub mod magnetic;
pub mod morton;
pub mod neighbours;
pub mod params;
pub mod particles;
pub mod plot;
pub mod render;
pub mod resources;
pub mod scan;
pub mod setup;
pub mod simulation;
pub mod sinks;
pub mod snapshot;
pub mod tree;
pub mod units;
pub mod validate;

pub use error::{Error, Result};
