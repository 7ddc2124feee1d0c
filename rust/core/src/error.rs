//! The one error type of the core: a category (which Python exception it becomes) and a
//! message written at the failure site, where the context to say what to do is known.

use std::fmt;

/// Which part of the library rejected the request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// Eigenstructure assignment could not produce a trustworthy gain.
    Design,
    /// A simulation could not be run as asked.
    Simulation,
    /// A Monte Carlo sweep was misconfigured.
    Sweep,
    /// A bottom-following configuration (seabed, sensor, estimator, guidance) is invalid.
    Bottom,
}

#[derive(Clone, Debug, PartialEq)]
pub struct CoreError {
    pub kind: ErrorKind,
    pub message: String,
}

impl CoreError {
    pub fn design(message: impl Into<String>) -> Self {
        Self {
            kind: ErrorKind::Design,
            message: message.into(),
        }
    }

    pub fn simulation(message: impl Into<String>) -> Self {
        Self {
            kind: ErrorKind::Simulation,
            message: message.into(),
        }
    }

    pub fn sweep(message: impl Into<String>) -> Self {
        Self {
            kind: ErrorKind::Sweep,
            message: message.into(),
        }
    }

    pub fn bottom(message: impl Into<String>) -> Self {
        Self {
            kind: ErrorKind::Bottom,
            message: message.into(),
        }
    }

    pub(crate) fn non_finite(kind: ErrorKind, what: &str) -> Self {
        Self {
            kind,
            message: format!("{what} contains NaN or Inf; pass finite values"),
        }
    }

    pub(crate) fn no_convergence(kind: ErrorKind) -> Self {
        Self {
            kind,
            message: "the eigenvalue iteration did not converge; check the scaling of the matrices"
                .into(),
        }
    }
}

impl fmt::Display for CoreError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for CoreError {}
