//! Eigenvalues of small dense real matrices, and the stability measures built on them.
//!
//! The eigenvalues come from a Hessenberg reduction and the double-shift Francis QR iteration
//! of LAPACK's `dlahqr` (its deflation test, exceptional shifts and `dlanv2` standardisation
//! of 2 x 2 blocks), which is what LAPACK itself uses up to order 75; as LAPACK's `dgeev`
//! does, a matrix whose largest entry is outside `[SMALL_NORM, 1 / SMALL_NORM]` is first
//! scaled (here by a power of two, exactly). At the sizes of closed loops (5 to 20 states)
//! faer's general solver costs about twice as much: on the paper's 7 x 7 closed loop about 64k
//! instructions, this kernel about 34k (criterion `spectrum/mares_closed_loop_7`). faer solves
//! the larger matrices (by multishift QR with aggressive early deflation), and, as a second,
//! independent implementation, any matrix on which this iteration fails to converge.
//! Workspaces are reused, so repeated calls (one per Monte Carlo sample) do not allocate.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{self, ComputeEigenvectors};
use faer::{Mat, Par};

use crate::dense::norm;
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
        let (re, im) = (Short(self.re), Short(self.im));
        if self.im == 0.0 {
            write!(f, "{re}")
        } else if self.im > 0.0 {
            write!(f, "{re}+{im}j")
        } else {
            write!(f, "{re}{im}j")
        }
    }
}

/// A number for a message: as `{}` writes it in the usual range, in exponent form outside it
/// (where `{}` writes every digit of `1e300`).
struct Short(f64);

impl std::fmt::Display for Short {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a == 0.0 || !a.is_finite() || (1e-5..1e16).contains(&a) {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

/// Reusable eigenvalue solver for `n x n` real matrices.
pub struct Eigensolver {
    n: usize,
    /// The (scaled) matrix, reduced in place to Hessenberg form and iterated on, or handed to
    /// faer (column-major).
    h: Vec<f64>,
    /// faer's solver, built on first use: for `n > FRANCIS_UP_TO` and where the iteration
    /// fails.
    faer: Option<FaerSolver>,
}

/// LAPACK's crossover (`dhseqr`'s `NMIN`): up to this order the double-shift iteration is the
/// faster one; above it, multishift QR.
const FRANCIS_UP_TO: usize = 75;

/// `dgeev`'s scaling thresholds: `sqrt(safmin) / eps` (2^-459, 6.7e-139) and its inverse. Within
/// them neither the reduction nor the iteration can overflow, and the absolute part of the
/// deflation test (`n safmin / eps`) stays negligible.
const SMALL_NORM: f64 = 6.717_876_107_567_089e-139;

impl Eigensolver {
    pub fn new(n: usize) -> Self {
        Self {
            n,
            h: vec![0.0; n * n],
            faer: (n > FRANCIS_UP_TO).then(|| FaerSolver::new(n)),
        }
    }

    pub fn dim(&self) -> usize {
        self.n
    }

    /// Eigenvalues of the column-major `n x n` matrix `a`, written to `out` (length `n`) in
    /// the order of the diagonal of a real Schur form; a complex pair is exactly conjugate,
    /// positive imaginary part first.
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
        // A power of two that brings the largest entry near 1 if it is outside dgeev's range:
        // the scaled matrix is exact, and so is unscaling the eigenvalues (barring their own
        // overflow or underflow).
        let largest = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let exponent = if largest > 0.0 && !(SMALL_NORM..=1.0 / SMALL_NORM).contains(&largest) {
            -(largest.log2().round() as i32)
        } else {
            0
        };
        // Two factors, so that each is finite for any exponent a finite matrix can need.
        let factors = |e: i32| (2f64.powi(e / 2), 2f64.powi(e - e / 2));
        let (f1, f2) = factors(exponent);
        let h = &mut self.h;
        let fill = |h: &mut Vec<f64>| {
            h.clear();
            if exponent == 0 {
                h.extend_from_slice(a);
            } else {
                h.extend(a.iter().map(|&v| v * f1 * f2));
            }
        };
        fill(h);
        let solved = n <= FRANCIS_UP_TO && {
            hessenberg(h, n);
            // Finite input gives a finite reduction; the guard keeps a non-finite one from
            // running the whole iteration count before the fallback.
            h.iter().all(|v| v.is_finite())
                && francis(h, n, out)
                && out.iter().all(|e| e.re.is_finite() && e.im.is_finite())
        };
        if !solved {
            fill(h);
            self.faer
                .get_or_insert_with(|| FaerSolver::new(n))
                .eigenvalues(h, out, kind)?;
        }
        if exponent != 0 {
            let (g1, g2) = factors(-exponent);
            for e in out.iter_mut() {
                *e = Complex::new(e.re * g1 * g2, e.im * g1 * g2);
            }
        }
        Ok(())
    }
}

/// faer's eigenvalue solver with its workspace.
struct FaerSolver {
    mat: Mat<f64>,
    re: faer::diag::Diag<f64>,
    im: faer::diag::Diag<f64>,
    buffer: MemBuffer,
}

impl FaerSolver {
    fn new(n: usize) -> Self {
        let scratch = evd::evd_scratch::<f64>(
            n,
            ComputeEigenvectors::No,
            ComputeEigenvectors::No,
            Par::Seq,
            Default::default(),
        );
        Self {
            mat: Mat::zeros(n, n),
            re: faer::diag::Diag::zeros(n),
            im: faer::diag::Diag::zeros(n),
            buffer: MemBuffer::new(scratch),
        }
    }

    fn eigenvalues(
        &mut self,
        a: &[f64],
        out: &mut [Complex],
        kind: ErrorKind,
    ) -> Result<(), CoreError> {
        let n = out.len();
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

/// The Householder reflector `I - tau [1; v] [1; v]^T` that maps `[alpha; x]` to
/// `[beta; 0]` (LAPACK's `dlarfg`): returns `(beta, tau)` and leaves `v` in `x`.
fn reflector(alpha: f64, x: &mut [f64]) -> (f64, f64) {
    let xnorm = norm(x);
    if xnorm == 0.0 {
        return (alpha, 0.0);
    }
    let beta = -norm(&[alpha, xnorm]).copysign(alpha);
    let scale = 1.0 / (alpha - beta);
    x.iter_mut().for_each(|v| *v *= scale);
    (beta, (beta - alpha) / beta)
}

/// Reduce the column-major `n x n` matrix `h` to upper Hessenberg form by Householder
/// similarity transformations (eigenvalues only: the reflectors are not kept).
fn hessenberg(h: &mut [f64], n: usize) {
    let mut v = [0.0; FRANCIS_UP_TO];
    let mut w = [0.0; FRANCIS_UP_TO];
    for k in 0..n.saturating_sub(2) {
        // The reflector of rows k+1..n of column k.
        let len = n - k - 1;
        let col = &mut h[k * n + k + 1..(k + 1) * n];
        v[1..len].copy_from_slice(&col[1..]);
        let (beta, tau) = reflector(col[0], &mut v[1..len]);
        if tau == 0.0 {
            continue;
        }
        v[0] = 1.0;
        col[0] = beta;
        col[1..].iter_mut().for_each(|x| *x = 0.0);
        let v = &v[..len];
        // From the left, on columns k+1..n: H <- H - tau v (v^T H).
        for j in k + 1..n {
            let c = &mut h[j * n + k + 1..(j + 1) * n];
            let s = tau * c.iter().zip(v).map(|(a, b)| a * b).sum::<f64>();
            c.iter_mut().zip(v).for_each(|(a, b)| *a -= s * b);
        }
        // From the right, on all rows: H <- H - tau (H v) v^T.
        let w = &mut w[..n];
        w.iter_mut().for_each(|x| *x = 0.0);
        for (j, &vj) in (k + 1..n).zip(v) {
            let c = &h[j * n..(j + 1) * n];
            w.iter_mut().zip(c).for_each(|(a, b)| *a += b * vj);
        }
        for (j, &vj) in (k + 1..n).zip(v) {
            let c = &mut h[j * n..(j + 1) * n];
            c.iter_mut()
                .zip(w.iter())
                .for_each(|(a, b)| *a -= tau * b * vj);
        }
    }
}

/// Eigenvalues of the upper Hessenberg `h` (column-major, overwritten) by the double-shift
/// Francis iteration of LAPACK's `dlahqr` without the Schur vectors; false if a block fails to
/// converge in `30 max(10, n)` iterations.
fn francis(h: &mut [f64], n: usize, out: &mut [Complex]) -> bool {
    if n == 0 {
        return true;
    }
    const EXCEPTIONAL: usize = 10;
    let at = |i: usize, j: usize| i + j * n;
    let ulp = f64::EPSILON;
    let small = f64::MIN_POSITIVE * (n as f64 / ulp);
    let max_iterations = 30 * n.max(10);
    let mut i = n - 1;
    let mut since_deflation = 0usize;
    loop {
        // Find the active block l..=i, iterate until its bottom 1 x 1 or 2 x 2 splits off.
        let mut l = 0;
        let mut its = 0;
        loop {
            // The highest negligible subdiagonal entry at or above the last one found.
            let mut k = i;
            while k > l {
                let sub = h[at(k, k - 1)].abs();
                if sub <= small {
                    break;
                }
                let mut tst = h[at(k - 1, k - 1)].abs() + h[at(k, k)].abs();
                if tst == 0.0 {
                    if k >= 2 {
                        tst += h[at(k - 1, k - 2)].abs();
                    }
                    if k + 1 < n {
                        tst += h[at(k + 1, k)].abs();
                    }
                }
                // Ahues and Tisseur's test: negligible relative to the neighbouring entries.
                if sub <= ulp * tst {
                    let sup = h[at(k - 1, k)].abs();
                    let (ab, ba) = (sub.max(sup), sub.min(sup));
                    let diff = (h[at(k - 1, k - 1)] - h[at(k, k)]).abs();
                    let hkk = h[at(k, k)].abs();
                    let (aa, bb) = (hkk.max(diff), hkk.min(diff));
                    let s = aa + ab;
                    if ba * (ab / s) <= small.max(ulp * (bb * (aa / s))) {
                        break;
                    }
                }
                k -= 1;
            }
            l = k;
            if l > 0 {
                h[at(l, l - 1)] = 0.0;
            }
            if l + 1 >= i {
                break;
            }
            if its == max_iterations {
                return false;
            }
            its += 1;
            since_deflation += 1;
            francis_step(h, n, l, i, since_deflation, EXCEPTIONAL);
        }
        if l == i {
            out[i] = Complex::new(h[at(i, i)], 0.0);
        } else {
            let (a, b) = (h[at(i - 1, i - 1)], h[at(i - 1, i)]);
            let (c, d) = (h[at(i, i - 1)], h[at(i, i)]);
            let (first, second) = standard_2x2(a, b, c, d);
            out[i - 1] = first;
            out[i] = second;
        }
        since_deflation = 0;
        if l == 0 {
            return true;
        }
        i = l - 1;
    }
}

/// One double-shift QR sweep on the active block `l..=i` (at least 3 x 3) of `h`, with
/// `dlahqr`'s shifts: the eigenvalues of the trailing 2 x 2 block, or every
/// `exceptional`-th iteration since the last deflation, an ad hoc shift that breaks cycles.
fn francis_step(h: &mut [f64], n: usize, l: usize, i: usize, iteration: usize, exceptional: usize) {
    let at = |r: usize, c: usize| r + c * n;
    let ulp = f64::EPSILON;
    let (h11, h12, h21, h22) = if iteration % (2 * exceptional) == 0 {
        let s = h[at(i, i - 1)].abs() + h[at(i - 1, i - 2)].abs();
        let h11 = 0.75 * s + h[at(i, i)];
        (h11, -0.4375 * s, s, h11)
    } else if iteration % exceptional == 0 {
        let s = h[at(l + 1, l)].abs() + h[at(l + 2, l + 1)].abs();
        let h11 = 0.75 * s + h[at(l, l)];
        (h11, -0.4375 * s, s, h11)
    } else {
        (
            h[at(i - 1, i - 1)],
            h[at(i - 1, i)],
            h[at(i, i - 1)],
            h[at(i, i)],
        )
    };
    // The shifts (rt1r + i rt1i, rt2r + i rt2i); two equal reals where the block's
    // eigenvalues are real (the one closer to h22).
    let s = h11.abs() + h12.abs() + h21.abs() + h22.abs();
    let (rt1r, rt1i, rt2r, rt2i) = if s == 0.0 {
        (0.0, 0.0, 0.0, 0.0)
    } else {
        let (h11, h12, h21, h22) = (h11 / s, h12 / s, h21 / s, h22 / s);
        let tr = (h11 + h22) / 2.0;
        let det = (h11 - tr) * (h22 - tr) - h12 * h21;
        let rtdisc = det.abs().sqrt();
        if det >= 0.0 {
            (tr * s, rtdisc * s, tr * s, -rtdisc * s)
        } else {
            let (a, b) = (tr + rtdisc, tr - rtdisc);
            let r = if (a - h22).abs() <= (b - h22).abs() {
                a
            } else {
                b
            } * s;
            (r, 0.0, r, 0.0)
        }
    };
    // Start where two consecutive subdiagonal entries are small enough for the bulge to
    // begin there.
    let mut v = [0.0; 3];
    let mut m = i - 2;
    loop {
        let h21s = h[at(m + 1, m)];
        let s = (h[at(m, m)] - rt2r).abs() + rt2i.abs() + h21s.abs();
        let h21s = h21s / s;
        v[0] = h21s * h[at(m, m + 1)] + (h[at(m, m)] - rt1r) * ((h[at(m, m)] - rt2r) / s)
            - rt1i * (rt2i / s);
        v[1] = h21s * (h[at(m, m)] + h[at(m + 1, m + 1)] - rt1r - rt2r);
        v[2] = h21s * h[at(m + 2, m + 1)];
        let s = v[0].abs() + v[1].abs() + v[2].abs();
        v.iter_mut().for_each(|x| *x /= s);
        if m == l {
            break;
        }
        let h00 = h[at(m, m - 1)].abs() * (v[1].abs() + v[2].abs());
        let h01 = v[0].abs()
            * (h[at(m - 1, m - 1)].abs() + h[at(m, m)].abs() + h[at(m + 1, m + 1)].abs());
        if h00 <= ulp * h01 {
            break;
        }
        m -= 1;
    }
    // Chase the bulge down the block.
    for k in m..i {
        let nr = 3.min(i - k + 1);
        if k > m {
            for (r, x) in v.iter_mut().enumerate().take(nr) {
                *x = h[at(k + r, k - 1)];
            }
        }
        let (beta, t1) = reflector(v[0], &mut v[1..nr]);
        v[0] = beta;
        if k > m {
            h[at(k, k - 1)] = beta;
            h[at(k + 1, k - 1)] = 0.0;
            if k + 2 < i + 1 {
                h[at(k + 2, k - 1)] = 0.0;
            }
        } else if m > l {
            // Not -h[k, k-1]: that is wrong where v[1] and v[2] underflow (dlahqr's note).
            h[at(k, k - 1)] *= 1.0 - t1;
        }
        // Apply the reflector to rows k..k+nr (columns k..=i) and to columns k..k+nr (rows
        // l..=min(k+3, i)), as slices: a column's rows are contiguous, the columns are split
        // apart.
        let t = [t1, t1 * v[1], t1 * v[2]];
        let u = [1.0, v[1], v[2]];
        if nr == 3 {
            for c in h[k * n..(i + 1) * n].chunks_exact_mut(n) {
                let c: &mut [f64; 3] = (&mut c[k..k + 3]).try_into().expect("3 rows");
                let sum = c[0] + u[1] * c[1] + u[2] * c[2];
                c[0] -= sum * t[0];
                c[1] -= sum * t[1];
                c[2] -= sum * t[2];
            }
        } else {
            for c in h[k * n..(i + 1) * n].chunks_exact_mut(n) {
                let sum = c[k] + u[1] * c[k + 1];
                c[k] -= sum * t[0];
                c[k + 1] -= sum * t[1];
            }
        }
        let last = (k + 3).min(i);
        let (_, tail) = h.split_at_mut(k * n);
        let (c0, tail) = tail.split_at_mut(n);
        let (c1, tail) = tail.split_at_mut(n);
        let rows = l..=last;
        if nr == 3 {
            let c2 = &mut tail[..n];
            let (c0, c1, c2) = (&mut c0[rows.clone()], &mut c1[rows.clone()], &mut c2[rows]);
            for ((x0, x1), x2) in c0.iter_mut().zip(c1.iter_mut()).zip(c2.iter_mut()) {
                let sum = *x0 + u[1] * *x1 + u[2] * *x2;
                *x0 -= sum * t[0];
                *x1 -= sum * t[1];
                *x2 -= sum * t[2];
            }
        } else {
            let (c0, c1) = (&mut c0[rows.clone()], &mut c1[rows]);
            for (x0, x1) in c0.iter_mut().zip(c1.iter_mut()) {
                let sum = *x0 + u[1] * *x1;
                *x0 -= sum * t[0];
                *x1 -= sum * t[1];
            }
        }
    }
}

/// The eigenvalues of `[[a, b], [c, d]]` from its standardised Schur form (LAPACK's
/// `dlanv2`): a real pair, or a complex pair `(p + qi, p - qi)`, `q > 0`, computed without the
/// cancellation of the characteristic polynomial's roots.
fn standard_2x2(mut a: f64, mut b: f64, mut c: f64, mut d: f64) -> (Complex, Complex) {
    const MULTPL: f64 = 4.0;
    // Powers of two bracketing the range where the rotation's ratios are safe.
    let (safmn2, safmx2) = (2f64.powi(-485), 2f64.powi(485));
    let sign = |x: f64| 1f64.copysign(x);
    // Already standard: upper triangular, or a complex pair with equal diagonal.
    let standard = c == 0.0 || (b != 0.0 && a - d == 0.0 && sign(b) != sign(c));
    if standard {
    } else if b == 0.0 {
        // Swap rows and columns.
        std::mem::swap(&mut a, &mut d);
        b = -c;
        c = 0.0;
    } else {
        let mut temp = a - d;
        let p = 0.5 * temp;
        let bcmax = b.abs().max(c.abs());
        let bcmis = b.abs().min(c.abs()) * sign(b) * sign(c);
        let scale = p.abs().max(bcmax);
        let z = (p / scale) * p + (bcmax / scale) * bcmis;
        if z >= MULTPL * f64::EPSILON {
            // Real eigenvalues.
            let z = p + (scale.sqrt() * z.sqrt()).copysign(p);
            a = d + z;
            d -= (bcmax / z) * bcmis;
            c = 0.0;
        } else {
            // Complex or (almost) equal real eigenvalues: make the diagonal equal.
            let mut sigma = b + c;
            for _ in 0..=20 {
                let scale = temp.abs().max(sigma.abs());
                if scale >= safmx2 {
                    sigma *= safmn2;
                    temp *= safmn2;
                } else if scale <= safmn2 {
                    sigma *= safmx2;
                    temp *= safmx2;
                } else {
                    break;
                }
            }
            let p = 0.5 * temp;
            let tau = sigma.hypot(temp);
            let cs = (0.5 * (1.0 + sigma.abs() / tau)).sqrt();
            let sn = -(p / (tau * cs)) * sign(sigma);
            let (aa, bb) = (a * cs + b * sn, -a * sn + b * cs);
            let (cc, dd) = (c * cs + d * sn, -c * sn + d * cs);
            b = bb * cs + dd * sn;
            c = -aa * sn + cc * cs;
            let mean = 0.5 * ((aa * cs + cc * sn) + (-bb * sn + dd * cs));
            a = mean;
            d = mean;
            if c != 0.0 && b != 0.0 && sign(b) == sign(c) {
                // Real after all.
                let p = (b.abs().sqrt() * c.abs().sqrt()).copysign(c);
                a = mean + p;
                d = mean - p;
                c = 0.0;
            } else if c != 0.0 && b == 0.0 {
                b = -c;
                c = 0.0;
            }
        }
    }
    if c == 0.0 {
        (Complex::new(a, 0.0), Complex::new(d, 0.0))
    } else {
        let q = b.abs().sqrt() * c.abs().sqrt();
        (Complex::new(a, q), Complex::new(d, -q))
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
    fn a_complex_number_in_a_message_is_short_at_any_magnitude() {
        let show = |re, im| Complex::new(re, im).to_string();
        assert_eq!(show(-2.0, 0.0), "-2");
        assert_eq!(show(-1.5, 0.25), "-1.5+0.25j");
        assert_eq!(show(0.5, -3.0), "0.5-3j");
        assert_eq!(show(-1e300, 0.0), "-1e300");
        assert_eq!(show(-3e-200, 2e250), "-3e-200+2e250j");
        assert_eq!(show(f64::NAN, 0.0), "NaN");
    }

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

    use rand_chacha::rand_core::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn uniform(rng: &mut ChaCha8Rng) -> f64 {
        (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    /// The eigenvalues, from the Francis iteration itself (not faer's fallback).
    fn solve(a: &[f64], n: usize) -> Vec<Complex> {
        let mut out = vec![Complex::default(); n];
        let mut solver = Eigensolver::new(n);
        solver.eigenvalues(a, &mut out, ErrorKind::Design).unwrap();
        assert!(solver.faer.is_none(), "fell back to faer");
        out
    }

    fn faer_solve(a: &[f64], n: usize) -> Vec<Complex> {
        let mut out = vec![Complex::default(); n];
        FaerSolver::new(n)
            .eigenvalues(a, &mut out, ErrorKind::Design)
            .unwrap();
        out
    }

    /// The largest distance between the two spectra, paired by `match_to`.
    fn spectra_distance(a: &[Complex], b: &[Complex]) -> f64 {
        let mut paired = vec![Complex::default(); a.len()];
        match_to(a, b, &mut paired);
        a.iter()
            .zip(&paired)
            .map(|(x, y)| x.dist(*y))
            .fold(0.0, f64::max)
    }

    fn frobenius(a: &[f64]) -> f64 {
        a.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    /// Complex eigenvalues come as exact conjugates, positive imaginary part first.
    fn assert_pairs(eigs: &[Complex]) {
        let mut k = 0;
        while k < eigs.len() {
            if eigs[k].im != 0.0 {
                assert!(eigs[k].im > 0.0, "{eigs:?}");
                assert_eq!(eigs[k + 1], eigs[k].conj(), "{eigs:?}");
                k += 2;
            } else {
                k += 1;
            }
        }
    }

    #[test]
    fn francis_agrees_with_faer_on_random_matrices() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut worst = 0.0f64;
        for trial in 0..600usize {
            let n = 1 + trial % 12;
            // Dense random, then closed-loop-like (a chain of integrators minus a random
            // rank-2 feedback), then the dense ones rescaled far from 1.
            let mut a: Vec<f64> = (0..n * n).map(|_| uniform(&mut rng)).collect();
            if trial % 3 == 1 {
                for j in 0..n {
                    for i in 0..n {
                        let chain = if i + 1 == j { 1.0 } else { 0.0 };
                        let feedback =
                            uniform(&mut rng) * if i >= n.saturating_sub(2) { 5.0 } else { 0.0 };
                        a[i + j * n] = chain - feedback;
                    }
                }
            }
            if trial % 3 == 2 {
                let scale = if trial % 2 == 0 { 1e-150 } else { 1e150 };
                a.iter_mut().for_each(|v| *v *= scale);
            }
            let (ours, theirs) = (solve(&a, n), faer_solve(&a, n));
            assert_pairs(&ours);
            let norm = frobenius(&a);
            let distance = spectra_distance(&ours, &theirs) / norm;
            worst = worst.max(distance);
            assert!(
                distance <= 1e-9,
                "trial {trial} (n = {n}): {distance:e}\n{ours:?}\n{theirs:?}"
            );
            // The trace is the sum of the eigenvalues.
            let trace: f64 = (0..n).map(|i| a[i + i * n]).sum();
            let sum: f64 = ours.iter().map(|e| e.re).sum();
            assert!(
                (trace - sum).abs() <= 1e-12 * n as f64 * norm,
                "trial {trial}"
            );
        }
        assert!(worst > 0.0, "the comparison compared nothing");
    }

    #[test]
    fn the_same_matrix_permuted_or_rescaled_has_the_same_spectrum() {
        // P A P^T (the states in another order) and c A, for c inside and far outside the
        // range where no scaling happens: the same eigenvalues (times c) to rounding.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for trial in 0..200usize {
            let n = 2 + trial % 9;
            let a: Vec<f64> = (0..n * n).map(|_| uniform(&mut rng)).collect();
            let perm: Vec<usize> = (0..n).map(|i| (i * 5 + trial) % n).collect();
            let mut seen = vec![false; n];
            if perm.iter().any(|&p| std::mem::replace(&mut seen[p], true)) {
                continue; // not a permutation for this n
            }
            let permuted: Vec<f64> = (0..n * n)
                .map(|k| a[perm[k % n] + perm[k / n] * n])
                .collect();
            let base = solve(&a, n);
            let tol = 1e-10 * frobenius(&a);
            assert!(
                spectra_distance(&base, &solve(&permuted, n)) <= tol,
                "trial {trial}"
            );
            for c in [3.7, 2f64.powi(-600), 1e200] {
                let scaled: Vec<f64> = a.iter().map(|v| v * c).collect();
                let want: Vec<Complex> = base
                    .iter()
                    .map(|e| Complex::new(e.re * c, e.im * c))
                    .collect();
                let got = solve(&scaled, n);
                assert!(
                    spectra_distance(&want, &got) <= tol * c,
                    "trial {trial}, c = {c:e}"
                );
            }
        }
    }

    #[test]
    fn triangular_and_diagonal_matrices_give_their_diagonal_exactly() {
        let n = 5;
        let mut a = vec![0.0; n * n];
        for j in 0..n {
            a[j + j * n] = -(j as f64) - 0.5;
            for i in 0..j {
                a[i + j * n] = (i + 2 * j) as f64;
            }
        }
        let mut eigs: Vec<f64> = solve(&a, n).iter().map(|e| e.re).collect();
        eigs.sort_by(|x, y| y.total_cmp(x));
        assert_eq!(eigs, vec![-0.5, -1.5, -2.5, -3.5, -4.5]);
        assert!(solve(&[0.0; 16], 4)
            .iter()
            .all(|e| *e == Complex::default()));
        assert_eq!(solve(&[3.0], 1), vec![Complex::new(3.0, 0.0)]);
        assert!(solve(&[], 0).is_empty());
    }

    #[test]
    fn a_cyclic_shift_needs_and_gets_the_exceptional_shifts() {
        // The standard shifts of a cyclic permutation are all zero and the iteration stalls
        // without the exceptional ones; its eigenvalues are the n-th roots of unity.
        for n in [3, 4, 5, 8] {
            let mut a = vec![0.0; n * n];
            for j in 0..n {
                a[(j + 1) % n + j * n] = 1.0;
            }
            let mut h = a.clone();
            hessenberg(&mut h, n);
            let mut out = vec![Complex::default(); n];
            assert!(francis(&mut h, n, &mut out), "n = {n}: no convergence");
            assert_pairs(&out);
            let roots: Vec<Complex> = (0..n)
                .map(|k| {
                    let t = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
                    Complex::new(t.cos(), t.sin())
                })
                .collect();
            assert!(spectra_distance(&roots, &out) < 1e-13, "n = {n}: {out:?}");
        }
    }

    #[test]
    fn a_jordan_block_is_found_to_its_sensitivity() {
        // A defective eigenvalue of multiplicity 4 perturbs by about eps^(1/4) = 1.2e-4; it is
        // hidden by a similarity with a (symmetric, orthogonal) Householder reflector T, so
        // that the iteration has to find it.
        let n = 4;
        let mut jordan = vec![0.0; n * n];
        for j in 0..n {
            jordan[j + j * n] = -2.0;
            if j > 0 {
                jordan[(j - 1) + j * n] = 1.0;
            }
        }
        let v = [1.0, -2.0, 0.5, 3.0];
        let vv: f64 = v.iter().map(|x| x * x).sum();
        let t: Vec<f64> = (0..n * n)
            .map(|k| f64::from(u8::from(k % n == k / n)) - 2.0 * v[k % n] * v[k / n] / vv)
            .collect();
        let product = |x: &[f64], y: &[f64]| -> Vec<f64> {
            (0..n * n)
                .map(|k| (0..n).map(|l| x[k % n + l * n] * y[l + (k / n) * n]).sum())
                .collect()
        };
        let hidden = product(&product(&t, &jordan), &t);
        assert!(
            hidden.iter().filter(|x| x.abs() > 1e-3).count() > 2 * n,
            "not hidden"
        );
        for e in solve(&hidden, n) {
            assert!(e.dist(Complex::new(-2.0, 0.0)) < 1e-3, "{e:?}");
        }
        for e in solve(&jordan, n) {
            assert_eq!(e, Complex::new(-2.0, 0.0));
        }
    }

    #[test]
    fn two_by_two_blocks_are_standardised() {
        // [a b; c d] column-major as [a, c, b, d], with both eigenvalues: real with b c > 0,
        // complex pairs with equal and with different diagonals, real with b = 0 (the swap),
        // and real with c = 0 (already triangular).
        let cases = [
            (
                [1.0, 3.0, 2.0, 4.0],
                [
                    (2.5 + 33f64.sqrt() / 2.0, 0.0),
                    (2.5 - 33f64.sqrt() / 2.0, 0.0),
                ],
            ),
            ([-1.0, -2.0, 2.0, -1.0], [(-1.0, 2.0), (-1.0, -2.0)]),
            ([1.0, 2.0, -5.0, 3.0], [(2.0, 3.0), (2.0, -3.0)]),
            ([1.0, 3.0, 0.0, 2.0], [(1.0, 0.0), (2.0, 0.0)]),
            ([1.0, 0.0, 3.0, 2.0], [(1.0, 0.0), (2.0, 0.0)]),
        ];
        for (a, want) in cases {
            let eigs = solve(&a, 2);
            assert_pairs(&eigs);
            let want = want.map(|(re, im)| Complex::new(re, im));
            assert!(
                spectra_distance(&want, &eigs) <= 1e-14 * 5.0,
                "{a:?}: {eigs:?}"
            );
        }
        let (x, y) = standard_2x2(1.0, 1e-20, 1e-20, 1.0);
        assert_eq!((x.im, y.im), (0.0, 0.0));
        assert!((x.re - 1.0).abs() < 1e-15 && (y.re - 1.0).abs() < 1e-15);
    }

    #[test]
    fn extreme_magnitudes_are_scaled_first() {
        // [[-1, 2], [-2, -1]] has -1 +/- 2j: at 1e-300 the deflation test's absolute floor
        // would split it, at 1e308 its sums overflow, and subnormal entries would overflow
        // the reflectors, without the scaling.
        for scale in [1e-300, 1e-310, 1e150, 1e308 / 4.0] {
            let a = [-1.0, -2.0, 2.0, -1.0].map(|v| v * scale);
            let eigs = solve(&a, 2);
            let want = [
                Complex::new(-scale, 2.0 * scale),
                Complex::new(-scale, -2.0 * scale),
            ];
            assert!(
                spectra_distance(&want, &eigs) <= 1e-12 * scale,
                "{scale:e}: {eigs:?}"
            );
        }
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let n = 20;
        let a: Vec<f64> = (0..n * n).map(|_| uniform(&mut rng)).collect();
        let big: Vec<f64> = a.iter().map(|v| v * 1e307).collect();
        let want: Vec<Complex> = solve(&a, n)
            .iter()
            .map(|e| Complex::new(e.re * 1e307, e.im * 1e307))
            .collect();
        assert!(spectra_distance(&want, &solve(&big, n)) <= 1e-12 * 1e307 * frobenius(&a));
    }

    #[test]
    fn large_matrices_go_to_faer() {
        let n = FRANCIS_UP_TO + 1;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let a: Vec<f64> = (0..n * n).map(|_| uniform(&mut rng)).collect();
        let mut solver = Eigensolver::new(n);
        let mut eigs = vec![Complex::default(); n];
        solver
            .eigenvalues(&a, &mut eigs, ErrorKind::Design)
            .unwrap();
        assert!(solver.faer.is_some());
        assert_eq!(eigs, faer_solve(&a, n));
        assert_pairs(&eigs);
        // One order below, the iteration (`solve` checks that faer was not needed).
        let b: Vec<f64> = a[..(n - 1) * (n - 1)].to_vec();
        let ours = solve(&b, n - 1);
        assert!(spectra_distance(&ours, &faer_solve(&b, n - 1)) <= 1e-9 * frobenius(&b));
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
