//! Reference solutions and measurements used by the tests, `lodestar plot` and validation.

pub mod outflow;
pub mod riemann;
