//! Eigenstructure assignment by state feedback `u = -K x` (closed loop `A - B K`).
//!
//! For each requested eigenvalue `lambda` the achievable eigenvectors `v` (with `w = K v`)
//! are the solutions of `[(lambda I - A) | B] [v; w] = 0`. The *constrained least-squares*
//! (CLS) method takes an orthonormal basis of that null space; the *projection* method of
//! Andry, Shapiro & Chung (1983) parametrises it as `v = (lambda I - A)^-1 B z`, `w = -z`.
//! In either basis the specified entries of the desired eigenvector are fitted by weighted
//! least squares (minimum norm when the fit leaves freedom), and finally `K` solves
//! `K V = W` (real/imaginary parts for a complex pair, so `K` is real by construction).
//!
//! All arithmetic is real: a complex eigenvalue `a + bi` is handled through the real form of
//! its complex null-space problem, with coordinates ordered `[Re v, Re w, Im v, Im w]`.

use crate::dense::{norm, Dense, JacobiSvd, LeastSquares, PivotedQr};
use crate::error::{CoreError, ErrorKind};
use crate::spectrum::{match_to, Complex, Eigensolver};

/// Relative tolerance of the rank decisions (null spaces, PBH tests, singular `lambda I - A`).
const RANK_RTOL: f64 = 1e-10;
/// A fitted entry further than this (relative to the size of the specification) from its
/// target is reported as not met.
const RESIDUAL_RTOL: f64 = 1e-8;
/// Condition number of the unit-column eigenvector matrix above which a warning is issued.
pub const ILL_CONDITIONED: f64 = 1e6;
/// Condition number above which the eigenvector matrix is treated as singular.
const SINGULAR: f64 = 1e13;

/// How the achievable subspace is parametrised.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Orthonormal null-space basis of `[(lambda I - A) | B]`; works when `lambda` is an
    /// open-loop eigenvalue.
    Cls,
    /// `(lambda I - A)^-1 B` (Andry et al. 1983); fails where `lambda I - A` is singular.
    Projection,
}

/// One eigenstructure-assignment request. Matrices are column-major.
#[derive(Clone, Copy, Debug)]
pub struct Problem<'a> {
    pub n: usize,
    pub m: usize,
    /// `n x n`
    pub a: &'a [f64],
    /// `n x m`
    pub b: &'a [f64],
    /// `n` requested eigenvalues; complex ones in conjugate pairs, in any order.
    pub eigenvalues: &'a [Complex],
    /// `n x n` desired eigenvectors (column `j` for eigenvalue `j`); a NaN real or imaginary
    /// part leaves that part free, and an entry `NaN + 0i` is entirely free.
    pub desired: Option<&'a [Complex]>,
    /// `n x n` non-negative weights of the desired entries in the fit.
    pub weights: Option<&'a [f64]>,
    pub method: Method,
    /// Names of the states, used in messages (may be empty).
    pub state_names: &'a [String],
}

/// Category of a design warning.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WarningKind {
    /// The specified entries of a column could not all be met.
    NotMet,
    /// More entries specified than the achievable subspace has dimensions.
    OverSpecified,
    /// Specified entries tied by a row no input drives, in a way they violate.
    TiedByRow,
    /// The eigenvector matrix is ill-conditioned.
    IllConditioned,
}

#[derive(Clone, Debug, PartialEq)]
pub struct DesignWarning {
    pub kind: WarningKind,
    pub column: Option<usize>,
    pub message: String,
}

/// The result of a successful assignment. Matrices are column-major.
#[derive(Clone, Debug, Default)]
pub struct Design {
    /// `m x n` gain, `u = -K x`.
    pub k: Vec<f64>,
    /// Eigenvalues of `A - B K`, matched to the requested order.
    pub eigenvalues: Vec<Complex>,
    /// `n x n` achieved eigenvectors, as fitted (not normalised) for specified columns, unit
    /// norm for free ones.
    pub eigenvectors: Vec<Complex>,
    /// Per column, the 2-norm of achieved minus specified entries (0 for free columns).
    pub residuals: Vec<f64>,
    /// 2-norm condition number of the eigenvector matrix with unit columns.
    pub condition_number: f64,
    /// Per eigenvalue, `||y_i|| ||x_i|| / |y_i^H x_i|` (1 is perfectly conditioned).
    pub eigenvalue_condition_numbers: Vec<f64>,
    pub warnings: Vec<DesignWarning>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Real,
    /// Positive imaginary part; governs the pair, the partner column holds the imaginary part.
    Upper {
        partner: usize,
    },
    Lower {
        partner: usize,
    },
}

/// One specified real scalar of a desired eigenvector, in subspace coordinates.
#[derive(Clone, Copy, Debug)]
struct Spec {
    coord: usize,
    target: f64,
    weight: f64,
}

/// Reusable buffers for designs of any size; warm buffers make a design allocation-free in
/// its per-eigenvalue path.
#[derive(Default)]
pub struct Designer {
    ls: LeastSquares,
    qr: PivotedQr,
    proj: PivotedQr,
    svd: JacobiSvd,
    basis: Vec<Dense>,
    specs: Vec<Vec<Spec>>,
    roles: Vec<Role>,
    x: Vec<Vec<f64>>,
    coef: Vec<f64>,
    rhs: Vec<f64>,
    work: Vec<f64>,
    v_real: Dense,
    w_real: Dense,
    eig: Option<Eigensolver>,
    eig_in: Vec<f64>,
    eig_out: Vec<Complex>,
}

fn err(message: String) -> CoreError {
    CoreError::design(message)
}

struct Names<'a>(&'a [String]);

impl Names<'_> {
    fn get(&self, i: usize) -> String {
        self.0.get(i).cloned().unwrap_or_else(|| format!("x{i}"))
    }
}

impl Designer {
    pub fn new() -> Self {
        Self::default()
    }

    /// Assign the eigenstructure; see the module documentation for the method.
    pub fn design(&mut self, p: &Problem) -> Result<Design, CoreError> {
        let mut out = Design::default();
        self.design_into(p, &mut out)?;
        Ok(out)
    }

    /// As [`Designer::design`], reusing the vectors of `out`.
    pub fn design_into(&mut self, p: &Problem, out: &mut Design) -> Result<(), CoreError> {
        validate(p)?;
        let n = p.n;
        let names = Names(p.state_names);
        self.pair_eigenvalues(p)?;
        let rank_b = self.rank_of_b(p);
        self.check_multiplicity(p, rank_b)?;
        self.check_controllability(p)?;

        out.warnings.clear();
        out.residuals.clear();
        out.residuals.resize(n, 0.0);
        self.basis.resize_with(n, Dense::default);
        self.specs.resize_with(n, Vec::new);
        self.x.resize_with(n, Vec::new);

        // Subspaces and specifications of the governing columns.
        for j in 0..n {
            self.specs[j].clear();
            if matches!(self.roles[j], Role::Lower { .. }) {
                continue;
            }
            self.subspace(p, j)?;
            self.collect_specs(p, j, &names)?;
        }
        // Specified columns first, then free columns, each as independent as possible of the
        // ones already chosen.
        for j in 0..n {
            if !matches!(self.roles[j], Role::Lower { .. }) && !self.specs[j].is_empty() {
                out.residuals[j] = self.fit_specified(p, j, &names, &mut out.warnings)?;
            }
        }
        let mut chosen: Vec<usize> = (0..n)
            .filter(|&j| !matches!(self.roles[j], Role::Lower { .. }) && !self.specs[j].is_empty())
            .collect();
        for j in 0..n {
            if !matches!(self.roles[j], Role::Lower { .. }) && self.specs[j].is_empty() {
                self.fit_free(p, j, &chosen);
                chosen.push(j);
            }
        }
        for (j, &role) in self.roles.iter().enumerate() {
            if let Role::Lower { partner } = role {
                out.residuals[j] = out.residuals[partner];
            }
        }

        self.assemble(p);
        self.diagnose_and_solve(p, out)?;
        self.achieved_eigenvalues(p, out)?;
        self.write_eigenvectors(p, out);
        if out.condition_number > ILL_CONDITIONED {
            out.warnings.push(DesignWarning {
                kind: WarningKind::IllConditioned,
                column: None,
                message: format!(
                    "the eigenvector matrix is ill-conditioned (condition number {:.3e} > {:.0e}): \
                     the gain is sensitive to model error and the eigenvalues to perturbation; \
                     relax the eigenvector specification or move eigenvalues apart",
                    out.condition_number, ILL_CONDITIONED
                ),
            });
        }
        Ok(())
    }

    fn pair_eigenvalues(&mut self, p: &Problem) -> Result<(), CoreError> {
        let n = p.n;
        self.roles.clear();
        self.roles.resize(n, Role::Real);
        let mut taken = vec![false; n];
        for j in 0..n {
            let lam = p.eigenvalues[j];
            if lam.im == 0.0 || taken[j] {
                continue;
            }
            if lam.im < 0.0 {
                continue;
            }
            let tol = 1e-10 * lam.abs().max(1.0);
            let partner = (0..n).find(|&k| {
                !taken[k]
                    && k != j
                    && p.eigenvalues[k].im < 0.0
                    && p.eigenvalues[k].dist(lam.conj()) <= tol
            });
            match partner {
                Some(k) => {
                    taken[j] = true;
                    taken[k] = true;
                    self.roles[j] = Role::Upper { partner: k };
                    self.roles[k] = Role::Lower { partner: j };
                }
                None => {
                    return Err(err(format!(
                        "eigenvalue {j} ({lam}) has no complex-conjugate partner: a real gain \
                         needs complex eigenvalues in conjugate pairs; add {} to the list",
                        lam.conj()
                    )))
                }
            }
        }
        for j in 0..n {
            if p.eigenvalues[j].im < 0.0 && !taken[j] {
                return Err(err(format!(
                    "eigenvalue {j} ({}) has no complex-conjugate partner: a real gain needs \
                     complex eigenvalues in conjugate pairs; add {} to the list",
                    p.eigenvalues[j],
                    p.eigenvalues[j].conj()
                )));
            }
        }
        Ok(())
    }

    fn rank_of_b(&mut self, p: &Problem) -> usize {
        self.qr.a.reset(p.n, p.m);
        for j in 0..p.m {
            self.qr
                .a
                .col_mut(j)
                .copy_from_slice(&p.b[j * p.n..(j + 1) * p.n]);
        }
        self.qr.factor(RANK_RTOL)
    }

    fn check_multiplicity(&self, p: &Problem, rank_b: usize) -> Result<(), CoreError> {
        for j in 0..p.n {
            if matches!(self.roles[j], Role::Lower { .. }) {
                continue;
            }
            let lam = p.eigenvalues[j];
            let count = (0..p.n).filter(|&k| p.eigenvalues[k] == lam).count();
            if count > rank_b {
                return Err(err(format!(
                    "eigenvalue {lam} is requested {count} times but rank(B) = {rank_b}: state \
                     feedback can give an eigenvalue at most rank(B) independent eigenvectors; \
                     request it at most {rank_b} times or spread the copies apart"
                )));
            }
        }
        Ok(())
    }

    /// PBH test at every open-loop eigenvalue: an uncontrollable mode stays an eigenvalue of
    /// `A - B K` for every `K`, so it must be among the requested ones.
    fn check_controllability(&mut self, p: &Problem) -> Result<(), CoreError> {
        let n = p.n;
        let solver = match &mut self.eig {
            Some(s) if s.dim() == n => s,
            slot => slot.insert(Eigensolver::new(n)),
        };
        self.eig_out.clear();
        self.eig_out.resize(n, Complex::default());
        solver.eigenvalues(p.a, &mut self.eig_out, ErrorKind::Design)?;
        let a_norm = p.a.iter().fold(0.0f64, |s, v| s.max(v.abs())).max(1.0);
        let tol = 1e-8 * a_norm;
        let modes: Vec<Complex> = self
            .eig_out
            .iter()
            .copied()
            .filter(|e| e.im >= 0.0)
            .collect();
        let mut seen: Vec<Complex> = Vec::new();
        for mu in modes {
            if seen.iter().any(|s| s.dist(mu) <= tol) {
                continue;
            }
            seen.push(mu);
            let rank = self.pbh_rank(p, mu);
            let full = if mu.im == 0.0 { n } else { 2 * n };
            if rank >= full {
                continue;
            }
            let deficiency = if mu.im == 0.0 {
                n - rank
            } else {
                (2 * n - rank) / 2
            };
            let requested = p.eigenvalues.iter().filter(|l| l.dist(mu) <= tol).count();
            if requested < deficiency {
                return Err(err(format!(
                    "the open-loop mode {mu} of (A, B) is uncontrollable (PBH: rank of \
                     [{mu}*I - A, B] is {} < n = {n}); no state feedback moves it, so it must be \
                     among the requested eigenvalues ({deficiency} time(s)); request it, or change \
                     B so that it reaches this mode",
                    if mu.im == 0.0 { rank } else { rank / 2 }
                )));
            }
        }
        Ok(())
    }

    /// Rank of `[mu I - A | B]` (twice the complex rank for complex `mu`, via the real form).
    fn pbh_rank(&mut self, p: &Problem, mu: Complex) -> usize {
        self.fill_pencil_transpose(p, mu);
        self.qr.factor(RANK_RTOL)
    }

    /// Place `S^T` in `self.qr.a`, where `S = [(mu I - A) | B]` (real form for complex `mu`).
    fn fill_pencil_transpose(&mut self, p: &Problem, mu: Complex) {
        let (n, m) = (p.n, p.m);
        let complex = mu.im != 0.0;
        let (rows, cols) = if complex {
            (2 * (n + m), 2 * n)
        } else {
            (n + m, n)
        };
        let s = &mut self.qr.a;
        s.reset(rows, cols);
        // S[i, j] for the real block Sr = [(a I - A) | B].
        let sr = |i: usize, j: usize| -> f64 {
            if j < n {
                (if i == j { mu.re } else { 0.0 }) - p.a[i + j * n]
            } else {
                p.b[i + (j - n) * n]
            }
        };
        let nm = n + m;
        for i in 0..n {
            for j in 0..nm {
                let v = sr(i, j);
                // S^T[j, i] = S[i, j]
                s.set(j, i, v);
                if complex {
                    // Real form [[Sr, -Si], [Si, Sr]] with Si = [b I | 0].
                    s.set(nm + j, n + i, v);
                    if j < n && i == j {
                        s.set(nm + j, i, -mu.im);
                        s.set(j, n + i, mu.im);
                    }
                }
            }
        }
    }

    /// Basis of the achievable `[v; w]` for governing column `j`, in `self.basis[j]`.
    fn subspace(&mut self, p: &Problem, j: usize) -> Result<(), CoreError> {
        let (n, m) = (p.n, p.m);
        let lam = p.eigenvalues[j];
        match p.method {
            Method::Cls => {
                self.fill_pencil_transpose(p, lam);
                self.qr.factor(RANK_RTOL);
                self.qr.null_complement(&mut self.basis[j]);
            }
            Method::Projection => {
                let complex = lam.im != 0.0;
                let dim = if complex { 2 * n } else { n };
                // M = lambda I - A (real form [[aI - A, -bI], [bI, aI - A]]).
                let q = &mut self.ls.qr.a;
                q.reset(dim, dim);
                for i in 0..n {
                    for c in 0..n {
                        let v = (if i == c { lam.re } else { 0.0 }) - p.a[i + c * n];
                        q.set(i, c, v);
                        if complex {
                            q.set(n + i, n + c, v);
                        }
                    }
                    if complex {
                        q.set(i, n + i, -lam.im);
                        q.set(n + i, i, lam.im);
                    }
                }
                if self.ls.factor(RANK_RTOL) < dim {
                    return Err(err(format!(
                        "eigenvalue {j} ({lam}) is an eigenvalue of A, so lambda*I - A is singular \
                         and the projection method's (lambda*I - A)^-1 B does not exist; use \
                         method='cls', which handles it"
                    )));
                }
                // L = M^-1 [B; 0]; basis [[Lr, -Li], [-I, 0], [Li, Lr], [0, -I]].
                let (rows, cols) = if complex {
                    (2 * (n + m), 2 * m)
                } else {
                    (n + m, m)
                };
                let basis = &mut self.basis[j];
                basis.reset(rows, cols);
                self.rhs.clear();
                self.rhs.resize(dim, 0.0);
                self.work.clear();
                self.work.resize(dim, 0.0);
                for c in 0..m {
                    self.rhs.iter_mut().for_each(|v| *v = 0.0);
                    self.rhs[..n].copy_from_slice(&p.b[c * n..(c + 1) * n]);
                    self.ls.solve(&self.rhs, &mut self.work);
                    for i in 0..n {
                        basis.set(i, c, self.work[i]);
                        if complex {
                            let (lr, li) = (self.work[i], self.work[n + i]);
                            basis.set(i, m + c, -li);
                            basis.set(n + m + i, c, li);
                            basis.set(n + m + i, m + c, lr);
                        }
                    }
                    basis.set(n + c, c, -1.0);
                    if complex {
                        basis.set(2 * n + m + c, m + c, -1.0);
                    }
                }
            }
        }
        Ok(())
    }

    fn collect_specs(&mut self, p: &Problem, j: usize, names: &Names) -> Result<(), CoreError> {
        let Some(desired) = p.desired else {
            return Ok(());
        };
        let n = p.n;
        let lam = p.eigenvalues[j];
        let complex = lam.im != 0.0;
        let col = |k: usize| &desired[k * n..(k + 1) * n];
        if let Role::Upper { partner } = self.roles[j] {
            // The lower member's column must be free or the conjugate of the upper one's.
            for (i, (&u, &l)) in col(j).iter().zip(col(partner)).enumerate() {
                let free = l.re.is_nan() && (l.im.is_nan() || l.im == 0.0);
                let conj = (l.re == u.re || (l.re.is_nan() && u.re.is_nan()))
                    && (l.im == -u.im || (l.im.is_nan() && u.im.is_nan()));
                if !free && !conj {
                    return Err(err(format!(
                        "desired column {partner} (eigenvalue {}) specifies entry '{}' = {}, \
                         which is not the conjugate of column {j}'s ({}); the column of the \
                         member with positive imaginary part governs the pair: leave column \
                         {partner} free (NaN) or make it the conjugate",
                        p.eigenvalues[partner],
                        names.get(i),
                        fmt_c(l),
                        fmt_c(u)
                    )));
                }
            }
        }
        let specs = &mut self.specs[j];
        let m = p.m;
        for (i, &d) in col(j).iter().enumerate() {
            let weight = p.weights.map_or(1.0, |w| w[i + j * n]);
            let re_free = d.re.is_nan();
            let im_free = d.im.is_nan() || (re_free && d.im == 0.0);
            if !complex {
                if !im_free && d.im != 0.0 {
                    return Err(err(format!(
                        "eigenvalue {j} ({lam}) is real, so its eigenvector is real, but desired \
                         entry '{}' has imaginary part {}; give a real value or NaN",
                        names.get(i),
                        d.im
                    )));
                }
                if !re_free {
                    specs.push(Spec {
                        coord: i,
                        target: d.re,
                        weight,
                    });
                }
            } else {
                if !re_free {
                    specs.push(Spec {
                        coord: i,
                        target: d.re,
                        weight,
                    });
                }
                if !im_free {
                    specs.push(Spec {
                        coord: n + m + i,
                        target: d.im,
                        weight,
                    });
                }
            }
        }
        specs.retain(|s| s.weight > 0.0);
        if !specs.is_empty() && specs.iter().all(|s| s.target == 0.0) {
            return Err(err(format!(
                "desired column {j} (eigenvalue {lam}) specifies only zeros: the closest \
                 achievable eigenvector is the zero vector, which is not an eigenvector; specify \
                 at least one nonzero entry (e.g. a 1 to fix the scale) or leave the column free"
            )));
        }
        Ok(())
    }

    /// Rows of the subspace basis that hold `v` (all of them but the `w` rows).
    fn v_rows(p: &Problem, complex: bool) -> impl Iterator<Item = usize> {
        let (n, m) = (p.n, p.m);
        (0..n).chain(if complex { n + m..2 * n + m } else { 0..0 })
    }

    fn fit_specified(
        &mut self,
        p: &Problem,
        j: usize,
        names: &Names,
        warnings: &mut Vec<DesignWarning>,
    ) -> Result<f64, CoreError> {
        let lam = p.eigenvalues[j];
        let complex = lam.im != 0.0;
        let basis = &self.basis[j];
        let d = basis.cols();
        let specs = &self.specs[j];
        let k = specs.len();
        self.ls.qr.a.reset(k, d);
        self.rhs.clear();
        for (r, s) in specs.iter().enumerate() {
            for c in 0..d {
                self.ls.qr.a.set(r, c, s.weight * basis.get(s.coord, c));
            }
            self.rhs.push(s.weight * s.target);
        }
        self.ls.factor(1e-12);
        self.coef.clear();
        self.coef.resize(d, 0.0);
        self.ls.solve(&self.rhs, &mut self.coef);
        let x = &mut self.x[j];
        x.clear();
        x.resize(basis.rows(), 0.0);
        for c in 0..d {
            let col = basis.col(c);
            for (xi, bi) in x.iter_mut().zip(col) {
                *xi += bi * self.coef[c];
            }
        }
        let residual = specs
            .iter()
            .map(|s| (x[s.coord] - s.target).powi(2))
            .sum::<f64>()
            .sqrt();
        let target_norm = specs
            .iter()
            .map(|s| s.target * s.target)
            .sum::<f64>()
            .sqrt();
        let v_norm = Self::v_rows(p, complex)
            .map(|i| x[i] * x[i])
            .sum::<f64>()
            .sqrt();
        if v_norm <= 1e-10 * target_norm {
            return Err(err(format!(
                "desired column {j} (eigenvalue {lam}): the closest achievable eigenvector is the \
                 zero vector (none of the specified nonzero entries can be reached in the \
                 achievable subspace); change the specification or leave the column free"
            )));
        }

        // Structural diagnostics.
        let v_dim = {
            self.proj.a.reset(Self::v_rows(p, complex).count(), d);
            for (r, i) in Self::v_rows(p, complex).enumerate() {
                for c in 0..d {
                    self.proj.a.set(r, c, basis.get(i, c));
                }
            }
            self.proj.factor(RANK_RTOL)
        };
        if k > v_dim {
            warnings.push(DesignWarning {
                kind: WarningKind::OverSpecified,
                column: Some(j),
                message: format!(
                    "column {j} (eigenvalue {lam}) specifies {k} {}entries but its achievable \
                     subspace has dimension {v_dim} (the number of independent inputs), so at most \
                     {v_dim} can be met exactly",
                    if complex { "real/imaginary " } else { "" }
                ),
            });
        }
        if residual > RESIDUAL_RTOL * target_norm.max(1.0) {
            warnings.push(DesignWarning {
                kind: WarningKind::NotMet,
                column: Some(j),
                message: format!(
                    "column {j} (eigenvalue {lam}): the specified entries cannot all be met; the \
                     achieved eigenvector is the least-squares closest, residual {residual:.4e}"
                ),
            });
        }
        if !complex {
            self.tied_rows(p, j, names, warnings);
        }
        Ok(residual)
    }

    /// Warn when the specified entries of real column `j` violate a row no input drives:
    /// for such a row `i`, every eigenvector satisfies `lambda v_i = A[i, :] v`.
    fn tied_rows(&self, p: &Problem, j: usize, names: &Names, warnings: &mut Vec<DesignWarning>) {
        let (n, m) = (p.n, p.m);
        let lam = p.eigenvalues[j].re;
        let specs = &self.specs[j];
        let target = |l: usize| specs.iter().find(|s| s.coord == l).map(|s| s.target);
        for i in 0..n {
            if (0..m).any(|c| p.b[i + c * n] != 0.0) {
                continue;
            }
            let coef = |l: usize| (if l == i { lam } else { 0.0 }) - p.a[i + l * n];
            let (mut violation, mut scale, mut tied) = (0.0, 0.0f64, false);
            let mut all_specified = true;
            for l in (0..n).filter(|&l| coef(l) != 0.0) {
                tied = true;
                match target(l) {
                    Some(t) => {
                        violation += coef(l) * t;
                        scale = scale.max((coef(l) * t).abs());
                    }
                    None => all_specified = false,
                }
            }
            if !tied || !all_specified || violation.abs() <= 1e-9 * scale.max(1.0) {
                continue;
            }
            let entries: Vec<String> = (0..n)
                .filter(|&l| coef(l) != 0.0)
                .map(|l| format!("{}={}", names.get(l), target(l).unwrap_or(0.0)))
                .collect();
            let relation: Vec<String> = (0..n)
                .filter(|&l| p.a[i + l * n] != 0.0)
                .map(|l| format!("{:+}*{}", p.a[i + l * n], names.get(l)))
                .collect();
            warnings.push(DesignWarning {
                kind: WarningKind::TiedByRow,
                column: Some(j),
                message: format!(
                    "column {j} (eigenvalue {lam}): the specified entries {} are tied by the \
                     '{}' row, which no input drives ({lam}*{} = {} for every achievable \
                     eigenvector), so they cannot all hold",
                    entries.join(", "),
                    names.get(i),
                    names.get(i),
                    if relation.is_empty() {
                        "0".to_string()
                    } else {
                        relation.join(" ")
                    }
                ),
            });
        }
    }

    /// A free column: the unit vector of its achievable subspace farthest from the span of the
    /// columns already chosen (a well-defined choice that keeps `V` well conditioned and gives
    /// repeated eigenvalues independent vectors).
    fn fit_free(&mut self, p: &Problem, j: usize, chosen: &[usize]) {
        let (n, m) = (p.n, p.m);
        let complex = p.eigenvalues[j].im != 0.0;
        // Orthonormal basis of the chosen vectors' real span (Re and Im parts of pairs).
        let n_chosen: usize = chosen
            .iter()
            .map(|&c| if self.roles[c] == Role::Real { 1 } else { 2 })
            .sum();
        self.qr.a.reset(n, n_chosen);
        let mut col = 0;
        for &c in chosen {
            let x = &self.x[c];
            self.qr.a.col_mut(col).copy_from_slice(&x[..n]);
            col += 1;
            if self.roles[c] != Role::Real {
                self.qr.a.col_mut(col).copy_from_slice(&x[n + m..2 * n + m]);
                col += 1;
            }
        }
        let rc = if n_chosen > 0 {
            self.qr.factor(RANK_RTOL)
        } else {
            0
        };

        // Orthonormal basis of the achievable v's.
        let basis = &self.basis[j];
        let d = basis.cols();
        let v_len = if complex { 2 * n } else { n };
        self.proj.a.reset(v_len, d);
        for (r, i) in Self::v_rows(p, complex).enumerate() {
            for c in 0..d {
                self.proj.a.set(r, c, basis.get(i, c));
            }
        }
        let rv = self.proj.factor(RANK_RTOL);
        // M = (I - P_chosen) Q_v, projecting the real and imaginary halves separately.
        self.svd.a.reset(v_len, rv);
        self.work.clear();
        self.work.resize(v_len, 0.0);
        for c in 0..rv {
            self.work.iter_mut().for_each(|v| *v = 0.0);
            self.work[c] = 1.0;
            self.proj.apply_q(&mut self.work);
            for half in 0..(v_len / n.max(1)) {
                let seg = &mut self.work[half * n..(half + 1) * n];
                if rc > 0 {
                    self.qr.apply_qt(seg);
                    seg[..rc].iter_mut().for_each(|v| *v = 0.0);
                    self.qr.apply_q(seg);
                }
            }
            self.svd.a.col_mut(c).copy_from_slice(&self.work);
        }
        let sigma = self.svd.compute(true);
        let best = (0..rv)
            .max_by(|&a, &b| sigma[a].total_cmp(&sigma[b]))
            .unwrap_or(0);
        // v = Q_v y with y the top right singular vector.
        self.work.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..rv {
            self.work[c] = self.svd.v.get(c, best);
        }
        self.proj.apply_q(&mut self.work);
        normalise_phase(&mut self.work, n, complex);

        // Coefficients reproducing v exactly, then the full [v; w].
        self.ls.qr.a.reset(v_len, d);
        for (r, i) in Self::v_rows(p, complex).enumerate() {
            for c in 0..d {
                self.ls.qr.a.set(r, c, basis.get(i, c));
            }
        }
        self.ls.factor(1e-12);
        self.coef.clear();
        self.coef.resize(d, 0.0);
        self.ls.solve(&self.work, &mut self.coef);
        let x = &mut self.x[j];
        x.clear();
        x.resize(basis.rows(), 0.0);
        for c in 0..d {
            for (xi, bi) in x.iter_mut().zip(basis.col(c)) {
                *xi += bi * self.coef[c];
            }
        }
    }

    /// Real `V` (n x n) and `W` (m x n) with pairs split into real and imaginary parts.
    fn assemble(&mut self, p: &Problem) {
        let (n, m) = (p.n, p.m);
        self.v_real.reset(n, n);
        self.w_real.reset(m, n);
        for j in 0..n {
            let (src, imag) = match self.roles[j] {
                Role::Real => (j, false),
                Role::Upper { .. } => (j, false),
                Role::Lower { partner } => (partner, true),
            };
            let x = &self.x[src];
            let off = if imag { n + m } else { 0 };
            self.v_real.col_mut(j).copy_from_slice(&x[off..off + n]);
            self.w_real
                .col_mut(j)
                .copy_from_slice(&x[off + n..off + n + m]);
        }
    }

    /// Condition numbers, singularity check and `K` from `V^T K^T = W^T`.
    fn diagnose_and_solve(&mut self, p: &Problem, out: &mut Design) -> Result<(), CoreError> {
        let (n, m) = (p.n, p.m);
        // Unit complex columns: a real column v/|v|; a pair (Re v, Im v)/|v|. The complex
        // matrix equals this real one times a unitary after scaling pair columns by sqrt(2).
        let mut scale = vec![0.0; n];
        for j in 0..n {
            scale[j] = match self.roles[j] {
                Role::Real => norm(self.v_real.col(j)),
                Role::Upper { partner } | Role::Lower { partner } => {
                    let a = norm(self.v_real.col(j));
                    let b = norm(self.v_real.col(partner));
                    a.hypot(b)
                }
            };
        }
        self.svd.a.reset(n, n);
        for j in 0..n {
            let f = if self.roles[j] == Role::Real {
                1.0
            } else {
                std::f64::consts::SQRT_2
            };
            for i in 0..n {
                self.svd.a.set(i, j, self.v_real.get(i, j) * f / scale[j]);
            }
        }
        let sigma = self.svd.compute(true).to_vec();
        let (imin, smin) =
            sigma
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |(bi, bv), (i, &v)| if v < bv { (i, v) } else { (bi, bv) },
                );
        let smax = sigma.iter().fold(0.0f64, |s, &v| s.max(v));
        let cond = if smin > 0.0 {
            smax / smin
        } else {
            f64::INFINITY
        };
        out.condition_number = cond;
        if cond.is_nan() || cond >= SINGULAR {
            // The right singular vector of the smallest singular value names the columns that
            // combine to (almost) zero.
            let coefs: Vec<f64> = (0..n).map(|j| self.svd.v.get(j, imin).abs()).collect();
            let big = coefs.iter().fold(0.0f64, |s, &v| s.max(v));
            let involved: Vec<String> = (0..n)
                .filter(|&j| coefs[j] > 0.1 * big)
                .map(|j| format!("{j} ({})", p.eigenvalues[j]))
                .collect();
            return Err(err(format!(
                "the achieved eigenvector matrix is singular (condition number {cond:.3e}): \
                 columns {} are linearly dependent; specify different entries for them (repeated \
                 eigenvalues need different specifications) or leave one free",
                involved.join(", ")
            )));
        }

        // K^T from V^T K^T = W^T.
        self.ls.qr.a.reset(n, n);
        for i in 0..n {
            for j in 0..n {
                self.ls.qr.a.set(j, i, self.v_real.get(i, j));
            }
        }
        self.ls.factor(0.0);
        out.k.clear();
        out.k.resize(m * n, 0.0);
        self.rhs.clear();
        self.rhs.resize(n, 0.0);
        self.work.clear();
        self.work.resize(n, 0.0);
        for r in 0..m {
            for j in 0..n {
                self.rhs[j] = self.w_real.get(r, j);
            }
            self.ls.solve(&self.rhs, &mut self.work);
            for c in 0..n {
                out.k[r + c * m] = self.work[c];
            }
        }

        // Eigenvalue condition numbers from the rows of U^-1, U the unit-column real form:
        // kappa_j = |row_j(U^-1)| for real j, sqrt(|r_j|^2 + |r_k|^2) / 2 for a pair (j, k).
        self.ls.qr.a.reset(n, n);
        for j in 0..n {
            for i in 0..n {
                self.ls.qr.a.set(i, j, self.v_real.get(i, j) / scale[j]);
            }
        }
        self.ls.factor(0.0);
        let mut row_norm2 = vec![0.0; n];
        for c in 0..n {
            self.rhs.iter_mut().for_each(|v| *v = 0.0);
            self.rhs[c] = 1.0;
            self.ls.solve(&self.rhs, &mut self.work);
            for (r, v) in self.work.iter().enumerate() {
                row_norm2[r] += v * v;
            }
        }
        out.eigenvalue_condition_numbers.clear();
        for j in 0..n {
            out.eigenvalue_condition_numbers.push(match self.roles[j] {
                Role::Real => row_norm2[j].sqrt(),
                Role::Upper { partner } | Role::Lower { partner } => {
                    (row_norm2[j] + row_norm2[partner]).sqrt() / 2.0
                }
            });
        }
        Ok(())
    }

    fn achieved_eigenvalues(&mut self, p: &Problem, out: &mut Design) -> Result<(), CoreError> {
        let (n, m) = (p.n, p.m);
        self.eig_in.clear();
        self.eig_in.extend_from_slice(p.a);
        for j in 0..n {
            for i in 0..n {
                let bk: f64 = (0..m).map(|r| p.b[i + r * n] * out.k[r + j * m]).sum();
                self.eig_in[i + j * n] -= bk;
            }
        }
        let solver = self.eig.as_mut().expect("created by check_controllability");
        self.eig_out.clear();
        self.eig_out.resize(n, Complex::default());
        solver.eigenvalues(&self.eig_in, &mut self.eig_out, ErrorKind::Design)?;
        out.eigenvalues.clear();
        out.eigenvalues.resize(n, Complex::default());
        match_to(p.eigenvalues, &self.eig_out, &mut out.eigenvalues);
        Ok(())
    }

    fn write_eigenvectors(&self, p: &Problem, out: &mut Design) {
        let (n, m) = (p.n, p.m);
        out.eigenvectors.clear();
        out.eigenvectors.resize(n * n, Complex::default());
        for j in 0..n {
            let (src, sign) = match self.roles[j] {
                Role::Real => (j, 0.0),
                Role::Upper { .. } => (j, 1.0),
                Role::Lower { partner } => (partner, -1.0),
            };
            let x = &self.x[src];
            for i in 0..n {
                let im = if sign == 0.0 {
                    0.0
                } else {
                    sign * x[n + m + i]
                };
                out.eigenvectors[i + j * n] = Complex::new(x[i], im);
            }
        }
    }
}

/// Deterministic scale and phase for a free column: unit norm, largest entry real positive.
fn normalise_phase(v: &mut [f64], n: usize, complex: bool) {
    let nv = norm(v);
    if nv > 0.0 {
        v.iter_mut().for_each(|x| *x /= nv);
    }
    if !complex {
        let big = (0..n)
            .max_by(|&a, &b| v[a].abs().total_cmp(&v[b].abs()))
            .unwrap_or(0);
        if v[big] < 0.0 {
            v.iter_mut().for_each(|x| *x = -*x);
        }
        return;
    }
    let mag = |i: usize| v[i].hypot(v[n + i]);
    let big = (0..n)
        .max_by(|&a, &b| mag(a).total_cmp(&mag(b)))
        .unwrap_or(0);
    let (c, s) = (v[big] / mag(big), -v[n + big] / mag(big));
    if !(c.is_finite() && s.is_finite()) {
        return;
    }
    // Multiply by e^{i phi} with (cos phi, sin phi) = (c, s).
    for i in 0..n {
        let (re, im) = (v[i], v[n + i]);
        v[i] = re * c - im * s;
        v[n + i] = re * s + im * c;
    }
}

fn fmt_c(c: Complex) -> String {
    format!("{}{:+}j", c.re, c.im)
}

fn validate(p: &Problem) -> Result<(), CoreError> {
    let (n, m) = (p.n, p.m);
    if n == 0 || m == 0 {
        return Err(err(format!(
            "the plant needs at least one state and one input (got n = {n}, m = {m})"
        )));
    }
    if p.a.len() != n * n {
        return Err(err(format!("A must be {n} x {n}")));
    }
    if p.b.len() != n * m {
        return Err(err(format!("B must be {n} x {m} (one row per state of A)")));
    }
    if p.eigenvalues.len() != n {
        return Err(err(format!(
            "{} eigenvalues requested for a plant with {n} states: give exactly one per state",
            p.eigenvalues.len()
        )));
    }
    if p.a.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::non_finite(ErrorKind::Design, "A"));
    }
    if p.b.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::non_finite(ErrorKind::Design, "B"));
    }
    if p.eigenvalues
        .iter()
        .any(|e| !(e.re.is_finite() && e.im.is_finite()))
    {
        return Err(CoreError::non_finite(
            ErrorKind::Design,
            "the requested eigenvalues",
        ));
    }
    if let Some(d) = p.desired {
        if d.len() != n * n {
            return Err(err(format!(
                "desired eigenvectors must be {n} x {n} (one column per eigenvalue)"
            )));
        }
        if d.iter().any(|e| e.re.is_infinite() || e.im.is_infinite()) {
            return Err(err(
                "desired eigenvectors contain Inf; use NaN for free entries".into(),
            ));
        }
    }
    if let Some(w) = p.weights {
        if w.len() != n * n {
            return Err(err(format!(
                "weights must be {n} x {n}, like the desired eigenvectors"
            )));
        }
        if w.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return Err(err("weights must be finite and non-negative".into()));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn closed_loop_residual(a: &[f64], b: &[f64], n: usize, m: usize, d: &Design) -> f64 {
        // max |(A - BK) v - lambda v| over columns, complex arithmetic by hand.
        let mut worst = 0.0f64;
        for j in 0..n {
            let lam = d.eigenvalues[j];
            for i in 0..n {
                let (mut re, mut im) = (0.0, 0.0);
                for c in 0..n {
                    let bk: f64 = (0..m).map(|r| b[i + r * n] * d.k[r + c * m]).sum();
                    let acl = a[i + c * n] - bk;
                    re += acl * d.eigenvectors[c + j * n].re;
                    im += acl * d.eigenvectors[c + j * n].im;
                }
                let v = d.eigenvectors[i + j * n];
                re -= lam.re * v.re - lam.im * v.im;
                im -= lam.re * v.im + lam.im * v.re;
                worst = worst.max(re.hypot(im));
            }
        }
        worst
    }

    #[test]
    fn mares_paper_design_assigns_table_2() {
        let (a, b, _, _) = crate::mares::paper_plant();
        let lams: Vec<Complex> = crate::mares::PAPER_EIGENVALUES
            .iter()
            .map(|&r| Complex::new(r, 0.0))
            .collect();
        let desired = crate::mares::paper_eigenvectors();
        for method in [Method::Cls, Method::Projection] {
            let d = Designer::new()
                .design(&Problem {
                    n: 7,
                    m: 3,
                    a: &a,
                    b: &b,
                    eigenvalues: &lams,
                    desired: Some(&desired),
                    weights: None,
                    method,
                    state_names: &[],
                })
                .unwrap();
            for (got, want) in d.eigenvalues.iter().zip(&lams) {
                assert!(
                    got.dist(*want) < 1e-9 * want.abs(),
                    "{method:?}: {got} vs {want}"
                );
            }
            assert!(closed_loop_residual(&a, &b, 7, 3, &d) < 1e-9);
            // Column 0 asks theta = 0 with xi_theta = 1 although lambda xi_theta = -theta.
            assert!(d
                .warnings
                .iter()
                .any(|w| w.kind == WarningKind::TiedByRow && w.column == Some(0)));
        }
    }

    #[test]
    fn complex_pair_and_free_columns_give_real_gain() {
        // Double integrator, one input: place -1 +/- 1j.
        let a = [0.0, 0.0, 1.0, 0.0];
        let b = [0.0, 1.0];
        let lams = [Complex::new(-1.0, -1.0), Complex::new(-1.0, 1.0)];
        let d = Designer::new()
            .design(&Problem {
                n: 2,
                m: 1,
                a: &a,
                b: &b,
                eigenvalues: &lams,
                desired: None,
                weights: None,
                method: Method::Cls,
                state_names: &[],
            })
            .unwrap();
        // Characteristic polynomial s^2 + 2 s + 2: K = [2, 2].
        assert!(
            (d.k[0] - 2.0).abs() < 1e-12 && (d.k[1] - 2.0).abs() < 1e-12,
            "{:?}",
            d.k
        );
        assert!(closed_loop_residual(&a, &b, 2, 1, &d) < 1e-12);
    }

    #[test]
    fn repeated_eigenvalue_beyond_rank_b_is_rejected() {
        let a = [0.0, 0.0, 1.0, 0.0];
        let b = [0.0, 1.0];
        let lams = [Complex::new(-1.0, 0.0), Complex::new(-1.0, 0.0)];
        let e = Designer::new()
            .design(&Problem {
                n: 2,
                m: 1,
                a: &a,
                b: &b,
                eigenvalues: &lams,
                desired: None,
                weights: None,
                method: Method::Cls,
                state_names: &[],
            })
            .unwrap_err();
        assert!(e.message.contains("rank(B) = 1"), "{e}");
    }

    #[test]
    fn uncontrollable_mode_must_be_requested() {
        // x2 is decoupled from the input with eigenvalue 3.
        let a = [-1.0, 0.0, 0.0, 3.0];
        let b = [1.0, 0.0];
        let mut p = Problem {
            n: 2,
            m: 1,
            a: &a,
            b: &b,
            eigenvalues: &[Complex::new(-2.0, 0.0), Complex::new(-4.0, 0.0)],
            desired: None,
            weights: None,
            method: Method::Cls,
            state_names: &[],
        };
        let e = Designer::new().design(&p).unwrap_err();
        assert!(e.message.contains("uncontrollable"), "{e}");
        let lams = [Complex::new(-2.0, 0.0), Complex::new(3.0, 0.0)];
        p.eigenvalues = &lams;
        let d = Designer::new().design(&p).unwrap();
        assert!(d
            .eigenvalues
            .iter()
            .zip(&lams)
            .all(|(g, w)| g.dist(*w) < 1e-9));
    }
}
