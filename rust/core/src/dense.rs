//! Small dense kernels on reusable, column-major buffers.
//!
//! The per-eigenvalue work of eigenstructure assignment is a handful of QR factorisations of
//! matrices no larger than about 20 x 14. At that size the blocked, SIMD-dispatched kernels of
//! faer (and nalgebra's dynamic decompositions, which allocate on every call) spend more time on
//! set-up than on arithmetic, so the hot path uses these unblocked Householder and Jacobi
//! kernels instead. Every buffer is owned by a caller-held workspace and only grows, so a
//! design (or a Monte Carlo sample that redesigns) allocates nothing once its workspace is warm.

/// A column-major matrix whose storage is reused across calls.
#[derive(Clone, Debug, Default)]
pub struct Dense {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl Dense {
    /// Resize to `rows x cols` and fill with zeros, reusing the existing capacity.
    pub fn reset(&mut self, rows: usize, cols: usize) {
        self.rows = rows;
        self.cols = cols;
        self.data.clear();
        self.data.resize(rows * cols, 0.0);
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.data[i + j * self.rows]
    }

    #[inline]
    pub fn set(&mut self, i: usize, j: usize, value: f64) {
        self.data[i + j * self.rows] = value;
    }

    #[inline]
    pub fn col(&self, j: usize) -> &[f64] {
        &self.data[j * self.rows..(j + 1) * self.rows]
    }

    #[inline]
    pub fn col_mut(&mut self, j: usize) -> &mut [f64] {
        &mut self.data[j * self.rows..(j + 1) * self.rows]
    }

    /// Keep the first `cols` columns.
    pub fn truncate_cols(&mut self, cols: usize) {
        self.cols = self.cols.min(cols);
        self.data.truncate(self.rows * self.cols);
    }

    /// Swap columns `a < b`.
    fn swap_cols(&mut self, a: usize, b: usize) {
        debug_assert!(a < b);
        let rows = self.rows;
        let (head, tail) = self.data.split_at_mut(b * rows);
        head[a * rows..(a + 1) * rows].swap_with_slice(&mut tail[..rows]);
    }
}

#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[inline]
pub fn norm(a: &[f64]) -> f64 {
    let sum: f64 = a.iter().map(|v| v * v).sum();
    // Plain sum of squares unless it over- or underflowed; then rescale (rare, slower).
    if sum.is_finite() && sum > 1e-280 {
        return sum.sqrt();
    }
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return scale;
    }
    scale * a.iter().map(|v| (v / scale).powi(2)).sum::<f64>().sqrt()
}

/// `x -= tau (u^T x) u` for the Householder vector `u = [1; v]` (`x` one longer than `v`).
///
/// One function for the factorisation and for applying `Q`: the sums run in one order, so
/// both give the same bits. As arguments, `v` and `x` are known not to overlap; indexed in
/// the caller's buffer, they were not (its loops carried a run-time overlap test).
#[inline]
fn householder(v: &[f64], tau: f64, x: &mut [f64]) {
    let (top, below) = x.split_first_mut().expect("x is one longer than v");
    let below = &mut below[..v.len()];
    let mut s = *top;
    for (vi, xi) in v.iter().zip(below.iter()) {
        s += vi * xi;
    }
    s *= tau;
    *top -= s;
    for (vi, xi) in v.iter().zip(below.iter_mut()) {
        *xi -= s * vi;
    }
}

/// Householder QR with column pivoting, `A P = Q R`, computed in place.
///
/// After [`PivotedQr::factor`] the upper triangle of `a` holds `R`, the part below the diagonal
/// the Householder vectors (with implicit unit leading entry), `tau` their scalars and `perm`
/// the column permutation (`A[:, perm[k]]` is the k-th column of `A P`).
#[derive(Clone, Debug, Default)]
pub struct PivotedQr {
    pub a: Dense,
    tau: Vec<f64>,
    perm: Vec<usize>,
    col_norms: Vec<f64>,
    exact_norms: Vec<f64>,
    rank: usize,
}

impl PivotedQr {
    /// Factor the matrix currently stored in `self.a`; returns the numerical rank, the number
    /// of diagonal entries of `R` above `rtol * |R[0, 0]|`.
    pub fn factor(&mut self, rtol: f64) -> usize {
        self.factor_above(rtol, 0.0)
    }

    /// As [`PivotedQr::factor`], with diagonal entries up to `floor` counted as zero too:
    /// for a matrix that is part of a larger one, whose own largest entry may be rounding
    /// noise.
    pub fn factor_above(&mut self, rtol: f64, floor: f64) -> usize {
        let (m, n) = (self.a.rows, self.a.cols);
        let k = m.min(n);
        self.tau.clear();
        self.tau.resize(k, 0.0);
        self.perm.clear();
        self.perm.extend(0..n);
        self.col_norms.clear();
        self.col_norms.extend((0..n).map(|j| norm(self.a.col(j))));
        self.exact_norms.clear();
        self.exact_norms.extend_from_slice(&self.col_norms);
        let mut r00 = 0.0;
        self.rank = 0;
        for step in 0..k {
            // Pivot: the remaining column of largest trailing norm. Norms are downdated after
            // each reflection and recomputed when the downdate has lost accuracy (the test of
            // LAPACK's xLAQP2, against the norm at its last exact computation).
            if step > 0 {
                let trailing = self.a.data[step * m..n * m].chunks_exact(m);
                let norms = self.col_norms[step..n]
                    .iter_mut()
                    .zip(&mut self.exact_norms[step..n]);
                for (col, (nj, exact)) in trailing.zip(norms) {
                    if *nj == 0.0 {
                        continue;
                    }
                    let ratio = col[step - 1].abs() / *nj;
                    let rest = (1.0 - ratio * ratio).max(0.0);
                    let drift = rest * (*nj / *exact).powi(2);
                    if drift <= f64::EPSILON.sqrt() {
                        *nj = norm(&col[step..]);
                        *exact = *nj;
                    } else {
                        *nj *= rest.sqrt();
                    }
                }
            }
            // The last of equal norms, as `Iterator::max_by` picks.
            let mut p = step;
            let mut largest = self.col_norms[step];
            for (j, &nj) in self.col_norms.iter().enumerate().skip(step + 1) {
                if nj.total_cmp(&largest).is_ge() {
                    (p, largest) = (j, nj);
                }
            }
            if p != step {
                self.a.swap_cols(step, p);
                self.perm.swap(step, p);
                self.col_norms.swap(step, p);
                self.exact_norms.swap(step, p);
            }

            // The reflector needs the exact norm of the pivot column: the downdated one is
            // only good enough to choose the pivot (it can be off by ~sqrt(eps)).
            let alpha_norm = norm(&self.a.col(step)[step..]);
            if step == 0 {
                r00 = alpha_norm;
            }
            if alpha_norm <= (rtol * r00).max(floor) || alpha_norm == 0.0 {
                // The rest of the matrix is numerically zero.
                for j in step..n {
                    for i in step..m {
                        self.a.set(i, j, 0.0);
                    }
                }
                break;
            }
            self.rank += 1;
            let x0 = self.a.get(step, step);
            let beta = if x0 >= 0.0 { -alpha_norm } else { alpha_norm };
            let v0 = x0 - beta;
            let tau = (beta - x0) / beta;
            {
                let col = self.a.col_mut(step);
                for v in &mut col[step + 1..] {
                    *v /= v0;
                }
                col[step] = beta;
            }
            self.tau[step] = tau;
            let (head, tail) = self.a.data.split_at_mut((step + 1) * m);
            let v = &head[step * m + step + 1..];
            for col in tail.chunks_exact_mut(m) {
                householder(v, tau, &mut col[step..]);
            }
        }
        self.rank
    }

    /// The rank [`PivotedQr::factor`] would have returned with the tolerance `rtol`, for any
    /// `rtol` at least the one this factorisation used: the steps before the first diagonal
    /// entry at most `rtol * |R[0, 0]|` are the same computation.
    pub fn rank_at(&self, rtol: f64) -> usize {
        let r00 = if self.rank > 0 {
            self.a.get(0, 0).abs()
        } else {
            0.0
        };
        (0..self.rank)
            .find(|&k| self.a.get(k, k).abs() <= rtol * r00)
            .unwrap_or(self.rank)
    }

    /// The column of `A` that is column `k` of `A P`.
    pub fn pivot(&self, k: usize) -> usize {
        self.perm[k]
    }

    /// Apply `Q^T` to a vector of length `rows` in place.
    pub fn apply_qt(&self, x: &mut [f64]) {
        for step in 0..self.rank {
            self.reflect(step, x);
        }
    }

    /// Apply `Q` to a vector of length `rows` in place.
    pub fn apply_q(&self, x: &mut [f64]) {
        for step in (0..self.rank).rev() {
            self.reflect(step, x);
        }
    }

    /// Apply the Householder reflector of `step` to `x` (of length `rows`).
    #[inline]
    fn reflect(&self, step: usize, x: &mut [f64]) {
        householder(
            &self.a.col(step)[step + 1..],
            self.tau[step],
            &mut x[step..self.a.rows],
        );
    }

    /// The orthonormal complement of the column space: columns `rank..rows` of `Q`.
    pub fn null_complement(&self, out: &mut Dense) {
        let m = self.a.rows;
        out.reset(m, m - self.rank);
        for (c, j) in (self.rank..m).enumerate() {
            out.set(j, c, 1.0);
        }
        // Reflector by reflector over all columns: each column sees the operations of
        // `apply_q`, in its order.
        for step in (0..self.rank).rev() {
            for col in out.data.chunks_exact_mut(m) {
                self.reflect(step, col);
            }
        }
    }

    /// Solve the upper-triangular system `R[:r, :r] y = b[:r]` in place (`r = rank`).
    fn solve_r(&self, b: &mut [f64]) {
        for i in (0..self.rank).rev() {
            let mut s = b[i];
            for j in i + 1..self.rank {
                s -= self.a.get(i, j) * b[j];
            }
            b[i] = s / self.a.get(i, i);
        }
    }
}

/// Minimum-norm least squares `min ||A x - b||`, `min ||x||`, through a complete orthogonal
/// decomposition (pivoted QR, then a QR of the transposed leading rows when `A` is rank
/// deficient or wide). Exact for consistent systems, including square ones. Factor once with
/// [`LeastSquares::factor`], then [`LeastSquares::solve`] for as many right-hand sides as needed.
#[derive(Clone, Debug, Default)]
pub struct LeastSquares {
    pub qr: PivotedQr,
    second: PivotedQr,
    rhs: Vec<f64>,
    tmp: Vec<f64>,
}

impl LeastSquares {
    /// Factor the matrix placed in `self.qr.a`; returns its numerical rank.
    pub fn factor(&mut self, rtol: f64) -> usize {
        self.factor_above(rtol, 0.0)
    }

    /// As [`LeastSquares::factor`], with the rank of [`PivotedQr::factor_above`].
    pub fn factor_above(&mut self, rtol: f64, floor: f64) -> usize {
        let n = self.qr.a.cols;
        let r = self.qr.factor_above(rtol, floor);
        if r > 0 && r < n {
            // [R11 R12] has full row rank r; with [R11 R12]^T P2 = Z [L; 0] its minimum-norm
            // solution is y = Z [L^-T P2^T c; 0].
            self.second.a.reset(n, r);
            for i in 0..r {
                for j in i..n {
                    self.second.a.set(j, i, self.qr.a.get(i, j));
                }
            }
            self.second.factor(0.0);
        }
        r
    }

    /// Solve for the factored matrix and right-hand side `b` (length = rows), writing `x`
    /// (length = columns).
    pub fn solve(&mut self, b: &[f64], x: &mut [f64]) {
        let n = self.qr.a.cols;
        let r = self.qr.rank;
        debug_assert_eq!(b.len(), self.qr.a.rows);
        debug_assert_eq!(x.len(), n);
        x.iter_mut().for_each(|v| *v = 0.0);
        if r == 0 {
            return;
        }
        self.rhs.clear();
        self.rhs.extend_from_slice(b);
        self.qr.apply_qt(&mut self.rhs);
        self.tmp.clear();
        self.tmp.resize(n, 0.0);
        if r == n {
            self.qr.solve_r(&mut self.rhs);
            self.tmp.copy_from_slice(&self.rhs[..n]);
        } else {
            for k in 0..r {
                self.tmp[k] = self.rhs[self.second.perm[k]];
            }
            for i in 0..r {
                let mut s = self.tmp[i];
                for j in 0..i {
                    s -= self.second.a.get(j, i) * self.tmp[j];
                }
                self.tmp[i] = s / self.second.a.get(i, i);
            }
            self.second.apply_q(&mut self.tmp);
        }
        for k in 0..n {
            x[self.qr.perm[k]] = self.tmp[k];
        }
    }
}

/// Singular values (and optionally right singular vectors) by one-sided Jacobi rotations.
///
/// Accurate to high relative precision, which matters for the condition numbers reported to
/// users; the matrices here are at most about 20 x 20.
#[derive(Clone, Debug, Default)]
pub struct JacobiSvd {
    pub a: Dense,
    pub v: Dense,
    sigma: Vec<f64>,
    norm2: Vec<f64>,
}

impl JacobiSvd {
    /// The singular values of the last [`JacobiSvd::compute`], one per column.
    pub fn sigma(&self) -> &[f64] {
        &self.sigma
    }

    /// Orthogonalise the columns of `self.a` in place (`A V = U Sigma`); with `want_v`
    /// accumulate `V` in `self.v`. Returns the singular values, unsorted, one per column.
    pub fn compute(&mut self, want_v: bool) -> &[f64] {
        let (m, n) = (self.a.rows, self.a.cols);
        if want_v {
            self.v.reset(n, n);
            for j in 0..n {
                self.v.set(j, j, 1.0);
            }
        }
        // `chunks_exact_mut` takes no chunk size 0, and a matrix without rows needs no sweep.
        let sweeps = if m == 0 { 0 } else { 60 };
        for _sweep in 0..sweeps {
            // Squared column norms, exact at the start of a sweep and updated through each
            // rotation (as LAPACK's xGESVJ does): one dot product per pair instead of three.
            // An update that cancels most of a norm is recomputed.
            self.norm2.clear();
            self.norm2
                .extend((0..n).map(|j| dot(self.a.col(j), self.a.col(j))));
            let mut rotated = false;
            for p in 0..n {
                // Column p and the columns after it, split off once per p: slicing both columns
                // out of the buffer for every pair cost about a sixth of the sweep.
                let (head, tail) = self.a.data.split_at_mut((p + 1) * m);
                let cp = &mut head[p * m..];
                for (q, cq) in (p + 1..n).zip(tail.chunks_exact_mut(m)) {
                    let (alpha, beta) = (self.norm2[p], self.norm2[q]);
                    let gamma = dot(cp, cq);
                    if gamma == 0.0 || gamma.abs() <= 1e-15 * (alpha * beta).sqrt() {
                        continue;
                    }
                    rotated = true;
                    let zeta = (beta - alpha) / (2.0 * gamma);
                    let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                    let c = 1.0 / (1.0 + t * t).sqrt();
                    let s = c * t;
                    rotate(cp, cq, c, s);
                    let (new_p, new_q) = (alpha - t * gamma, beta + t * gamma);
                    self.norm2[p] = if new_p > 0.1 * alpha {
                        new_p
                    } else {
                        dot(cp, cp)
                    };
                    self.norm2[q] = if new_q > 0.1 * beta {
                        new_q
                    } else {
                        dot(cq, cq)
                    };
                    if want_v {
                        let (head, tail) = self.v.data.split_at_mut(q * n);
                        rotate(&mut head[p * n..(p + 1) * n], &mut tail[..n], c, s);
                    }
                }
            }
            if !rotated {
                break;
            }
        }
        self.sigma.clear();
        self.sigma.extend((0..n).map(|j| norm(self.a.col(j))));
        &self.sigma
    }

    /// 2-norm condition number `sigma_max / sigma_min` of the matrix in `self.a` (infinite if
    /// singular).
    pub fn condition_number(&mut self) -> f64 {
        let s = self.compute(false);
        let (lo, hi) = s.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
        if lo == 0.0 {
            f64::INFINITY
        } else {
            hi / lo
        }
    }
}

/// The plane rotation `[cp, cq] <- [c cp - s cq, s cp + c cq]` of two columns.
fn rotate(cp: &mut [f64], cq: &mut [f64], c: f64, s: f64) {
    for (xp, xq) in cp.iter_mut().zip(cq.iter_mut()) {
        let (ap, aq) = (*xp, *xq);
        *xp = c * ap - s * aq;
        *xq = s * ap + c * aq;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fill(d: &mut Dense, rows: usize, cols: usize, vals: &[f64]) {
        d.reset(rows, cols);
        for i in 0..rows {
            for j in 0..cols {
                d.set(i, j, vals[i * cols + j]);
            }
        }
    }

    #[test]
    fn least_squares_overdetermined_matches_normal_equations() {
        let mut ls = LeastSquares::default();
        fill(&mut ls.qr.a, 3, 2, &[1.0, 0.0, 1.0, 1.0, 1.0, 2.0]);
        let mut x = [0.0; 2];
        assert_eq!(ls.factor(1e-12), 2);
        ls.solve(&[6.0, 0.0, 0.0], &mut x);
        // Normal equations: [[3,3],[3,5]] x = [6,0] -> x = [5, -3]
        assert!(
            (x[0] - 5.0).abs() < 1e-12 && (x[1] + 3.0).abs() < 1e-12,
            "{x:?}"
        );
    }

    #[test]
    fn least_squares_underdetermined_is_minimum_norm() {
        let mut ls = LeastSquares::default();
        fill(&mut ls.qr.a, 1, 3, &[1.0, 2.0, 2.0]);
        let mut x = [0.0; 3];
        ls.factor(1e-12);
        ls.solve(&[9.0], &mut x);
        // x = a^T b / |a|^2 = [1, 2, 2]
        for (v, e) in x.iter().zip([1.0, 2.0, 2.0]) {
            assert!((v - e).abs() < 1e-12, "{x:?}");
        }
    }

    #[test]
    fn least_squares_rank_deficient_is_minimum_norm() {
        let mut ls = LeastSquares::default();
        // Two identical columns: minimum-norm splits the weight equally.
        fill(&mut ls.qr.a, 2, 2, &[1.0, 1.0, 1.0, 1.0]);
        let mut x = [0.0; 2];
        assert_eq!(ls.factor(1e-12), 1);
        ls.solve(&[2.0, 2.0], &mut x);
        assert!(
            (x[0] - 1.0).abs() < 1e-12 && (x[1] - 1.0).abs() < 1e-12,
            "{x:?}"
        );
    }

    #[test]
    fn a_looser_rank_of_a_factorisation_gives_the_looser_factorisation_s_basis() {
        // Rank 2 plus a third direction of relative size `delta` between the tolerances, where
        // the two factorisations differ (and, as controls, above and below both).
        // `rank_at(1e-10)` of the 1e-12 factorisation must be the rank of a 1e-10
        // factorisation, and Q applied to vectors in its leading columns' span (what a free
        // column uses) the same to the bit.
        let mut state = 7u64;
        let mut rand = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            2.0 * ((state >> 11) as f64 / (1u64 << 53) as f64) - 1.0
        };
        let (m, n) = (6, 4);
        for (delta, ranks) in [(1e-7, (3, 3)), (3e-11, (3, 2)), (1e-14, (2, 2))] {
            for _ in 0..20 {
                // Orthonormal u, v, w (Gram-Schmidt), mixed by random coefficients.
                let mut basis: Vec<Vec<f64>> = Vec::new();
                for _ in 0..3 {
                    let mut x: Vec<f64> = (0..m).map(|_| rand()).collect();
                    for q in &basis {
                        let c = dot(q, &x);
                        x.iter_mut().zip(q).for_each(|(xi, qi)| *xi -= c * qi);
                    }
                    let s = norm(&x);
                    basis.push(x.iter().map(|xi| xi / s).collect());
                }
                let mut tight = PivotedQr::default();
                tight.a.reset(m, n);
                for j in 0..n {
                    let c = [rand(), rand(), delta * rand()];
                    for i in 0..m {
                        let x = (0..3).map(|k| c[k] * basis[k][i]).sum();
                        tight.a.set(i, j, x);
                    }
                }
                let mut loose = tight.clone();
                tight.factor(1e-12);
                let rank = loose.factor(1e-10);
                assert_eq!((tight.rank, rank), ranks, "delta = {delta}");
                assert_eq!(tight.rank_at(1e-10), rank, "delta = {delta}");
                let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                for c in 0..rank {
                    let (mut a, mut b) = (vec![0.0; m], vec![0.0; m]);
                    a[c] = 1.0;
                    b[c] = 1.0;
                    tight.apply_q(&mut a);
                    loose.apply_q(&mut b);
                    assert_eq!(bits(&a), bits(&b), "delta = {delta}, column {c}");
                }
                // And a combination of them (the free column's chosen vector).
                let mut a: Vec<f64> = (0..m)
                    .map(|i| if i < rank { rand() } else { 0.0 })
                    .collect();
                let mut b = a.clone();
                tight.apply_q(&mut a);
                loose.apply_q(&mut b);
                assert_eq!(bits(&a), bits(&b), "delta = {delta}, a combination");
            }
        }
    }

    #[test]
    fn null_complement_is_orthonormal_and_annihilated() {
        // Null space of S = [1 1 0; 0 1 1] via QR of S^T.
        let mut qr = PivotedQr::default();
        fill(&mut qr.a, 3, 2, &[1.0, 0.0, 1.0, 1.0, 0.0, 1.0]);
        assert_eq!(qr.factor(1e-12), 2);
        let mut n = Dense::default();
        qr.null_complement(&mut n);
        assert_eq!(n.cols(), 1);
        let v = n.col(0);
        assert!((norm(v) - 1.0).abs() < 1e-14);
        assert!((v[0] + v[1]).abs() < 1e-14 && (v[1] + v[2]).abs() < 1e-14);
    }

    #[test]
    fn qr_of_nearly_dependent_columns_stays_orthogonal() {
        // Columns equal to 1e-4 relative: the downdated norms lose ~8 digits here.
        let mut ls = LeastSquares::default();
        fill(
            &mut ls.qr.a,
            3,
            3,
            &[1.0, 1.0, 1.0, 1.0, 1.0, 1.0 + 2e-4, 1.0, 1.0 + 1e-4, 1.0],
        );
        assert_eq!(ls.factor(0.0), 3);
        let b = [3.0, 3.0 + 2e-4, 3.0 + 1e-4];
        let mut x = [0.0; 3];
        ls.solve(&b, &mut x);
        for v in x {
            assert!((v - 1.0).abs() < 1e-10, "{x:?}");
        }
    }

    #[test]
    fn norm_survives_overflow_and_underflow() {
        assert!((norm(&[3e200, 4e200]) / 5e200 - 1.0).abs() < 1e-15);
        assert!((norm(&[3e-200, 4e-200]) - 5e-200).abs() < 1e-214);
        assert_eq!(norm(&[0.0, 0.0]), 0.0);
        assert_eq!(norm(&[3.0, 4.0]), 5.0);
    }

    #[test]
    fn jacobi_condition_number_of_diagonal() {
        let mut svd = JacobiSvd::default();
        fill(&mut svd.a, 2, 2, &[3.0, 0.0, 0.0, 0.5]);
        assert!((svd.condition_number() - 6.0).abs() < 1e-12);
        // A rotation does not change it.
        let (c, s) = (0.6, 0.8);
        fill(&mut svd.a, 2, 2, &[3.0 * c, -0.5 * s, 3.0 * s, 0.5 * c]);
        assert!((svd.condition_number() - 6.0).abs() < 1e-12);
    }
}
