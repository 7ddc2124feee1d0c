//! Pure-Rust numerics of mares-ea: eigenstructure assignment, fixed-step RK4 closed-loop
//! simulation and Monte Carlo robustness sweeps. Nothing here knows about Python; the
//! `mares-ea-python` crate converts and validates at the boundary.
//!
//! Conventions: matrices are column-major slices, feedback is `u = -K x` (closed loop
//! `A - B K`), angles are radians.

pub mod bottom;
pub mod dense;
pub mod eigenstructure;
pub mod error;
pub mod mares;
pub mod metrics;
pub mod montecarlo;
mod random;
pub mod reference;
pub mod simulate;
pub mod spectrum;

pub use eigenstructure::{Design, DesignWarning, Designer, Free, Method, Problem, WarningKind};
pub use error::{CoreError, ErrorKind};
pub use spectrum::Complex;
