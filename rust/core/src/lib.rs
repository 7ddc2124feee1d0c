//! Pure-Rust numerics of mares-ea: eigenstructure assignment, fixed-step RK4 closed-loop
//! simulation and Monte Carlo robustness sweeps. Nothing here knows about Python; the
//! `mares-ea-python` crate converts and validates at the boundary.
//!
//! Conventions: matrices are column-major slices, feedback is `u = -K x` (closed loop
//! `A - B K`), angles are radians, the frame is NED (`x` forward, depth `z` down, pitch
//! `theta` positive nose up). The MARES plant keeps the paper's kinematic row
//! `z' = w + u0 theta` verbatim, which reads the other way (see [`mares`]).

pub mod antiwindup;
pub mod bottom;
pub mod dense;
pub mod dynamics;
pub mod eigenstructure;
pub mod error;
pub mod feedforward;
pub mod lanes;
pub mod mares;
pub mod metrics;
pub mod montecarlo;
pub mod random;
mod real;
pub mod reference;
pub mod sampled;
pub mod simulate;
pub mod spectrum;
pub mod truth;
pub mod vehicle;

pub use eigenstructure::{Design, DesignWarning, Designer, Free, Method, Problem, WarningKind};
pub use error::{CoreError, ErrorKind};
pub use spectrum::Complex;
