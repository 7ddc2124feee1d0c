//! Eigenvalues of small dense real matrices, and the stability measures built on them.
//!
//! faer supplies the eigensolver: a Hessenberg reduction and multishift QR with deflation that
//! is robust on the non-normal, defective-looking matrices closed loops produce (nalgebra's
//! Schur iteration can fail to converge on such inputs). The workspace is reused, so repeated
//! calls (one per Monte Carlo sample) do not allocate.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{self, ComputeEigenvectors};
use faer::{Mat, Par};

use crate::error::{CoreError, ErrorKind};

/// A complex number as a `(re, im)` pair; the core does no complex arithmetic beyond this.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Complex {
    pub re: f64,
    pub im: f64,
}

impl Complex {
    pub const fn new(re: f64, im: f64) -> Self {
        Self { re, im }
    }

    pub fn abs(self) -> f64 {
        self.re.hypot(self.im)
    }

    pub fn dist(self, other: Complex) -> f64 {
        (self.re - other.re).hypot(self.im - other.im)
    }

    pub fn conj(self) -> Self {
        Self::new(self.re, -self.im)
    }
}

impl std::fmt::Display for Complex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.im == 0.0 {
            write!(f, "{}", self.re)
        } else if self.im > 0.0 {
            write!(f, "{}+{}j", self.re, self.im)
        } else {
            write!(f, "{}{}j", self.re, self.im)
        }
    }
}

/// Reusable eigenvalue solver for `n x n` real matrices.
pub struct Eigensolver {
    n: usize,
    mat: Mat<f64>,
    re: faer::diag::Diag<f64>,
    im: faer::diag::Diag<f64>,
    buffer: MemBuffer,
}

impl Eigensolver {
    pub fn new(n: usize) -> Self {
        let scratch = evd::evd_scratch::<f64>(
            n,
            ComputeEigenvectors::No,
            ComputeEigenvectors::No,
            Par::Seq,
            Default::default(),
        );
        Self {
            n,
            mat: Mat::zeros(n, n),
            re: faer::diag::Diag::zeros(n),
            im: faer::diag::Diag::zeros(n),
            buffer: MemBuffer::new(scratch),
        }
    }

    pub fn dim(&self) -> usize {
        self.n
    }

    /// Eigenvalues of the column-major `n x n` matrix `a`, written to `out` (length `n`).
    pub fn eigenvalues(
        &mut self,
        a: &[f64],
        out: &mut [Complex],
        kind: ErrorKind,
    ) -> Result<(), CoreError> {
        let n = self.n;
        debug_assert_eq!(a.len(), n * n);
        debug_assert_eq!(out.len(), n);
        if a.iter().any(|v| !v.is_finite()) {
            return Err(CoreError::non_finite(
                kind,
                "the matrix passed to the eigensolver",
            ));
        }
        if n == 0 {
            return Ok(());
        }
        for j in 0..n {
            for i in 0..n {
                self.mat[(i, j)] = a[i + j * n];
            }
        }
        evd::evd_real(
            self.mat.as_ref(),
            self.re.as_mut(),
            self.im.as_mut(),
            None,
            None,
            Par::Seq,
            MemStack::new(&mut self.buffer),
            Default::default(),
        )
        .map_err(|_| CoreError::no_convergence(kind))?;
        for (k, slot) in out.iter_mut().enumerate() {
            *slot = Complex::new(self.re[k], self.im[k]);
        }
        Ok(())
    }
}

/// Largest real part (the spectral abscissa); the system is asymptotically stable iff < 0.
pub fn spectral_abscissa(eigs: &[Complex]) -> f64 {
    eigs.iter().fold(f64::NEG_INFINITY, |m, e| m.max(e.re))
}

/// Smallest damping ratio `-re / |lambda|` over the spectrum; 1 for a spectrum of negative
/// reals, negative if any mode is unstable. A zero eigenvalue has damping 0 by convention.
pub fn min_damping(eigs: &[Complex]) -> f64 {
    eigs.iter().fold(f64::INFINITY, |m, e| {
        let mag = e.abs();
        let zeta = if mag == 0.0 { 0.0 } else { -e.re / mag };
        m.min(zeta)
    })
}

/// Reorder `achieved` so that entry `i` is the achieved eigenvalue closest to `requested[i]`,
/// pairing globally by increasing distance (robust for clusters, exact for a correct design).
pub fn match_to(requested: &[Complex], achieved: &[Complex], out: &mut [Complex]) {
    let n = requested.len();
    let mut pairs: Vec<(f64, usize, usize)> = Vec::with_capacity(n * n);
    for (i, r) in requested.iter().enumerate() {
        for (j, a) in achieved.iter().enumerate() {
            pairs.push((r.dist(*a), i, j));
        }
    }
    pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut used_r = vec![false; n];
    let mut used_a = vec![false; n];
    for (_, i, j) in pairs {
        if !used_r[i] && !used_a[j] {
            used_r[i] = true;
            used_a[j] = true;
            out[i] = achieved[j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigenvalues_of_rotation_block() {
        let mut solver = Eigensolver::new(2);
        let mut out = [Complex::default(); 2];
        // [[-1, 2], [-2, -1]] (column-major) has eigenvalues -1 +/- 2j.
        solver
            .eigenvalues(&[-1.0, -2.0, 2.0, -1.0], &mut out, ErrorKind::Design)
            .unwrap();
        let mut ims: Vec<f64> = out.iter().map(|e| e.im).collect();
        ims.sort_by(f64::total_cmp);
        assert!((ims[0] + 2.0).abs() < 1e-12 && (ims[1] - 2.0).abs() < 1e-12);
        assert!(out.iter().all(|e| (e.re + 1.0).abs() < 1e-12));
        assert!((min_damping(&out) - 1.0 / 5f64.sqrt()).abs() < 1e-12);
        assert!((spectral_abscissa(&out) + 1.0).abs() < 1e-12);
    }

    #[test]
    fn matching_reorders() {
        let req = [Complex::new(-1.0, 0.0), Complex::new(-3.0, 0.0)];
        let ach = [Complex::new(-3.0 + 1e-12, 0.0), Complex::new(-1.0, 0.0)];
        let mut out = [Complex::default(); 2];
        match_to(&req, &ach, &mut out);
        assert_eq!(out[0], ach[1]);
        assert_eq!(out[1], ach[0]);
    }
}
