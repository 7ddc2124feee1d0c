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

use std::borrow::Cow;
use std::fmt::Write;

use crate::dense::{dot, norm, Dense, JacobiSvd, LeastSquares, PivotedQr};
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
/// Computed uncontrollable modes closer than this (relative to the largest entry of `A`)
/// are one mode: a defective mode of multiplicity 3 is computed spread by ~1e-5.
const MODE_CLUSTER_RTOL: f64 = 1e-4;
/// A requested eigenvalue this close (same scale) to an uncontrollable mode requests it.
const MODE_MATCH_RTOL: f64 = 1e-8;
/// Conditioning sweeps stop when a sweep raises `|det|` of the unit-column eigenvector
/// matrix (what each step maximises, so it never falls) by less than this fraction, or after
/// `MAX_SWEEPS` (scipy's `place_poles` defaults: 1e-3 and 30). The condition number is no
/// stopping signal: it can stall for a few sweeps while `|det|` still grows.
const SWEEP_RTOL: f64 = 1e-5;
const MAX_SWEEPS: usize = 100;
/// A specified column's eigenvector may grow at most this much over its minimum-norm fit:
/// far out in the least-squares-optimal set its specified entries, though still met, would
/// be negligible in the direction the closed loop actually has.
const MAX_GROWTH: f64 = 10.0;

/// How the achievable subspace is parametrised.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Orthonormal null-space basis of `[(lambda I - A) | B]`; works when `lambda` is an
    /// open-loop eigenvalue.
    Cls,
    /// `(lambda I - A)^-1 B` (Andry et al. 1983); fails where `lambda I - A` is singular.
    Projection,
}

/// How the freedom left in each eigenvector is used once its specified entries are fitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Free {
    /// The minimum-norm least-squares fit for specified columns, and for free columns the
    /// unit vector farthest from the columns already chosen (the paper's method).
    MinNorm,
    /// Start from `MinNorm`, then move each column inside its allowed set (the whole
    /// achievable subspace for a free column, the affine set of least-squares-optimal vectors
    /// for a specified one) to make the eigenvector matrix well conditioned, by sweeps in the
    /// manner of Kautsky, Nichols & Van Dooren's method 0: each column in turn is turned
    /// towards the normal of the span of the others (for a complex pair, the pair's 2-D
    /// volume against the others is maximised), until `|det|` of the unit-column matrix
    /// settles. If the result's condition number is above `MinNorm`'s, `MinNorm`'s vectors
    /// are kept instead, so it never is.
    Robust,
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
    /// `n` requested eigenvalues; complex ones in conjugate pairs, in any order (the result
    /// depends on the (eigenvalue, desired column) pairs, not on their order).
    pub eigenvalues: &'a [Complex],
    /// `n x n` desired eigenvectors (column `j` for eigenvalue `j`); a NaN real or imaginary
    /// part leaves that part free, and an entry `NaN + 0i` is entirely free.
    pub desired: Option<&'a [Complex]>,
    /// `n x n` non-negative weights of the desired entries in the fit.
    pub weights: Option<&'a [f64]>,
    pub method: Method,
    /// Use of the freedom left after the fit.
    pub free: Free,
    /// Names of the states, used in messages (may be empty).
    pub state_names: &'a [String],
}

/// Category of a design warning.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WarningKind {
    /// The specified entries of a column could not all be met (and were not too many).
    NotMet,
    /// A column not met that specifies more entries than its achievable subspace has
    /// dimensions (a met one does not warn).
    OverSpecified,
    /// Specified entries tied by a row no input drives, in a way they violate.
    TiedByRow,
    /// The eigenvector matrix is ill-conditioned.
    IllConditioned,
    /// An achieved eigenvalue is not the requested one (to 1e-6 relative, beyond its
    /// rounding-level sensitivity): the placement failed numerically.
    NotPlaced,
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
    /// Eigenvalues of `A - B K`, matched to the requested order: the requested values
    /// corrected to first order by the eigenvector residuals where that is accurate to
    /// rounding, else from an eigensolve (see [`Designer::design_into`]).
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
    /// `condition_number` of the `MinNorm` choice (equal to it for `Free::MinNorm`).
    pub initial_condition_number: f64,
    /// Conditioning sweeps done (0 for `Free::MinNorm`).
    pub iterations: usize,
    /// Whether the sweeps stopped because the condition number settled (always true for
    /// `Free::MinNorm`) rather than at the sweep limit.
    pub converged: bool,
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
    /// Per governing column, the power of two its specified targets were divided by (see
    /// [`Designer::collect_specs`]); its vector and residual are multiplied back on output.
    spec_scale: Vec<f64>,
    roles: Vec<Role>,
    x: Vec<Vec<f64>>,
    /// `B` factored (pivoted QR, rank at `RANK_RTOL`).
    b_ls: LeastSquares,
    /// `B^+` and `B^+ A` (`m x n`), from that factorisation: the `w` of an achievable `v`
    /// is `-B^+ (mu I - A) v`.
    b_pinv: Dense,
    pinv_a: Dense,
    /// `Q2`, an orthonormal basis of the complement of `range(B)`, and `A^T Q2`: the
    /// achievable `v` at `mu` are the null space of `Q2^T (mu I - A)`.
    b_perp: Dense,
    at_perp: Dense,
    /// An orthonormal basis of the null space of `B` (no columns for full column rank).
    b_null: Dense,
    /// Scratch: the achievable `v` at one eigenvalue.
    v_basis: Dense,
    coef: Vec<f64>,
    rhs: Vec<f64>,
    work: Vec<f64>,
    v_real: Dense,
    w_real: Dense,
    eig: Option<Eigensolver>,
    eig_in: Vec<f64>,
    eig_out: Vec<Complex>,
    /// Orthonormal basis of the controllable subspace (first columns).
    ctrb: Dense,
    /// Orthonormal basis of its complement, and `A` restricted to it.
    t_unc: Dense,
    a_unc: Vec<f64>,
    eig_unc: Option<Eigensolver>,
    /// Largest entry of `A` (1 for an `A` of zeros), the scale of the mode tolerances.
    a_scale: f64,
    /// Requested values that stand for an uncontrollable mode.
    uncontrollable: Vec<Complex>,
    /// Governing columns in canonical order (specified, then free).
    order: Vec<usize>,
    /// Per governing column, the vectors spanning its allowed set (full `[v; w]` rows): the
    /// fit and the fit-preserving directions for a specified column, the subspace basis
    /// for a free one.
    params: Vec<Dense>,
    initial_x: Vec<Vec<f64>>,
    /// Governing columns whose allowed set leaves a choice, in canonical order.
    movable: Vec<usize>,
    iter_v: Dense,
    normal: Dense,
    sym: Vec<f64>,
    sym_vecs: Vec<f64>,
    trial: Vec<f64>,
    /// Column scales of the final diagnosis.
    scale: Vec<f64>,
    taken: Vec<bool>,
    /// Rows of `U^-1` (as columns), `U` and `M U - U Lambda` of the achieved-eigenvalue
    /// step.
    inv_rows: Dense,
    unit_v: Dense,
    residual: Dense,
    /// Set by [`Designer::design_gain_into`]: skip what only a full report needs.
    gain_only: bool,
}

fn err(message: String) -> CoreError {
    CoreError::design(message)
}

struct Names<'a>(&'a [String]);

impl Names<'_> {
    fn get(&self, i: usize) -> Cow<'_, str> {
        match self.0.get(i) {
            Some(name) => Cow::Borrowed(name),
            None => Cow::Owned(format!("x{i}")),
        }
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
    ///
    /// The achieved eigenvalues need no eigensolve where they are known to rounding: with
    /// `u_j` the unit columns of `V` and `y_j` the rows of `V^-1` (its right and left
    /// eigenvectors, up to the residuals `r_j = (A - B K) u_j - lambda_j u_j`),
    /// `lambda_j + y_j^T r_j` (for a pair, the eigenvalues of its 2 x 2 block) is the
    /// first-order perturbation of `lambda_j`, whose second-order term is of the order of
    /// `(kappa_j |r_j|)^2 / gap_j`, `gap_j` the distance to the other requested values. It is
    /// used only where every residual is at rounding level (`|r_j| <= 64 n eps (|A - B K|_F +
    /// |lambda_j|)`) and that term is below `eps |A - B K|_F` (the gap capped at
    /// `|A - B K|_F`): an acceptance test, not a rigorous bound. Otherwise (a failed
    /// placement, an ill-conditioned or repeated eigenvalue) the closed loop is solved for its
    /// eigenvalues, matched to the requested ones.
    pub fn design_into(&mut self, p: &Problem, out: &mut Design) -> Result<(), CoreError> {
        self.gain_only = false;
        self.design_impl(p, out)
    }

    /// The gain alone, for callers that compute the closed loop's spectrum themselves (a
    /// redesign sweep does, from the same `A - B K`): `k`, `residuals`, `condition_number`
    /// (exact, as in [`Designer::design_into`]), `eigenvectors`, `initial_condition_number`,
    /// `iterations` and `converged` are what `design_into` gives, to the bit; `eigenvalues`,
    /// `eigenvalue_condition_numbers` and `warnings` are left empty, which saves the rows of
    /// `V^-1`, the achieved eigenvalues of `A - B K` (and the eigensolve they fall back on)
    /// and the formatting of the warnings' messages. Errors are the same but for a failure
    /// of that eigensolve, which is the caller's.
    pub fn design_gain_into(&mut self, p: &Problem, out: &mut Design) -> Result<(), CoreError> {
        self.gain_only = true;
        let result = self.design_impl(p, out);
        self.gain_only = false;
        result
    }

    fn design_impl(&mut self, p: &Problem, out: &mut Design) -> Result<(), CoreError> {
        validate(p)?;
        let n = p.n;
        let names = Names(p.state_names);
        self.pair_eigenvalues(p)?;
        let rank_b = self.factor_b(p)?;
        self.check_controllability(p, &names)?;
        self.check_multiplicity(p, rank_b)?;

        out.warnings.clear();
        out.residuals.clear();
        out.residuals.resize(n, 0.0);
        self.basis.resize_with(n, Dense::default);
        self.specs.resize_with(n, Vec::new);
        self.spec_scale.clear();
        self.spec_scale.resize(n, 1.0);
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
        // ones already chosen. Only the free choice depends on what came before, so both run
        // in a canonical order (not the user's): the same (eigenvalue, column) pairs give the
        // same vectors in any order. Free columns with the largest subspaces go last: a
        // requested uncontrollable mode has extra dimensions, one of which (the mode's own
        // direction) it needs, and only sees what it must complement once the others are in.
        self.order.clear();
        self.order
            .extend((0..n).filter(|&j| !matches!(self.roles[j], Role::Lower { .. })));
        let (basis, specs) = (&self.basis, &self.specs);
        let complex_dim = |j: usize| {
            let d = basis[j].cols();
            if p.eigenvalues[j].im != 0.0 {
                d / 2
            } else {
                d
            }
        };
        self.order.sort_by(|&a, &b| {
            (specs[a].is_empty().cmp(&specs[b].is_empty()))
                .then_with(|| {
                    if specs[a].is_empty() {
                        complex_dim(a).cmp(&complex_dim(b))
                    } else {
                        std::cmp::Ordering::Equal
                    }
                })
                .then_with(|| canonical_cmp(p, a, b))
        });
        let n_specified = self
            .order
            .iter()
            .filter(|&&j| !self.specs[j].is_empty())
            .count();
        for t in 0..n_specified {
            let j = self.order[t];
            out.residuals[j] = self.fit_specified(p, j, &names, &mut out.warnings)?;
            if self.uncontrollable.contains(&p.eigenvalues[j]) {
                let before = std::mem::take(&mut self.order);
                self.keep_uncontrollable_direction(p, j, &before[..t]);
                self.order = before;
            }
        }
        for t in n_specified..self.order.len() {
            let j = self.order[t];
            let chosen = std::mem::take(&mut self.order);
            self.fit_free(p, j, &chosen[..t]);
            self.order = chosen;
        }
        out.warnings.sort_by_key(|w| w.column);
        out.initial_condition_number = f64::NAN;
        out.iterations = 0;
        out.converged = true;
        if p.free == Free::Robust {
            self.robustify(p, out);
            for t in 0..n_specified {
                let j = self.order[t];
                out.residuals[j] = spec_residual(&self.specs[j], &self.x[j]);
            }
        }
        for t in 0..n_specified {
            let j = self.order[t];
            out.residuals[j] *= self.spec_scale[j];
        }
        for (j, &role) in self.roles.iter().enumerate() {
            if let Role::Lower { partner } = role {
                out.residuals[j] = out.residuals[partner];
            }
        }

        self.assemble(p);
        self.diagnose_and_solve(p, out)?;
        if out.initial_condition_number.is_nan() {
            // MinNorm, or Robust with nothing to move.
            out.initial_condition_number = out.condition_number;
        }
        self.write_eigenvectors(p, out);
        if self.gain_only {
            out.warnings.clear();
            out.eigenvalues.clear();
            return Ok(());
        }
        self.achieved_eigenvalues(p, out)?;
        self.check_placement(p, out);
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
        let taken = &mut self.taken;
        taken.clear();
        taken.resize(n, false);
        for j in 0..n {
            let lam = p.eigenvalues[j];
            if lam.im == 0.0 || taken[j] {
                continue;
            }
            if lam.im < 0.0 {
                continue;
            }
            // Relative: a time scale (s A, s B, s lambda) pairs the same values.
            let tol = 1e-10 * lam.abs();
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

    /// Factor `B`, and form `Q2` and `A^T Q2` (for the PBH ranks) and, for the CLS method,
    /// what [`Designer::cls_subspace`] needs of it; returns its rank.
    fn factor_b(&mut self, p: &Problem) -> Result<usize, CoreError> {
        let (n, m) = (p.n, p.m);
        let qr = &mut self.b_ls.qr;
        qr.a.reset(n, m);
        for j in 0..m {
            qr.a.col_mut(j).copy_from_slice(&p.b[j * n..(j + 1) * n]);
        }
        let r = self.b_ls.factor(RANK_RTOL);
        self.b_ls.qr.null_complement(&mut self.b_perp);
        let np = n - r;
        self.at_perp.reset(n, np);
        for c in 0..np {
            let q = self.b_perp.col(c);
            for (i, a_i) in p.a.chunks_exact(n).enumerate() {
                self.at_perp.set(i, c, dot(a_i, q));
            }
        }
        if p.method != Method::Cls {
            return Ok(r);
        }
        self.b_pinv.reset(m, n);
        self.work.clear();
        self.work.resize(n, 0.0);
        let mut x = std::mem::take(&mut self.rhs);
        x.clear();
        x.resize(m, 0.0);
        for i in 0..n {
            self.work[i] = 1.0;
            self.b_ls.solve(&self.work, &mut x);
            self.b_pinv.col_mut(i).copy_from_slice(&x);
            self.work[i] = 0.0;
        }
        self.rhs = x;
        self.pinv_a.reset(m, n);
        for (c, a_c) in p.a.chunks_exact(n).enumerate() {
            let out = self.pinv_a.col_mut(c);
            for (l, &a) in a_c.iter().enumerate() {
                for (o, &pv) in out.iter_mut().zip(self.b_pinv.col(l)) {
                    *o += pv * a;
                }
            }
        }
        let finite = |d: &Dense| (0..d.cols()).all(|c| d.col(c).iter().all(|v| v.is_finite()));
        if !(finite(&self.b_pinv) && finite(&self.pinv_a)) {
            return Err(err(
                "B is too small against A for its pseudo-inverse B^+ A (the gain's scale) to be \
                 represented in double precision: express the inputs in larger units"
                    .to_string(),
            ));
        }
        // Null vectors of B: what is left of the unit vectors of the non-pivot columns once
        // their part in the row space of B is removed. They are independent: a combination
        // of those unit vectors in the row space is zero in the pivot columns' entries, and
        // only the zero vector of the row space is.
        self.b_null.reset(m, 0);
        if r < m {
            self.b_null.reset(m, m - r);
            self.work.clear();
            self.work.resize(m, 0.0);
            for k in r..m {
                let e = self.b_ls.qr.pivot(k);
                let mut x = std::mem::take(&mut self.work);
                self.b_ls.solve(&p.b[e * n..(e + 1) * n], &mut x);
                x.iter_mut().for_each(|v| *v = -*v);
                x[e] += 1.0;
                let added = orthogonalise_into(&mut self.b_null, k - r, &mut x, 0.0);
                debug_assert!(added, "the null vectors of B are independent");
                self.work = x;
            }
        }
        Ok(r)
    }

    /// Refuse an eigenvalue requested more often than it can have independent eigenvectors:
    /// `rank(B)`, plus the PBH rank deficiency where it is an uncontrollable mode (whose
    /// eigenvectors need no input).
    fn check_multiplicity(&mut self, p: &Problem, rank_b: usize) -> Result<(), CoreError> {
        for j in 0..p.n {
            if matches!(self.roles[j], Role::Lower { .. }) {
                continue;
            }
            let lam = p.eigenvalues[j];
            let count = (0..p.n).filter(|&k| p.eigenvalues[k] == lam).count();
            if count <= rank_b {
                continue;
            }
            let extra = if self.uncontrollable.contains(&lam) {
                self.pbh_deficiency(p, lam)
            } else {
                0
            };
            if count > rank_b + extra {
                let limit = rank_b + extra;
                return Err(err(format!(
                    "eigenvalue {lam} is requested {count} times but rank(B) = {rank_b}{}: state \
                     feedback can give an eigenvalue at most {limit} independent eigenvectors; \
                     request it at most {limit} times or spread the copies apart",
                    if extra > 0 {
                        format!(
                            " and it is an uncontrollable mode of geometric multiplicity {extra}"
                        )
                    } else {
                        String::new()
                    }
                )));
            }
        }
        Ok(())
    }

    /// Controllability first: an uncontrollable mode stays an eigenvalue of `A - B K` for
    /// every `K`, so it must be among the requested ones (as often as its algebraic
    /// multiplicity), and it must not be defective, since the closed loop then cannot be
    /// diagonalised whatever `K` is.
    ///
    /// The modes come from an orthogonal controllability staircase rather than from PBH tests
    /// at the computed eigenvalues of `A`: a defective eigenvalue of `A` (an undriven chain of
    /// integrators) is computed only to about `sqrt(eps)`, where `[mu I - A | B]` looks full
    /// rank, while the uncontrollable block `A_uc` isolates exactly the modes no input reaches.
    fn check_controllability(&mut self, p: &Problem, names: &Names) -> Result<(), CoreError> {
        let n = p.n;
        // Relative to A alone, so that a time scale (s A, s B, s lambda) finds the same
        // modes; an A of zeros has its modes exactly at 0.
        let largest = p.a.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        self.a_scale = if largest > 0.0 { largest } else { 1.0 };
        self.uncontrollable.clear();
        let r = self.controllable_basis(p);
        if r == n {
            return Ok(());
        }
        // T_u: orthonormal complement of the controllable subspace; A_uc = T_u^T A T_u.
        let nu = n - r;
        self.qr.a.reset(n, r);
        for c in 0..r {
            self.qr.a.col_mut(c).copy_from_slice(self.ctrb.col(c));
        }
        self.qr.factor(0.0);
        self.qr.null_complement(&mut self.t_unc);
        self.a_unc.clear();
        self.a_unc.resize(nu * nu, 0.0);
        self.work.clear();
        self.work.resize(n, 0.0);
        for c in 0..nu {
            for i in 0..n {
                self.work[i] = (0..n).map(|l| p.a[i + l * n] * self.t_unc.get(l, c)).sum();
            }
            for i in 0..nu {
                self.a_unc[i + c * nu] = dot(self.t_unc.col(i), &self.work);
            }
        }
        let solver = match &mut self.eig_unc {
            Some(s) if s.dim() == nu => s,
            slot => slot.insert(Eigensolver::new(nu)),
        };
        self.eig_out.clear();
        self.eig_out.resize(nu, Complex::default());
        solver.eigenvalues(&self.a_unc, &mut self.eig_out, ErrorKind::Design)?;

        // Group the computed modes: a defective mode of multiplicity k is computed as k values
        // spread by about eps^(1/k) (6e-6 for k = 3), whose mean is accurate.
        let cluster_tol = MODE_CLUSTER_RTOL * self.a_scale;
        let match_tol = MODE_MATCH_RTOL * self.a_scale;
        let mut group = vec![false; nu];
        for s in 0..nu {
            if group[s] {
                continue;
            }
            group[s] = true;
            let mut members = vec![self.eig_out[s]];
            let mut k = 0;
            while k < members.len() {
                for t in 0..nu {
                    if !group[t] && self.eig_out[t].dist(members[k]) <= cluster_tol {
                        group[t] = true;
                        members.push(self.eig_out[t]);
                    }
                }
                k += 1;
            }
            let multiplicity = members.len();
            let sum = members.iter().fold(Complex::default(), |acc, e| {
                Complex::new(acc.re + e.re, acc.im + e.im)
            });
            let mut mu = Complex::new(sum.re / multiplicity as f64, sum.im / multiplicity as f64);
            if mu.im.abs() <= cluster_tol {
                mu.im = 0.0;
            }
            if mu.im < 0.0 {
                continue; // the conjugate of a mode with positive imaginary part
            }
            // A requested value stands for the mode when it is the mean or one of the computed
            // members (two distinct modes closer than the cluster tolerance form one group).
            let matches = |l: &Complex| {
                l.dist(mu) <= match_tol
                    || members.iter().any(|e| {
                        l.dist(if mu.im == 0.0 {
                            Complex::new(e.re, 0.0)
                        } else {
                            *e
                        }) <= match_tol
                    })
            };
            let requested = p.eigenvalues.iter().filter(|l| matches(l)).count();
            // A defective mode's computed values spread by about eps^(1/k), distinct modes
            // closer than the cluster tolerance by more or less: the computed values cannot
            // tell the two apart, so a message names the values and both readings. Values
            // spread well beyond a defective mode's rounding head it as distinct modes.
            let spread = members
                .iter()
                .flat_map(|a| members.iter().map(move |b| a.dist(*b)))
                .fold(0.0f64, f64::max);
            let distinct = multiplicity > 1
                && spread > 100.0 * f64::EPSILON.powf(1.0 / multiplicity as f64) * self.a_scale;
            let mut upper: Vec<Complex> = members.iter().copied().filter(|e| e.im >= 0.0).collect();
            upper.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
            let mut values: Vec<String> =
                upper.iter().map(|e| fmt_mode(*e, self.a_scale)).collect();
            values.dedup();
            let values = values.join(", ");
            let differ = values.contains(", ");
            let shown = fmt_mode(mu, self.a_scale);
            let what = if distinct {
                format!("the modes at {values}")
            } else {
                format!("the mode at {shown}")
            };
            let readings = format!(
                "the computed values {values} lie within {MODE_CLUSTER_RTOL:.0e} (relative) of \
                 each other: one mode of multiplicity {multiplicity}, or distinct modes"
            );
            if requested < multiplicity {
                let states = self.cluster_states(p, &upper, names);
                return Err(err(if differ {
                    format!(
                        "{what} ({states}) cannot be moved by any input: uncontrollable, {it} \
                         among the eigenvalues of A - B K for every K; request {them} \
                         ({multiplicity} value(s), {requested} found among the eigenvalues) or \
                         remove the states; {readings}, each to be requested at its value",
                        it = if distinct { "they stay" } else { "it stays" },
                        them = if distinct { "them" } else { "it" },
                    )
                } else {
                    format!(
                        "{what} ({states}) cannot be moved by any input: it is uncontrollable, so \
                         it stays an eigenvalue of A - B K for every K; request it \
                         ({multiplicity} time(s), {requested} found among the eigenvalues) or \
                         remove the state"
                    )
                }));
            }
            // Independent eigenvectors at the requested values that need no input: the CLS
            // subspaces there have this many extra dimensions.
            let start = self.uncontrollable.len();
            for l in p.eigenvalues.iter().filter(|l| matches(l)) {
                if !self.uncontrollable[start..].contains(l) {
                    self.uncontrollable.push(*l);
                }
            }
            let mut deficiency = 0;
            for t in start..self.uncontrollable.len() {
                deficiency += self.pbh_deficiency(p, self.uncontrollable[t]);
            }
            if deficiency < multiplicity {
                let states = self.cluster_states(p, &upper, names);
                if multiplicity == 1 {
                    // Not a Jordan block: a request near the mode but not at it, which the
                    // rank test (1e-10) tells from the mode where the match (1e-8) did not.
                    return Err(err(format!(
                        "{what} ({states}) is uncontrollable and the requested {} is close to it \
                         but not at it: [lambda*I - A | B] keeps full rank there, and the mode \
                         stays where it is whatever K is; request it at its value, {}",
                        self.uncontrollable[start], mu
                    )));
                }
                return Err(err(if differ {
                    format!(
                        "{what} ({states}): [lambda*I - A | B] loses rank only {deficiency} at the \
                         requested value(s), for a multiplicity of {multiplicity}; {readings}. If \
                         they are distinct modes, request each at its value; if one defective \
                         mode, A - B K keeps a Jordan block there for every K: remove the states \
                         or let an input drive them"
                    )
                } else {
                    format!(
                        "{what} ({states}) is uncontrollable with multiplicity {multiplicity}, but \
                         [lambda*I - A | B] loses rank only {deficiency} at the requested \
                         value(s): A - B K keeps a Jordan block there for every K, so no \
                         eigenvector matrix exists; request it at exactly its value, remove the \
                         state or let an input drive it"
                    )
                }));
            }
        }
        Ok(())
    }

    /// Orthonormal basis of the controllable subspace (block Krylov space of `(A, B)`) in the
    /// first columns of `self.ctrb`, by Gram-Schmidt with reorthogonalisation; returns its
    /// dimension. A candidate is new when what is left of it after projection exceeds
    /// `RANK_RTOL` times the norm of the operator that produced it.
    fn controllable_basis(&mut self, p: &Problem) -> usize {
        let (n, m) = (p.n, p.m);
        self.ctrb.reset(n, n);
        // `norm`: a plain sum of squares overflows from entries of about 1e154, and an
        // infinite tolerance made every plant uncontrollable.
        let (b_tol, a_tol) = (RANK_RTOL * norm(p.b), RANK_RTOL * norm(p.a));
        let mut r = 0;
        for c in 0..m {
            if r == n {
                break;
            }
            self.work.clear();
            self.work.extend_from_slice(&p.b[c * n..(c + 1) * n]);
            r += usize::from(orthogonalise_into(&mut self.ctrb, r, &mut self.work, b_tol));
        }
        let mut next = 0;
        while next < r && r < n {
            self.work.clear();
            self.work.resize(n, 0.0);
            // A q, column by column of A (slices: no bounds checks in the loop).
            for (a_l, &ql) in p.a.chunks_exact(n).zip(self.ctrb.col(next)) {
                for (w, &a) in self.work.iter_mut().zip(a_l) {
                    *w += a * ql;
                }
            }
            next += 1;
            r += usize::from(orthogonalise_into(&mut self.ctrb, r, &mut self.work, a_tol));
        }
        r
    }

    /// [`Designer::dominant_states`] of each computed value of a cluster, in one list.
    fn cluster_states(&mut self, p: &Problem, values: &[Complex], names: &Names) -> String {
        let mut all: Vec<String> = Vec::new();
        for &mu in values {
            for state in self.dominant_states(p, mu, names).split(", ") {
                if !all.iter().any(|s| s == state) {
                    all.push(state.to_string());
                }
            }
        }
        all.join(", ")
    }

    /// The states that carry the uncontrollable mode `mu`: the largest entries of its left
    /// eigenvectors `y` (`y^T A = mu y^T`, `y^T B = 0`), the combinations of states that evolve
    /// as `exp(mu t)` whatever the input does.
    fn dominant_states(&mut self, p: &Problem, mu: Complex, names: &Names) -> String {
        let (n, nu) = (p.n, self.t_unc.cols());
        let complex = mu.im != 0.0;
        let dim = if complex { 2 * nu } else { nu };
        // Left null vectors of mu I - A_uc: right singular vectors of its transpose (the real
        // form of a complex matrix's conjugate transpose is its real form's transpose).
        self.svd.a.reset(dim, dim);
        for i in 0..nu {
            for c in 0..nu {
                let v = (if i == c { mu.re } else { 0.0 }) - self.a_unc[i + c * nu];
                self.svd.a.set(c, i, v);
                if complex {
                    self.svd.a.set(nu + c, nu + i, v);
                }
            }
            if complex {
                self.svd.a.set(nu + i, i, -mu.im);
                self.svd.a.set(i, nu + i, mu.im);
            }
        }
        let sigma = self.svd.compute(true).to_vec();
        let smax = sigma.iter().fold(0.0f64, |s, &v| s.max(v));
        let smin = sigma.iter().fold(f64::INFINITY, |s, &v| s.min(v));
        let cut = (smin * (1.0 + 1e-6)).max(1e-8 * smax);
        let mut weight = vec![0.0; n];
        for (c, _) in sigma.iter().enumerate().filter(|(_, &s)| s <= cut) {
            for half in 0..(dim / nu) {
                for (i, w) in weight.iter_mut().enumerate() {
                    let y: f64 = (0..nu)
                        .map(|l| self.t_unc.get(i, l) * self.svd.v.get(half * nu + l, c))
                        .sum();
                    *w += y * y;
                }
            }
        }
        let big = weight.iter().fold(0.0f64, |s, &v| s.max(v));
        let mut states: Vec<usize> = (0..n).filter(|&i| weight[i] >= 0.25 * big).collect();
        states.sort_by(|&a, &b| weight[b].total_cmp(&weight[a]));
        states
            .iter()
            .map(|&i| names.get(i))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Number of independent eigenvectors at `mu` that no input reaches: the rank deficiency
    /// of `[mu I - A | B]` (complex rank for complex `mu`), which is that of
    /// `Q2^T (mu I - A)` (`rank [mu I - A | B] = rank B + rank Q2^T (mu I - A)`), decided
    /// without `B`'s scale as the CLS subspace is ([`Designer::cls_subspace`]).
    fn pbh_deficiency(&mut self, p: &Problem, mu: Complex) -> usize {
        self.fill_reduced_pencil(p, mu);
        let rank = self.qr.factor(RANK_RTOL);
        let unreached = self.b_perp.cols();
        if mu.im == 0.0 {
            unreached - rank
        } else {
            (2 * unreached - rank) / 2
        }
    }

    /// Place the transpose of `Q2^T (mu I - A)` in `self.qr.a` (real form for complex `mu`,
    /// `[[Tr, -Ti], [Ti, Tr]]` for `T = Tr + i Ti`, transposed, as the pencil's).
    fn fill_reduced_pencil(&mut self, p: &Problem, mu: Complex) {
        let n = p.n;
        let complex = mu.im != 0.0;
        let np = self.b_perp.cols();
        let t = &mut self.qr.a;
        if complex {
            t.reset(2 * n, 2 * np);
        } else {
            t.reset(n, np);
        }
        for c in 0..np {
            let (q, aq) = (self.b_perp.col(c), self.at_perp.col(c));
            let col = t.col_mut(c);
            for i in 0..n {
                col[i] = mu.re * q[i] - aq[i];
            }
            if complex {
                for i in 0..n {
                    col[n + i] = -mu.im * q[i];
                }
                let col = t.col_mut(np + c);
                for i in 0..n {
                    col[i] = mu.im * q[i];
                    col[n + i] = mu.re * q[i] - aq[i];
                }
            }
        }
    }

    /// The CLS basis at eigenvalue `j`: an orthonormal basis of the null space of
    /// `[(mu I - A) | B]`, computed in two parts so that neither is lost in rounding when
    /// `B` is much larger or smaller than `A`. The achievable `v` are the null space of
    /// `Q2^T (mu I - A)`, which does not involve `B`; each one's `w` solves
    /// `B w = -(mu I - A) v`, to which the null space of `B` adds `[0; z]`. Orthonormalised
    /// by Gram-Schmidt, every row of the basis is a combination of the same rows of these
    /// vectors, so the `v` rows keep their accuracy relative to their own size (a QR of the
    /// whole pencil made them accurate only relative to the larger of `A` and `B`).
    fn cls_subspace(&mut self, p: &Problem, j: usize) {
        let (n, m) = (p.n, p.m);
        let mu = p.eigenvalues[j];
        let complex = mu.im != 0.0;
        self.fill_reduced_pencil(p, mu);
        self.qr.factor(RANK_RTOL);
        self.qr.null_complement(&mut self.v_basis);

        let halves = if complex { 2 } else { 1 };
        let (dv, dz) = (self.v_basis.cols(), self.b_null.cols());
        let basis = &mut self.basis[j];
        basis.reset(halves * (n + m), dv + halves * dz);
        let mut x = std::mem::take(&mut self.rhs);
        let mut count = 0;
        for c in 0..dv {
            let v = self.v_basis.col(c);
            x.clear();
            x.resize(halves * (n + m), 0.0);
            for half in 0..halves {
                // w = -B^+ (mu I - A) v, the part of `half` (real, then imaginary):
                // B^+ A v - mu.re B^+ v -/+ mu.im B^+ (the other part of v).
                let (own, other) = (&v[half * n..(half + 1) * n], &v[(1 - half) * n..]);
                let turn = if half == 0 { mu.im } else { -mu.im };
                let at = half * (n + m);
                x[at..at + n].copy_from_slice(own);
                let w = &mut x[at + n..at + n + m];
                for l in 0..n {
                    let (pa, pinv) = (self.pinv_a.col(l), self.b_pinv.col(l));
                    let (vl, ol) = (own[l], if complex { other[l] } else { 0.0 });
                    for ((wi, &pa), &pi) in w.iter_mut().zip(pa).zip(pinv) {
                        *wi += pa * vl - mu.re * (pi * vl) + turn * (pi * ol);
                    }
                }
            }
            count += usize::from(orthogonalise_into(basis, count, &mut x, 0.0));
        }
        for c in 0..dz {
            for half in 0..halves {
                x.clear();
                x.resize(halves * (n + m), 0.0);
                let at = half * (n + m) + n;
                x[at..at + m].copy_from_slice(self.b_null.col(c));
                count += usize::from(orthogonalise_into(basis, count, &mut x, 0.0));
            }
        }
        // The parts are independent by construction; should one still come out zero, the
        // basis keeps only the columns it got.
        basis.truncate_cols(count);
        self.rhs = x;
    }

    /// Basis of the achievable `[v; w]` for governing column `j`, in `self.basis[j]`.
    fn subspace(&mut self, p: &Problem, j: usize) -> Result<(), CoreError> {
        let (n, m) = (p.n, p.m);
        let lam = p.eigenvalues[j];
        match p.method {
            Method::Cls => self.cls_subspace(p, j),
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
        // An eigenvector's scale is arbitrary and `K` does not depend on it, so the fit runs on
        // targets of largest magnitude in [1, 2): the sums of squares of a column given at
        // 1e-160 or 1e160 would under- or overflow, and the residual tests are relative. A
        // power of two divides exactly, so a column already in that range is fitted to the bit
        // as before, and any other one as if it were.
        let largest = specs.iter().fold(0.0f64, |m, s| m.max(s.target.abs()));
        if largest > 0.0 {
            let scale = pow2_floor(largest);
            specs.iter_mut().for_each(|s| s.target /= scale);
            self.spec_scale[j] = scale;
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
        // The specified rows' rank relative to the whole basis's v rows too: rows that are
        // rounding noise of entries no achievable vector has (a state the inputs cannot reach
        // at this eigenvalue) are not a direction to fit with huge coefficients.
        let v_rows: f64 = (0..d)
            .map(|c| {
                let col = basis.col(c);
                Self::v_rows(p, complex)
                    .map(|i| col[i] * col[i])
                    .sum::<f64>()
            })
            .sum();
        let heaviest = specs.iter().fold(0.0f64, |w, s| w.max(s.weight));
        // The v rows' Frobenius norm; should it overflow, no floor.
        let floor = 1e-12 * v_rows.sqrt() * heaviest;
        self.ls
            .factor_above(1e-12, if floor.is_finite() { floor } else { 0.0 });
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
        let residual = spec_residual(specs, x);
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

        // Structural diagnostics, only for the warnings (the rank of the `v` rows says which).
        if residual > RESIDUAL_RTOL * target_norm && !self.gain_only {
            let v_dim = {
                self.proj.a.reset(Self::v_rows(p, complex).count(), d);
                for (r, i) in Self::v_rows(p, complex).enumerate() {
                    for c in 0..d {
                        self.proj.a.set(r, c, basis.get(i, c));
                    }
                }
                self.proj.factor(RANK_RTOL)
            };
            // Counted as the user wrote them: an entry is one row of the column, whatever
            // parts of it are fixed (a real value in a complex column fixes its imaginary
            // part to 0).
            let mut rows: Vec<usize> = specs.iter().map(|s| s.coord % (p.n + p.m)).collect();
            rows.sort_unstable();
            rows.dedup();
            let entries = rows.len();
            let met = format!(
                "the achieved eigenvector is the least-squares closest, residual {:.4e}",
                residual * self.spec_scale[j]
            );
            let (kind, message) = if k <= v_dim {
                (
                    WarningKind::NotMet,
                    format!(
                        "column {j} (eigenvalue {lam}): the {entries} specified entries cannot \
                         all be met; {met}"
                    ),
                )
            } else if complex {
                (
                    WarningKind::OverSpecified,
                    format!(
                        "column {j} (eigenvalue {lam}) specifies {entries} entries ({k} real and \
                         imaginary parts; a real value fixes the imaginary part to 0) but its \
                         achievable subspace has complex dimension {} (the number of independent \
                         inputs), {v_dim} real parameters, so they cannot all be met; {met}",
                        v_dim / 2
                    ),
                )
            } else {
                (
                    WarningKind::OverSpecified,
                    format!(
                        "column {j} (eigenvalue {lam}) specifies {entries} entries but its \
                         achievable subspace has dimension {v_dim} (the number of independent \
                         inputs), so they cannot all be met; {met}"
                    ),
                )
            };
            warnings.push(DesignWarning {
                kind,
                column: Some(j),
                message,
            });
        }
        if !complex && !self.gain_only {
            self.tied_rows(p, j, names, warnings);
        }
        Ok(residual)
    }

    /// A column at a requested uncontrollable mode must reach out of the controllable
    /// subspace (which holds the vectors of every column at a controllable value), and out of
    /// what the columns fitted before it at the same value reach there, or `V` is singular.
    /// The minimum-norm fit leaves that part out when the specified entries do not need it.
    /// So where the part of its `v` beyond those is below a tenth of `|v|`, the fit moves along
    /// the directions that keep its fitted entries, the one reaching farthest out, until that
    /// part is a tenth (the move grows continuously from 0 as the part falls below it, so
    /// the design does not jump with the data).
    fn keep_uncontrollable_direction(&mut self, p: &Problem, j: usize, before: &[usize]) {
        let (n, m) = (p.n, p.m);
        let lam = p.eigenvalues[j];
        let complex = lam.im != 0.0;
        let halves: &[usize] = if complex { &[0, n + m] } else { &[0] };
        let nu = self.t_unc.cols();
        let rows = nu * halves.len();
        let outside = |t_unc: &Dense, x: &[f64], out: &mut [f64]| {
            for (h, &off) in halves.iter().enumerate() {
                for r in 0..nu {
                    out[h * nu + r] = dot(t_unc.col(r), &x[off..off + n]);
                }
            }
        };
        // Orthonormal basis of what the earlier columns at this value reach out there (for a
        // pair, their complex span: (a, b) and (-b, a)).
        let mut reached: Vec<Vec<f64>> = Vec::new();
        let mut o = vec![0.0; rows];
        for &c in before.iter().filter(|&&c| p.eigenvalues[c] == lam) {
            outside(&self.t_unc, &self.x[c], &mut o);
            let mut candidates = vec![o.clone()];
            if complex {
                candidates.push(
                    o[nu..]
                        .iter()
                        .map(|v| -v)
                        .chain(o[..nu].iter().copied())
                        .collect(),
                );
            }
            for mut g in candidates {
                for q in &reached {
                    let s = dot(q, &g);
                    g.iter_mut().zip(q).for_each(|(x, y)| *x -= s * y);
                }
                let len = norm(&g);
                if len > 1e-12 {
                    g.iter_mut().for_each(|x| *x /= len);
                    reached.push(g);
                }
            }
        }
        let beyond = |v: &mut [f64]| {
            for q in &reached {
                let s = dot(q, v);
                v.iter_mut().zip(q).for_each(|(x, y)| *x -= s * y);
            }
        };
        let fit_norm = v_norm(p, complex, &self.x[j]);
        let wanted = 0.1 * fit_norm;
        outside(&self.t_unc, &self.x[j], &mut o);
        beyond(&mut o);
        if norm(&o) >= wanted {
            return;
        }
        let z = self.fit_preserving(j);
        if z == 0 {
            return;
        }
        // Their parts out there (unit directions: the basis and the complement are
        // orthonormal); the top right singular vector reaches farthest.
        let basis = &self.basis[j];
        self.svd.a.reset(rows, z);
        self.trial.clear();
        self.trial.resize(basis.rows(), 0.0);
        let mut part = vec![0.0; rows];
        for c in 0..z {
            self.trial.iter_mut().for_each(|v| *v = 0.0);
            add_combination(basis, |k| self.normal.get(k, c), &mut self.trial);
            outside(&self.t_unc, &self.trial, &mut part);
            beyond(&mut part);
            self.svd.a.col_mut(c).copy_from_slice(&part);
        }
        let sigma = self.svd.compute(true);
        let best = (0..z)
            .max_by(|&a, &b| sigma[a].total_cmp(&sigma[b]))
            .unwrap_or(0);
        let reach = sigma.get(best).copied().unwrap_or(0.0);
        if reach <= 1e-12 {
            return;
        }
        // The Jacobi sweeps leave `A V` in place: its column `best` is that direction's part.
        part.copy_from_slice(self.svd.a.col(best));
        self.trial.iter_mut().for_each(|v| *v = 0.0);
        let (normal, v) = (&self.normal, &self.svd.v);
        add_combination(
            basis,
            |k| (0..z).map(|c| normal.get(k, c) * v.get(c, best)).sum(),
            &mut self.trial,
        );
        // |o + t part| = wanted, the positive root (|o| < wanted, so there is one).
        let (a, b, c) = (reach * reach, dot(&o, &part), dot(&o, &o) - wanted * wanted);
        let t = (-b + (b * b - a * c).max(0.0).sqrt()) / a;
        for (x, dir) in self.x[j].iter_mut().zip(&self.trial) {
            *x += t * dir;
        }
    }

    /// Warn when the specified entries of real column `j` violate a row no input drives:
    /// for such a row `i`, every eigenvector satisfies `lambda v_i = A[i, :] v`.
    fn tied_rows(&self, p: &Problem, j: usize, names: &Names, warnings: &mut Vec<DesignWarning>) {
        let (n, m) = (p.n, p.m);
        let lam = p.eigenvalues[j].re;
        let specs = &self.specs[j];
        let target = |l: usize| specs.iter().find(|s| s.coord == l).map(|s| s.target);
        let given = |l: usize| target(l).map_or(0.0, |t| t * self.spec_scale[j]);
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
            if !tied || !all_specified || violation.abs() <= 1e-9 * scale {
                continue;
            }
            // One string, written in place: these messages are most of what formatting a
            // design's warnings costs.
            let mut message = format!("column {j} (eigenvalue {lam}): the specified entries ");
            for (c, l) in (0..n).filter(|&l| coef(l) != 0.0).enumerate() {
                let sep = if c == 0 { "" } else { ", " };
                let _ = write!(message, "{sep}{}={}", names.get(l), given(l));
            }
            let row = names.get(i);
            let _ = write!(
                message,
                " are tied by the '{row}' row, which no input drives ({lam}*{row} = "
            );
            let mut any = false;
            for l in (0..n).filter(|&l| p.a[i + l * n] != 0.0) {
                let sep = if any { " " } else { "" };
                let _ = write!(message, "{sep}{:+}*{}", p.a[i + l * n], names.get(l));
                any = true;
            }
            message.push_str(if any { "" } else { "0" });
            message.push_str(" for every achievable eigenvector), so they cannot all hold");
            warnings.push(DesignWarning {
                kind: WarningKind::TiedByRow,
                column: Some(j),
                message,
            });
        }
    }

    /// A free column: the unit vector of its achievable subspace farthest from the span of the
    /// columns already chosen (it gives repeated eigenvalues independent vectors). Where the
    /// farthest direction is not unique (the first free column: every direction of the
    /// subspace is equally far from an empty span) rounding picks among equals, so
    /// `Free::MinNorm` with free columns can change with a perturbation of the problem at
    /// rounding level; `Free::Robust` then improves the choice.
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

        // One factorisation of the achievable v's serves twice: its leading `rv` reflectors
        // (the rank at RANK_RTOL) give their orthonormal basis, and as a whole it gives the
        // coefficients that reproduce v. `apply_q` applies the (finite) reflectors beyond `rv`
        // first, to vectors that are +0.0 in all their rows, so they change nothing, to the
        // bit.
        let basis = &self.basis[j];
        let d = basis.cols();
        let v_len = if complex { 2 * n } else { n };
        self.ls.qr.a.reset(v_len, d);
        for (r, i) in Self::v_rows(p, complex).enumerate() {
            for c in 0..d {
                self.ls.qr.a.set(r, c, basis.get(i, c));
            }
        }
        self.ls.factor(1e-12);
        let rv = self.ls.qr.rank_at(RANK_RTOL);
        // M = (I - P_chosen) Q_v, projecting the real and imaginary halves separately.
        self.svd.a.reset(v_len, rv);
        self.work.clear();
        self.work.resize(v_len, 0.0);
        for c in 0..rv {
            self.work.iter_mut().for_each(|v| *v = 0.0);
            self.work[c] = 1.0;
            self.ls.qr.apply_q(&mut self.work);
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
        self.ls.qr.apply_q(&mut self.work);
        if complex {
            self.spread_pair(n, rv, best, rc);
        }
        normalise_phase(&mut self.work, n, complex);

        // Coefficients reproducing v exactly, then the full [v; w].
        self.coef.clear();
        self.coef.resize(d, 0.0);
        self.ls.solve(&self.work, &mut self.coef);
        let basis = &self.basis[j];
        let x = &mut self.x[j];
        x.clear();
        x.resize(basis.rows(), 0.0);
        for c in 0..d {
            for (xi, bi) in x.iter_mut().zip(basis.col(c)) {
                *xi += bi * self.coef[c];
            }
        }
    }

    /// A free complex column's `v` (in `self.work`, real form) gives the pair two columns of
    /// `V`, `Re v` and `Im v`, which must be independent. Every vector `e^{i phi} v` is as far
    /// from the chosen span, and where the subspace holds real vectors (as it does for a
    /// square `B`) a tie can make `v` one of them, and `V` singular. Where another complex
    /// line ties with `v` (singular value within `TIE_RTOL`), `v + v'` and `v + i v'` (`v'`
    /// a unit vector of it) are as far, and the one whose parts, projected off the chosen
    /// span (`rc` columns of `self.qr`), are the most independent is taken.
    fn spread_pair(&mut self, n: usize, rv: usize, best: usize, rc: usize) {
        const TIE_RTOL: f64 = 1e-12;
        let top = self.svd.sigma()[best];
        let mut other = std::mem::take(&mut self.trial);
        other.clear();
        other.resize(2 * n, 0.0);
        for c in (0..rv).filter(|&c| c != best) {
            if self.svd.sigma()[c] < top * (1.0 - TIE_RTOL) {
                continue;
            }
            other.iter_mut().for_each(|v| *v = 0.0);
            for k in 0..rv {
                other[k] = self.svd.v.get(k, c);
            }
            self.ls.qr.apply_q(&mut other);
            // Off the complex line of v: orthogonal to v and i v (real form [-Im; Re]).
            let v = &self.work;
            let along = dot(v, &other);
            let across = dot(&v[..n], &other[n..]) - dot(&v[n..], &other[..n]);
            for i in 0..n {
                other[i] -= along * v[i] - across * v[n + i];
                other[n + i] -= along * v[n + i] + across * v[i];
            }
            let left = norm(&other);
            if left < 0.5 {
                continue;
            }
            // u = v + v' / |v'| and v + i v' / |v'|: whatever the phase of v', the parts of one
            // of them are at least half as independent as they can be.
            let turned = |v: &[f64], turn: bool, i: usize| match (turn, i < n) {
                (false, _) => v[i] + other[i] / left,
                (true, true) => v[i] - other[n + i] / left,
                (true, false) => v[i] + other[i - n] / left,
            };
            let scratch = &mut self.coef;
            let mut u = std::mem::take(&mut self.rhs);
            let mut kept = (
                pair_independence(&self.qr, scratch, &self.work, n, rc),
                None,
            );
            for turn in [false, true] {
                u.clear();
                u.extend((0..2 * n).map(|i| turned(&self.work, turn, i)));
                let spread = pair_independence(&self.qr, scratch, &u, n, rc);
                if spread > kept.0 {
                    kept = (spread, Some(turn));
                }
            }
            if let Some(turn) = kept.1 {
                u.clear();
                u.extend((0..2 * n).map(|i| turned(&self.work, turn, i)));
                std::mem::swap(&mut self.work, &mut u);
            }
            self.rhs = u;
            break;
        }
        self.trial = other;
    }

    /// `Free::Robust` (see there). The sweeps visit the governing columns in canonical order,
    /// so the result does not depend on the order of the request either.
    fn robustify(&mut self, p: &Problem, out: &mut Design) {
        let n = p.n;
        self.params.resize_with(n, Dense::default);
        self.initial_x.resize_with(n, Vec::new);
        for t in 0..self.order.len() {
            let j = self.order[t];
            self.allowed_set(j);
        }
        // A column is movable if its allowed set has more than one direction (up to the
        // phase of a complex vector); with none movable `MinNorm` is the answer.
        let movable = |j: usize| {
            let dirs = self.params[j].cols() - usize::from(!self.specs[j].is_empty());
            let per_direction = if p.eigenvalues[j].im != 0.0 && self.specs[j].is_empty() {
                2
            } else {
                1
            };
            dirs > per_direction
        };
        self.movable.clear();
        self.movable
            .extend(self.order.iter().copied().filter(|&j| movable(j)));
        if self.movable.is_empty() {
            return;
        }
        // The sweeps follow |det| (a QR per sweep); the condition number (an SVD) is
        // compared only at the ends.
        let initial = self.unit_condition(p);
        out.initial_condition_number = initial;
        self.keep_initial();
        let mut previous = self.unit_log_det(p);
        out.converged = false;
        for sweep in 0..MAX_SWEEPS {
            for t in 0..self.movable.len() {
                let j = self.movable[t];
                self.improve_column(p, j);
            }
            out.iterations = sweep + 1;
            let log_det = self.unit_log_det(p);
            if log_det - previous <= SWEEP_RTOL {
                out.converged = true;
                break;
            }
            previous = log_det;
        }
        let last = self.unit_condition(p);
        if last.is_nan() || last > initial {
            for t in 0..self.order.len() {
                let j = self.order[t];
                self.x[j].clone_from(&self.initial_x[j]);
            }
        }
    }

    fn keep_initial(&mut self) {
        for &j in &self.order {
            self.initial_x[j].clone_from(&self.x[j]);
        }
    }

    /// The vectors spanning column `j`'s allowed set, in `self.params[j]`: for a specified
    /// column its least-squares fit followed by the directions that leave the fitted entries
    /// unchanged (the null space of the weighted fit matrix); for a free one its subspace.
    fn allowed_set(&mut self, j: usize) {
        if self.specs[j].is_empty() {
            self.params[j].clone_from(&self.basis[j]);
            return;
        }
        let z = self.fit_preserving(j);
        let (basis, par) = (&self.basis[j], &mut self.params[j]);
        par.reset(basis.rows(), 1 + z);
        par.col_mut(0).copy_from_slice(&self.x[j]);
        for c in 0..z {
            add_combination(basis, |k| self.normal.get(k, c), par.col_mut(1 + c));
        }
    }

    /// The coefficient directions of specified column `j` that leave its fitted entries
    /// unchanged, as the orthonormal columns of `self.normal`: the null space of the
    /// weighted fit matrix (the same matrix and rank tolerance as `fit_specified`). Returns
    /// their number.
    fn fit_preserving(&mut self, j: usize) -> usize {
        let (basis, specs) = (&self.basis[j], &self.specs[j]);
        let d = basis.cols();
        self.proj.a.reset(d, specs.len());
        for (r, s) in specs.iter().enumerate() {
            for c in 0..d {
                self.proj.a.set(c, r, s.weight * basis.get(s.coord, c));
            }
        }
        self.proj.factor(1e-12);
        self.proj.null_complement(&mut self.normal);
        self.normal.cols()
    }

    /// The unit-column real-form eigenvector matrix (as for `condition_number`) of the
    /// current vectors, in canonical column order.
    fn unit_matrix(&self, p: &Problem, out: &mut Dense) {
        let (n, m) = (p.n, p.m);
        out.reset(n, n);
        let mut c = 0;
        for &j in &self.order {
            let x = &self.x[j];
            if p.eigenvalues[j].im == 0.0 {
                let nv = norm(&x[..n]);
                for i in 0..n {
                    out.set(i, c, x[i] / nv);
                }
                c += 1;
            } else {
                let nv = norm(&x[..n]).hypot(norm(&x[n + m..2 * n + m]));
                let f = std::f64::consts::SQRT_2 / nv;
                for i in 0..n {
                    out.set(i, c, x[i] * f);
                    out.set(i, c + 1, x[n + m + i] * f);
                }
                c += 2;
            }
        }
    }

    /// 2-norm condition number of the unit-column eigenvector matrix.
    fn unit_condition(&mut self, p: &Problem) -> f64 {
        let mut a = std::mem::take(&mut self.svd.a);
        self.unit_matrix(p, &mut a);
        self.svd.a = a;
        self.svd.condition_number()
    }

    /// `log |det|` of the unit-column eigenvector matrix, from the diagonal of its QR.
    fn unit_log_det(&mut self, p: &Problem) -> f64 {
        let mut a = std::mem::take(&mut self.qr.a);
        self.unit_matrix(p, &mut a);
        self.qr.a = a;
        self.qr.factor(0.0);
        (0..p.n).map(|i| self.qr.a.get(i, i).abs().ln()).sum()
    }

    /// One step of the sweep for governing column `j`: the vector of its allowed set that
    /// best complements the other columns, if it does better than the current one.
    fn improve_column(&mut self, p: &Problem, j: usize) {
        let (n, m) = (p.n, p.m);
        let complex = p.eigenvalues[j].im != 0.0;
        let width = if complex { 2 } else { 1 };
        let v_len = width * n;
        // Normal(s) of the span of the other columns.
        self.qr.a.reset(n, n - width);
        let mut c = 0;
        for &k in &self.order {
            if k == j {
                continue;
            }
            let x = &self.x[k];
            self.qr.a.col_mut(c).copy_from_slice(&x[..n]);
            c += 1;
            if p.eigenvalues[k].im != 0.0 {
                self.qr.a.col_mut(c).copy_from_slice(&x[n + m..2 * n + m]);
                c += 1;
            }
        }
        self.qr.factor(RANK_RTOL);
        self.qr.null_complement(&mut self.normal);
        if complex && self.normal.cols() != 2 {
            return; // the others are themselves dependent; nothing to complement
        }

        // Orthonormal basis Q of the v-parts of the allowed set.
        let par = &self.params[j];
        let k = par.cols();
        self.ls.qr.a.reset(v_len, k);
        for (r, i) in Self::v_rows(p, complex).enumerate() {
            for c in 0..k {
                self.ls.qr.a.set(r, c, par.get(i, c));
            }
        }
        let r = self.ls.factor(RANK_RTOL);
        if r == 0 {
            return;
        }
        self.iter_v.reset(v_len, r);
        for c in 0..r {
            let col = self.iter_v.col_mut(c);
            col[c] = 1.0;
            self.ls.qr.apply_q(col);
        }
        // The objective as a symmetric form in Q's coordinates: |y^T v|^2 summed over the
        // normals y for a real column; for a pair (a, b) = (Re v, Im v) its volume
        // det([q1 q2]^T [a b]) against the normals q1, q2.
        self.sym.clear();
        self.sym.resize(r * r, 0.0);
        let q = &self.iter_v;
        if complex {
            let proj = |c: usize, half: usize, normal: usize| {
                dot(&q.col(c)[half * n..(half + 1) * n], self.normal.col(normal))
            };
            for a in 0..r {
                for b in 0..r {
                    let x_ab = proj(a, 0, 0) * proj(b, 1, 1) - proj(a, 0, 1) * proj(b, 1, 0);
                    self.sym[a + b * r] += 0.5 * x_ab;
                    self.sym[b + a * r] += 0.5 * x_ab;
                }
            }
        } else {
            for l in 0..self.normal.cols() {
                self.rhs.clear();
                self.rhs
                    .extend((0..r).map(|c| dot(q.col(c), self.normal.col(l))));
                for a in 0..r {
                    for b in 0..r {
                        self.sym[a + b * r] += self.rhs[a] * self.rhs[b];
                    }
                }
            }
        }
        let top = sym_top_eigvec(&mut self.sym, r, &mut self.sym_vecs);
        self.work.clear();
        self.work.resize(v_len, 0.0);
        for c in 0..r {
            let u = self.sym_vecs[c + top * r];
            for (w, qc) in self.work.iter_mut().zip(self.iter_v.col(c)) {
                *w += u * qc;
            }
        }
        // Coefficients of that v in the allowed set, then the full [v; w].
        self.coef.clear();
        self.coef.resize(k, 0.0);
        self.ls.solve(&self.work, &mut self.coef);
        let rows = par.rows();
        self.trial.clear();
        self.trial.resize(rows, 0.0);
        let specified = !self.specs[j].is_empty();
        if specified {
            // Back on the affine set (coefficient 1 on the fit), within MAX_GROWTH.
            let fit = par.col(0);
            let t0 = self.coef[0];
            for c in 1..k {
                for (x, pc) in self.trial.iter_mut().zip(par.col(c)) {
                    *x += self.coef[c] * pc;
                }
            }
            let fit_norm = v_norm(p, complex, fit);
            let dir_norm = v_norm(p, complex, &self.trial);
            if dir_norm == 0.0 {
                return;
            }
            // v(s) = fit + s * dir / |dir|: the optimum is s = |dir| / t0; cap |v(s)|.
            let mut s = if t0 != 0.0 {
                dir_norm / t0
            } else {
                f64::INFINITY
            };
            let limit = MAX_GROWTH * fit_norm;
            let along = Self::v_rows(p, complex)
                .map(|i| fit[i] * self.trial[i])
                .sum::<f64>()
                / dir_norm;
            // |fit + s u|^2 = limit^2 with u the unit direction, on the side of s's sign.
            let disc = (along * along - fit_norm * fit_norm + limit * limit)
                .max(0.0)
                .sqrt();
            let s_max = if s >= 0.0 {
                -along + disc
            } else {
                -along - disc
            };
            if !s.is_finite() || s.abs() > s_max.abs() {
                s = s_max;
            }
            let f = s / dir_norm;
            for (x, fc) in self.trial.iter_mut().zip(fit) {
                *x = fc + f * *x;
            }
        } else {
            for c in 0..k {
                for (x, pc) in self.trial.iter_mut().zip(par.col(c)) {
                    *x += self.coef[c] * pc;
                }
            }
            normalise_eigvec(&mut self.trial, n, m, complex);
        }
        if self.objective(p, complex, &self.trial) > self.objective(p, complex, &self.x[j]) {
            self.x[j].clone_from(&self.trial);
        }
    }

    /// The quantity a sweep step maximises for column vector `x` against `self.normal`.
    fn objective(&self, p: &Problem, complex: bool, x: &[f64]) -> f64 {
        let (n, m) = (p.n, p.m);
        let nv2 = v_norm(p, complex, x).powi(2);
        if nv2 == 0.0 {
            return 0.0;
        }
        if complex {
            let (a, b) = (&x[..n], &x[n + m..2 * n + m]);
            let (q1, q2) = (self.normal.col(0), self.normal.col(1));
            (dot(q1, a) * dot(q2, b) - dot(q1, b) * dot(q2, a)).abs() / nv2
        } else {
            (0..self.normal.cols())
                .map(|l| dot(self.normal.col(l), &x[..n]).powi(2))
                .sum::<f64>()
                / nv2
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

    /// Factor by which column `j` of the real `V` is multiplied on its way to the unit-column
    /// real form `U` (see [`Designer::diagnose_and_solve`]), from the scales in `self.scale`.
    fn unit_factor(&self, j: usize) -> f64 {
        if self.roles[j] == Role::Real {
            1.0 / self.scale[j]
        } else {
            std::f64::consts::SQRT_2 / self.scale[j]
        }
    }

    /// The unit-column real form of `V` in `self.svd.a`.
    fn fill_unit_svd(&mut self, n: usize) {
        self.svd.a.reset(n, n);
        for j in 0..n {
            let f = self.unit_factor(j);
            for i in 0..n {
                self.svd.a.set(i, j, self.v_real.get(i, j) * f);
            }
        }
    }

    /// Condition numbers, singularity check and `K`, all from one pivoted QR of `U^T`, `U`
    /// the unit-column real form of `V`: `K U = W D^-1` with `D` the column factors, the
    /// singular values of `U` are those of the triangular factor, and the rows of `U^-1` (the
    /// eigenvalue condition numbers, the left vectors of the achieved eigenvalues) are
    /// solutions with the same factors.
    fn diagnose_and_solve(&mut self, p: &Problem, out: &mut Design) -> Result<(), CoreError> {
        let (n, m) = (p.n, p.m);
        // Unit complex columns: a real column v/|v|; a pair (Re v, Im v)/|v|. The complex
        // matrix equals this real one times a unitary after scaling pair columns by sqrt(2).
        let scale = &mut self.scale;
        scale.clear();
        scale.resize(n, 0.0);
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
        self.ls.qr.a.reset(n, n);
        for j in 0..n {
            let f = self.unit_factor(j);
            for i in 0..n {
                self.ls.qr.a.set(j, i, self.v_real.get(i, j) * f);
            }
        }
        self.ls.factor(0.0);
        // sigma(U) = sigma(R) for U^T P = Q R. One-sided Jacobi on R^T gives them to the
        // same relative accuracy as on U, in fewer sweeps: the pivoted QR has already done
        // most of the orthogonalisation (Drmac & Veselic's preconditioning).
        self.svd.a.reset(n, n);
        for i in 0..n {
            for j in i..n {
                self.svd.a.set(j, i, self.ls.qr.a.get(i, j));
            }
        }
        let sigma = self.svd.compute(false);
        let smin = sigma.iter().fold(f64::INFINITY, |s, &v| s.min(v));
        let smax = sigma.iter().fold(0.0f64, |s, &v| s.max(v));
        let cond = if smin > 0.0 {
            smax / smin
        } else {
            f64::INFINITY
        };
        out.condition_number = cond;
        if cond.is_nan() || cond >= SINGULAR {
            // The right singular vector of the smallest singular value of `U` itself names
            // the columns that combine to (almost) zero; only this rare path needs it.
            self.fill_unit_svd(n);
            let sigma = self.svd.compute(true);
            let (imin, _) =
                sigma
                    .iter()
                    .enumerate()
                    .fold(
                        (0, f64::INFINITY),
                        |(bi, bv), (i, &v)| if v < bv { (i, v) } else { (bi, bv) },
                    );
            let coefs: Vec<f64> = (0..n).map(|j| self.svd.v.get(j, imin).abs()).collect();
            let big = coefs.iter().fold(0.0f64, |s, &v| s.max(v));
            // A pair's real and imaginary parts are two columns of the real form: name both.
            let mut columns: Vec<usize> = (0..n).filter(|&j| coefs[j] > 0.1 * big).collect();
            for t in 0..columns.len() {
                if let Role::Upper { partner } | Role::Lower { partner } = self.roles[columns[t]] {
                    columns.push(partner);
                }
            }
            columns.sort_unstable();
            columns.dedup();
            let involved: Vec<String> = columns
                .iter()
                .map(|&j| format!("{j} ({})", p.eigenvalues[j]))
                .collect();
            let governing = |j: usize| match self.roles[j] {
                Role::Lower { partner } => partner,
                _ => j,
            };
            let specified = columns
                .iter()
                .filter(|&&j| !self.specs[governing(j)].is_empty())
                .count();
            let advice = if specified == columns.len() {
                "specify different entries for them (repeated eigenvalues need different \
                 specifications) or leave one free"
                    .to_string()
            } else if specified > 0 {
                "specify different entries for the specified ones or leave them free (repeated \
                 eigenvalues need different specifications), or move the eigenvalues apart"
                    .to_string()
            } else {
                "none of them is specified, so the eigenvalues are too close together, \
                 relative to the size of A, for independent eigenvectors in double precision: \
                 move them apart, or balance the units of the states so that A is smaller"
                    .to_string()
            };
            return Err(err(format!(
                "the achieved eigenvector matrix is singular (condition number {cond:.3e}): \
                 columns {} are linearly dependent; {advice}",
                involved.join(", ")
            )));
        }

        // K^T from U^T K^T = D^-1 W^T.
        out.k.clear();
        out.k.resize(m * n, 0.0);
        self.rhs.clear();
        self.rhs.resize(n, 0.0);
        self.work.clear();
        self.work.resize(n, 0.0);
        for r in 0..m {
            for j in 0..n {
                self.rhs[j] = self.w_real.get(r, j) * self.unit_factor(j);
            }
            self.ls.solve(&self.rhs, &mut self.work);
            for c in 0..n {
                out.k[r + c * m] = self.work[c];
            }
        }
        if self.gain_only {
            return Ok(());
        }

        // Row j of U^-1 solves U^T y = e_j. kappa_j = |y_j| for real j (unit u_j, y_j^T u_j
        // = 1); for a pair (j, k), whose complex unit vector is (u_j + i u_k) / sqrt(2),
        // sqrt(|y_j|^2 + |y_k|^2) / sqrt(2).
        self.inv_rows.reset(n, n);
        for j in 0..n {
            self.rhs.iter_mut().for_each(|v| *v = 0.0);
            self.rhs[j] = 1.0;
            self.ls.solve(&self.rhs, self.inv_rows.col_mut(j));
        }
        out.eigenvalue_condition_numbers.clear();
        for j in 0..n {
            let y2 = dot(self.inv_rows.col(j), self.inv_rows.col(j));
            out.eigenvalue_condition_numbers.push(match self.roles[j] {
                Role::Real => y2.sqrt(),
                Role::Upper { partner } | Role::Lower { partner } => {
                    let y2k = dot(self.inv_rows.col(partner), self.inv_rows.col(partner));
                    ((y2 + y2k) / 2.0).sqrt()
                }
            });
        }
        Ok(())
    }

    /// The eigenvalues of the computed `M = A - B K`, in requested order: first-order
    /// corrections of the requested values where their bound holds, else an eigensolve (see
    /// [`Designer::design_into`]).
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
        let m_norm = norm(&self.eig_in);
        out.eigenvalues.clear();
        out.eigenvalues.resize(n, Complex::default());
        if self.first_order_eigenvalues(p, out, m_norm) {
            return Ok(());
        }
        let solver = match &mut self.eig {
            Some(s) if s.dim() == n => s,
            slot => slot.insert(Eigensolver::new(n)),
        };
        self.eig_out.clear();
        self.eig_out.resize(n, Complex::default());
        solver.eigenvalues(&self.eig_in, &mut self.eig_out, ErrorKind::Design)?;
        match_to(p.eigenvalues, &self.eig_out, &mut out.eigenvalues);
        Ok(())
    }

    /// Warn for each achieved eigenvalue (a pair once) farther from the requested one than
    /// 1e-6 relative plus its rounding-level sensitivity `64 n eps kappa_j |A - B K|_F`: the
    /// gain does not place it (a numerical failure; none is known since the CLS subspace no
    /// longer depends on the scale of `B`, so this is a safety net).
    fn check_placement(&self, p: &Problem, out: &mut Design) {
        let m_norm = norm(&self.eig_in);
        for j in 0..p.n {
            if let Role::Lower { .. } = self.roles[j] {
                continue;
            }
            let (want, got) = (p.eigenvalues[j], out.eigenvalues[j]);
            let tolerance = 1e-6 * want.abs()
                + 64.0 * p.n as f64 * f64::EPSILON * out.eigenvalue_condition_numbers[j] * m_norm;
            let miss = got.dist(want);
            if miss > tolerance || miss.is_nan() {
                out.warnings.push(DesignWarning {
                    kind: WarningKind::NotPlaced,
                    column: Some(j),
                    message: format!(
                        "eigenvalue {} is not placed: the closed loop has {} instead; the \
                         assignment failed numerically (rescale the states and inputs so that \
                         A and B have comparable magnitudes)",
                        fmt_c(want),
                        fmt_c(got)
                    ),
                });
            }
        }
    }

    /// The corrected eigenvalues of [`Designer::achieved_eigenvalues`] in `out.eigenvalues`,
    /// if every one is within its bound; false if not.
    fn first_order_eigenvalues(&mut self, p: &Problem, out: &mut Design, m_norm: f64) -> bool {
        let n = p.n;
        let lams = p.eigenvalues;
        // Columns u_j and residuals r_j, for every column (a pair's two together below).
        self.unit_v.reset(n, n);
        self.residual.reset(n, n);
        for j in 0..n {
            let f = self.unit_factor(j);
            for i in 0..n {
                self.unit_v.set(i, j, self.v_real.get(i, j) * f);
            }
            let u = self.unit_v.col(j);
            let r = self.residual.col_mut(j);
            for (l, &ul) in u.iter().enumerate() {
                for (ri, &ml) in r.iter_mut().zip(&self.eig_in[l * n..(l + 1) * n]) {
                    *ri += ml * ul;
                }
            }
        }
        // The correction is trusted only where the eigenvector equation holds to rounding
        // (a failed placement can leave residuals as large as the eigenvalues, where
        // `lambda + y^T r` cancels) and the second-order term is below rounding too; the gap
        // is capped at `|M|` because a lone pair or a single eigenvalue has no neighbour, and
        // an infinite gap would accept any bound. NaN fails both tests.
        let tolerance = 64.0 * n as f64 * f64::EPSILON;
        let within = |residual: f64, kappa: f64, lam: Complex, gap: f64| {
            let bound = kappa * residual;
            residual <= tolerance * (m_norm + lam.abs())
                && bound * bound <= f64::EPSILON * m_norm * gap.min(m_norm)
        };
        for j in 0..n {
            let lam = lams[j];
            // A pair's partner is solved with it, so it is no neighbour.
            let partner = match self.roles[j] {
                Role::Real => j,
                Role::Upper { partner } | Role::Lower { partner } => partner,
            };
            let gap = (0..n)
                .filter(|&i| i != j && i != partner)
                .map(|i| lams[i].dist(lam))
                .fold(f64::INFINITY, f64::min);
            match self.roles[j] {
                Role::Real => {
                    let (u, r) = (self.unit_v.col(j), self.residual.col_mut(j));
                    r.iter_mut().zip(u).for_each(|(ri, ui)| *ri -= lam.re * ui);
                    if !within(norm(r), out.eigenvalue_condition_numbers[j], lam, gap) {
                        return false;
                    }
                    out.eigenvalues[j] = Complex::new(lam.re + dot(self.inv_rows.col(j), r), 0.0);
                }
                Role::Upper { partner: k } => {
                    // M [a b] = [a b] L with L = [[re, im], [-im, re]]; R = M [a b] - [a b] L.
                    let (re, im) = (lam.re, lam.im);
                    for i in 0..n {
                        let (a, b) = (self.unit_v.get(i, j), self.unit_v.get(i, k));
                        let ra = self.residual.get(i, j) - (re * a - im * b);
                        let rb = self.residual.get(i, k) - (im * a + re * b);
                        self.residual.set(i, j, ra);
                        self.residual.set(i, k, rb);
                    }
                    let (ra, rb) = (self.residual.col(j), self.residual.col(k));
                    let residual = norm(ra).hypot(norm(rb));
                    if !within(residual, out.eigenvalue_condition_numbers[j], lam, gap) {
                        return false;
                    }
                    let (ya, yb) = (self.inv_rows.col(j), self.inv_rows.col(k));
                    let (m00, m01) = (re + dot(ya, ra), im + dot(ya, rb));
                    let (m10, m11) = (-im + dot(yb, ra), re + dot(yb, rb));
                    let half_diff = 0.5 * (m00 - m11);
                    let disc = half_diff * half_diff + m01 * m10;
                    if disc.is_nan() || disc >= 0.0 {
                        return false;
                    }
                    let mean = 0.5 * (m00 + m11);
                    let imag = (-disc).sqrt();
                    out.eigenvalues[j] = Complex::new(mean, imag);
                    out.eigenvalues[k] = Complex::new(mean, -imag);
                }
                Role::Lower { .. } => {}
            }
        }
        true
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
            let (x, scale) = (&self.x[src], self.spec_scale[src]);
            for i in 0..n {
                let im = if sign == 0.0 {
                    0.0
                } else {
                    sign * x[n + m + i]
                };
                out.eigenvectors[i + j * n] = Complex::new(x[i] * scale, im * scale);
            }
        }
    }
}

/// `out += basis * coef`, the coefficients given by column index.
fn add_combination(basis: &Dense, coef: impl Fn(usize) -> f64, out: &mut [f64]) {
    for k in 0..basis.cols() {
        let f = coef(k);
        for (x, b) in out.iter_mut().zip(basis.col(k)) {
            *x += f * b;
        }
    }
}

/// Norm of the `v` part of a full `[v; w]` vector (`[Re v, Re w, Im v, Im w]` if complex).
fn v_norm(p: &Problem, complex: bool, x: &[f64]) -> f64 {
    let (n, m) = (p.n, p.m);
    if complex {
        norm(&x[..n]).hypot(norm(&x[n + m..2 * n + m]))
    } else {
        norm(&x[..n])
    }
}

/// [`normalise_phase`] for a full `[v; w]` vector: the scale and phase that make `v` unit
/// norm with its largest entry real positive, applied to `w` too.
fn normalise_eigvec(x: &mut [f64], n: usize, m: usize, complex: bool) {
    let nv = if complex {
        norm(&x[..n]).hypot(norm(&x[n + m..2 * n + m]))
    } else {
        norm(&x[..n])
    };
    if nv == 0.0 {
        return;
    }
    x.iter_mut().for_each(|v| *v /= nv);
    if !complex {
        let big = (0..n)
            .max_by(|&a, &b| x[a].abs().total_cmp(&x[b].abs()))
            .unwrap_or(0);
        if x[big] < 0.0 {
            x.iter_mut().for_each(|v| *v = -*v);
        }
        return;
    }
    let mag = |x: &[f64], i: usize| x[i].hypot(x[n + m + i]);
    let big = (0..n)
        .max_by(|&a, &b| mag(x, a).total_cmp(&mag(x, b)))
        .unwrap_or(0);
    let (c, s) = (x[big] / mag(x, big), -x[n + m + big] / mag(x, big));
    if !(c.is_finite() && s.is_finite()) {
        return;
    }
    for i in 0..n + m {
        let (re, im) = (x[i], x[n + m + i]);
        x[i] = re * c - im * s;
        x[n + m + i] = re * s + im * c;
    }
}

/// 2-norm of the fitted minus the specified entries.
fn spec_residual(specs: &[Spec], x: &[f64]) -> f64 {
    specs
        .iter()
        .map(|s| (x[s.coord] - s.target).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Eigen-decomposition of the symmetric `r x r` matrix `s` (column-major, destroyed) by
/// cyclic Jacobi rotations; returns the index of the eigenvalue of largest magnitude, whose
/// eigenvector is that column of `vecs`. (The forms maximised here have eigenvalues in
/// `+-` pairs, which an SVD would mix.)
fn sym_top_eigvec(s: &mut [f64], r: usize, vecs: &mut Vec<f64>) -> usize {
    vecs.clear();
    vecs.resize(r * r, 0.0);
    for i in 0..r {
        vecs[i + i * r] = 1.0;
    }
    for _ in 0..50 {
        let off: f64 = (0..r)
            .flat_map(|j| (0..j).map(move |i| (i, j)))
            .map(|(i, j)| s[i + j * r].powi(2))
            .sum();
        let diag: f64 = (0..r).map(|i| s[i + i * r].powi(2)).sum();
        if off <= 1e-30 * diag || off == 0.0 {
            break;
        }
        for q in 1..r {
            for p in 0..q {
                let apq = s[p + q * r];
                if apq == 0.0 {
                    continue;
                }
                let theta = (s[q + q * r] - s[p + p * r]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let sn = t * c;
                for k in 0..r {
                    let (skp, skq) = (s[k + p * r], s[k + q * r]);
                    s[k + p * r] = c * skp - sn * skq;
                    s[k + q * r] = sn * skp + c * skq;
                }
                for k in 0..r {
                    let (spk, sqk) = (s[p + k * r], s[q + k * r]);
                    s[p + k * r] = c * spk - sn * sqk;
                    s[q + k * r] = sn * spk + c * sqk;
                }
                for k in 0..r {
                    let (vkp, vkq) = (vecs[k + p * r], vecs[k + q * r]);
                    vecs[k + p * r] = c * vkp - sn * vkq;
                    vecs[k + q * r] = sn * vkp + c * vkq;
                }
            }
        }
    }
    (0..r)
        .max_by(|&a, &b| s[a + a * r].abs().total_cmp(&s[b + b * r].abs()))
        .unwrap_or(0)
}

/// How independent the halves of `x` (real form, `2 n` long) are off the first `rc` columns
/// of `chosen`'s factorisation: `det G / (tr G / 2)^2` of their Gram matrix `G`, 1 for
/// orthogonal halves of equal norm, 0 for dependent ones.
fn pair_independence(
    chosen: &PivotedQr,
    halves: &mut Vec<f64>,
    x: &[f64],
    n: usize,
    rc: usize,
) -> f64 {
    halves.clear();
    halves.extend_from_slice(&x[..2 * n]);
    if rc > 0 {
        for seg in halves.chunks_exact_mut(n) {
            chosen.apply_qt(seg);
            seg[..rc].iter_mut().for_each(|v| *v = 0.0);
            chosen.apply_q(seg);
        }
    }
    let (re, im) = halves.split_at(n);
    let (g11, g22, g12) = (dot(re, re), dot(im, im), dot(re, im));
    let half_trace = 0.5 * (g11 + g22);
    if half_trace > 0.0 {
        (g11 * g22 - g12 * g12) / (half_trace * half_trace)
    } else {
        0.0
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

/// Gram-Schmidt step (twice, for orthogonality to working precision): remove from `x` its
/// components along the first `r` columns of `q`; if more than `tol` is left, store it
/// normalised as column `r` and return true.
fn orthogonalise_into(q: &mut Dense, r: usize, x: &mut [f64], tol: f64) -> bool {
    for _ in 0..2 {
        for c in 0..r {
            let s = dot(q.col(c), x);
            for (xi, qi) in x.iter_mut().zip(q.col(c)) {
                *xi -= s * qi;
            }
        }
    }
    let nx = norm(x);
    if nx <= tol || nx == 0.0 {
        return false;
    }
    for (qi, xi) in q.col_mut(r).iter_mut().zip(x.iter()) {
        *qi = xi / nx;
    }
    true
}

/// A total order on (eigenvalue, desired column, weights column), the data that determine a
/// column's vector; NaN (free) and signed zeros compare as their meaning.
fn canonical_cmp(p: &Problem, a: usize, b: usize) -> std::cmp::Ordering {
    let n = p.n;
    let key = |x: f64| {
        if x.is_nan() {
            (1u8, 0.0)
        } else {
            (0u8, if x == 0.0 { 0.0 } else { x })
        }
    };
    let cmp = |x: f64, y: f64| {
        let (kx, ky) = (key(x), key(y));
        kx.0.cmp(&ky.0).then(kx.1.total_cmp(&ky.1))
    };
    // Lexicographic, stopping at the first difference (distinct eigenvalues mostly decide).
    let (la, lb) = (p.eigenvalues[a], p.eigenvalues[b]);
    let ord = cmp(la.re, lb.re).then_with(|| cmp(la.im, lb.im));
    if ord.is_ne() {
        return ord;
    }
    if let Some(d) = p.desired {
        for i in 0..n {
            let (x, y) = (d[i + a * n], d[i + b * n]);
            let ord = cmp(x.re, y.re).then_with(|| cmp(x.im, y.im));
            if ord.is_ne() {
                return ord;
            }
        }
    }
    if let Some(w) = p.weights {
        for i in 0..n {
            let ord = cmp(w[i + a * n], w[i + b * n]);
            if ord.is_ne() {
                return ord;
            }
        }
    }
    std::cmp::Ordering::Equal
}

/// The largest power of two not above `x` (finite, positive; subnormals included).
fn pow2_floor(x: f64) -> f64 {
    let exponent = (x.to_bits() >> 52) & 0x7ff;
    if exponent == 0 {
        // Subnormal: the leading bit of the significand is the power.
        f64::from_bits(1u64 << (63 - x.to_bits().leading_zeros()))
    } else {
        f64::from_bits(exponent << 52)
    }
}

/// An uncontrollable mode for a message: rounded to 9 significant digits, parts below the
/// accuracy of the computed modes shown as 0.
fn fmt_mode(mu: Complex, scale: f64) -> String {
    let clean = |x: f64| {
        if x.abs() <= 1e-9 * scale {
            0.0
        } else {
            format!("{x:.8e}").parse().unwrap_or(x)
        }
    };
    Complex::new(clean(mu.re), clean(mu.im)).to_string()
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

    /// A pole placement (no desired eigenvectors or weights, CLS, `min_norm`, no state
    /// names): the problem the tests vary with struct-update syntax.
    fn placement<'a>(
        n: usize,
        m: usize,
        a: &'a [f64],
        b: &'a [f64],
        eigenvalues: &'a [Complex],
    ) -> Problem<'a> {
        Problem {
            n,
            m,
            a,
            b,
            eigenvalues,
            desired: None,
            weights: None,
            method: Method::Cls,
            free: Free::MinNorm,
            state_names: &[],
        }
    }

    /// `A - B K` and its eigenvalues from an eigensolve, matched to the requested order.
    fn solved_closed_loop(
        a: &[f64],
        b: &[f64],
        n: usize,
        m: usize,
        d: &Design,
        requested: &[Complex],
    ) -> (Vec<f64>, Vec<Complex>) {
        let mut closed = a.to_vec();
        for j in 0..n {
            for i in 0..n {
                closed[i + j * n] -= (0..m).map(|r| b[i + r * n] * d.k[r + j * m]).sum::<f64>();
            }
        }
        let mut solved = vec![Complex::default(); n];
        Eigensolver::new(n)
            .eigenvalues(&closed, &mut solved, ErrorKind::Design)
            .unwrap();
        let mut matched = vec![Complex::default(); n];
        match_to(requested, &solved, &mut matched);
        (closed, matched)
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
                    desired: Some(&desired),
                    method,
                    ..placement(7, 3, &a, &b, &lams)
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
            .design(&placement(2, 1, &a, &b, &lams))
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
            .design(&placement(2, 1, &a, &b, &lams))
            .unwrap_err();
        assert!(e.message.contains("rank(B) = 1"), "{e}");
    }

    #[test]
    fn uncontrollable_mode_must_be_requested() {
        // x2 is decoupled from the input with eigenvalue 3.
        let a = [-1.0, 0.0, 0.0, 3.0];
        let b = [1.0, 0.0];
        let lams = [Complex::new(-2.0, 0.0), Complex::new(-4.0, 0.0)];
        let mut p = placement(2, 1, &a, &b, &lams);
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

    /// The one-fin REMUS-like plant of issue 11 with integrators on theta and z: its mode at
    /// 0 is uncontrollable (one input cannot hold both integrals).
    fn one_fin_plant() -> (Vec<f64>, Vec<f64>, Vec<String>) {
        let a4 = [
            [-0.7819, 0.5888, 0.0207, 0.0],
            [4.5029, -0.4966, -0.7083, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [1.0, 0.0, -1.5, 0.0],
        ];
        let n = 6;
        let mut a = vec![0.0; n * n];
        for (i, row) in a4.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                a[i + j * n] = v;
            }
        }
        a[4 + 2 * n] = -1.0;
        a[5 + 3 * n] = -1.0;
        let b = vec![-0.2821, -1.5958, 0.0, 0.0, 0.0, 0.0];
        let names = ["w", "q", "theta", "z", "xi_theta", "xi_z"]
            .map(String::from)
            .to_vec();
        (a, b, names)
    }

    fn real(values: &[f64]) -> Vec<Complex> {
        values.iter().map(|&r| Complex::new(r, 0.0)).collect()
    }

    /// Every permutation of `items` (Heap's algorithm).
    fn permutations(items: &[f64]) -> Vec<Vec<f64>> {
        let mut a = items.to_vec();
        let mut c = vec![0; a.len()];
        let mut out = vec![a.clone()];
        let mut i = 0;
        while i < a.len() {
            if c[i] < i {
                a.swap(if i % 2 == 0 { 0 } else { c[i] }, i);
                out.push(a.clone());
                c[i] += 1;
                i = 0;
            } else {
                c[i] = 0;
                i += 1;
            }
        }
        out
    }

    #[test]
    fn requested_uncontrollable_mode_works_in_every_order() {
        let (a, b, names) = one_fin_plant();
        let orders = permutations(&[0.0, -1.5, -2.0, -2.5, -3.0, -3.5]);
        assert_eq!(orders.len(), 720);
        let mut designer = Designer::new();
        for free in [Free::MinNorm, Free::Robust] {
            let mut first: Option<Vec<f64>> = None;
            for order in &orders {
                let order = order.as_slice();
                let lams = real(order);
                let d = designer
                    .design(&Problem {
                        free,
                        state_names: &names,
                        ..placement(6, 1, &a, &b, &lams)
                    })
                    .unwrap_or_else(|e| panic!("{order:?}: {e}"));
                for (got, want) in d.eigenvalues.iter().zip(&lams) {
                    assert!(got.dist(*want) < 1e-9 * want.abs().max(1.0), "{order:?}");
                }
                let k0 = first.get_or_insert_with(|| d.k.clone());
                let scale = k0.iter().fold(0.0f64, |s, v| s.max(v.abs()));
                for (x, y) in d.k.iter().zip(k0.iter()) {
                    assert!(
                        (x - y).abs() <= 1e-9 * scale,
                        "{order:?}: {:?} vs {k0:?}",
                        d.k
                    );
                }
            }
        }
    }

    #[test]
    fn unrequested_uncontrollable_mode_is_named_with_its_states() {
        // The mode at 0 is defective in A (z feeds xi_z), so its computed eigenvalues are
        // spread by ~2e-8 and a PBH test at them finds full rank.
        let (a, b, names) = one_fin_plant();
        let lams = real(&[-1.0, -1.5, -2.0, -2.5, -3.0, -3.5]);
        let e = Designer::new()
            .design(&Problem {
                state_names: &names,
                ..placement(6, 1, &a, &b, &lams)
            })
            .unwrap_err();
        assert!(
            e.message
                .starts_with("the mode at 0 (xi_theta, z) cannot be moved by any input"),
            "{e}"
        );
    }

    #[test]
    fn uncontrollable_modes_of_higher_multiplicity() {
        // Two undriven integrators (x1, x2) beside a driven one: 0 must be requested twice,
        // although rank(B) = 1, because the undriven modes need no input.
        let a = [0.0; 9];
        let b = [1.0, 0.0, 0.0];
        let mut p = placement(3, 1, &a, &b, &[]);
        let lams = real(&[0.0, -1.0, 0.0]);
        p.eigenvalues = &lams;
        let d = Designer::new().design(&p).unwrap();
        assert!((d.k[0] - 1.0).abs() < 1e-12 && d.k[1].abs() < 1e-12 && d.k[2].abs() < 1e-12);
        let once = real(&[0.0, -1.0, -2.0]);
        p.eigenvalues = &once;
        let e = Designer::new().design(&p).unwrap_err();
        assert!(e.message.contains("request it (2 time(s), 1 found"), "{e}");

        // An undriven chain of two integrators is a Jordan block that no K splits.
        let chain = [0.0, 0.0, 1.0, 0.0];
        let lams = real(&[0.0, 0.0]);
        let e = Designer::new()
            .design(&placement(2, 1, &chain, &[0.0, 0.0], &lams))
            .unwrap_err();
        assert!(e.message.contains("Jordan block"), "{e}");
    }

    #[test]
    fn a_column_at_an_uncontrollable_mode_keeps_the_mode_s_direction() {
        // x0 (mode -1) is undriven. Asking x1 = 1 of its column is achievable ([1, 1, -3]);
        // the minimum-norm fit alone gave [0, 1, -3], in the controllable span of the others.
        let a = [-1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 1.0, 3.0];
        let b = [0.0, 0.0, 1.0];
        let lams = real(&[-1.0, -2.0, -3.0]);
        let nan = Complex::new(f64::NAN, 0.0);
        let mut desired = vec![nan; 9];
        desired[1] = Complex::new(1.0, 0.0);
        for free in [Free::MinNorm, Free::Robust] {
            let d = Designer::new()
                .design(&Problem {
                    desired: Some(&desired),
                    free,
                    ..placement(3, 1, &a, &b, &lams)
                })
                .unwrap();
            assert!(d.residuals[0] < 1e-14, "{free:?}: {:?}", d.residuals);
            assert!(
                d.eigenvectors[0].re.abs() > 0.1,
                "{free:?}: {:?}",
                d.eigenvectors
            );
            assert!(closed_loop_residual(&a, &b, 3, 1, &d) < 1e-12);
            assert!(d.condition_number < 1e3, "{free:?}: {}", d.condition_number);
        }
        // A fit that reaches out only a little: the move grows from 0 as that part falls,
        // so the condition number stays bounded (a threshold left 3.5e8 at a[1, 0] = 1e-9).
        for eps in [1e-12, 1e-9, 1e-6, 1e-3] {
            let mut a = a;
            a[1] = eps;
            let d = Designer::new()
                .design(&Problem {
                    desired: Some(&desired),
                    ..placement(3, 1, &a, &b, &lams)
                })
                .unwrap();
            assert!(d.condition_number < 1e3, "{eps}: {}", d.condition_number);
        }
        // Two undriven states at -1, both requested with a specification each: the second
        // column must reach out where the first does not.
        let a = [
            -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0, 3.0,
        ];
        let b = [0.0, 0.0, 0.0, 1.0];
        let lams = real(&[-1.0, -1.0, -2.0, -3.0]);
        for second in [(2, 2.0), (3, 1.0)] {
            let mut desired = vec![nan; 16];
            desired[2] = Complex::new(1.0, 0.0);
            desired[second.0 + 4] = Complex::new(second.1, 0.0);
            for free in [Free::MinNorm, Free::Robust] {
                let d = Designer::new()
                    .design(&Problem {
                        desired: Some(&desired),
                        free,
                        ..placement(4, 1, &a, &b, &lams)
                    })
                    .unwrap();
                assert!(d.residuals.iter().all(|&r| r < 1e-13), "{:?}", d.residuals);
                assert!(d.condition_number < 1e3, "{free:?}: {}", d.condition_number);
            }
        }
    }

    #[test]
    fn distinct_uncontrollable_modes_closer_than_the_cluster_tolerance_are_named() {
        // -1 and -1.00005 are two simple modes, not a defective one at their mean.
        let a = [-1.0, 0.0, 0.0, 0.0, -1.00005, 0.0, 0.0, 0.0, 2.0];
        let b = [0.0, 0.0, 1.0];
        let design = |values: &[f64]| {
            let lams = real(values);
            Designer::new().design(&placement(3, 1, &a, &b, &lams))
        };
        assert!(design(&[-1.0, -1.00005, -3.0]).is_ok());
        for values in [[-1.0, -2.0, -3.0], [-1.0, -1.0, -3.0]] {
            let e = design(&values).unwrap_err();
            assert!(e.message.starts_with("the modes at -1.00005, -1 ("), "{e}");
            assert!(e.message.contains("x0") && e.message.contains("x1"), "{e}");
            assert!(e.message.contains("or distinct modes"), "{e}");
            assert!(!e.message.contains("1.000025"), "{e}");
        }
    }

    #[test]
    fn met_column_with_more_entries_than_inputs_does_not_warn() {
        // x2' = x1, so x1 = 0 forces x2 = 0: three entries, two inputs, all met.
        let a = [-1.0, 0.0, 0.0, 0.0, -2.0, 1.0, 0.0, 0.0, 0.0];
        let b = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let lams = real(&[-3.0, -4.0, -5.0]);
        let nan = Complex::new(f64::NAN, 0.0);
        let mut desired = vec![nan; 9];
        desired[0] = Complex::new(1.0, 0.0);
        desired[1] = Complex::new(0.0, 0.0);
        desired[2] = Complex::new(0.0, 0.0);
        let d = Designer::new()
            .design(&Problem {
                desired: Some(&desired),
                ..placement(3, 2, &a, &b, &lams)
            })
            .unwrap();
        assert!(d.residuals[0] < 1e-14, "{:?}", d.residuals);
        assert!(d.warnings.is_empty(), "{:?}", d.warnings);
    }

    /// A small deterministic generator for the random systems below (xorshift64*).
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
        }

        fn normal(&mut self) -> f64 {
            (-2.0 * (1.0 - self.next()).ln()).sqrt() * (std::f64::consts::TAU * self.next()).cos()
        }

        fn below(&mut self, k: usize) -> usize {
            ((self.next() * k as f64) as usize).min(k - 1)
        }
    }

    /// A random `n x n`, `n x m` system with stable requested eigenvalues, about 40 % of them
    /// in complex pairs.
    fn random_system(rng: &mut Rng, n: usize, m: usize) -> (Vec<f64>, Vec<f64>, Vec<Complex>) {
        let a: Vec<f64> = (0..n * n).map(|_| rng.normal()).collect();
        let b: Vec<f64> = (0..n * m).map(|_| rng.normal()).collect();
        let mut lams = Vec::new();
        while lams.len() < n {
            if n - lams.len() >= 2 && rng.next() < 0.4 {
                let (re, im) = (-0.5 - 4.5 * rng.next(), 0.2 + 2.8 * rng.next());
                lams.push(Complex::new(re, im));
                lams.push(Complex::new(re, -im));
            } else {
                lams.push(Complex::new(-0.5 - 5.5 * rng.next(), 0.0));
            }
        }
        (a, b, lams)
    }

    #[test]
    fn same_pairs_in_any_order_give_the_same_design() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let mut designer = Designer::new();
        let mut compared = 0;
        for _ in 0..200 {
            let n = 3 + rng.below(6);
            let m = 1 + rng.below(3.min(n - 1));
            let (a, b, lams) = random_system(&mut rng, n, m);
            // Some columns partly specified (the governing member of a pair only), the rest free.
            let nan = Complex::new(f64::NAN, 0.0);
            let mut desired = vec![nan; n * n];
            for (j, lam) in lams.iter().enumerate() {
                if lam.im < 0.0 || rng.next() < 0.5 {
                    continue;
                }
                let i = rng.below(n);
                desired[i + j * n] = Complex::new(1.0, 0.0);
                if rng.next() < 0.5 {
                    desired[(i + 1) % n + j * n] = Complex::new(rng.normal(), 0.0);
                }
            }
            let mut perm: Vec<usize> = (0..n).collect();
            for i in (1..n).rev() {
                perm.swap(i, rng.below(i + 1));
            }
            let lams_p: Vec<Complex> = perm.iter().map(|&j| lams[j]).collect();
            let mut desired_p = vec![nan; n * n];
            for (jp, &j) in perm.iter().enumerate() {
                desired_p[jp * n..(jp + 1) * n].copy_from_slice(&desired[j * n..(j + 1) * n]);
            }
            let free = if rng.next() < 0.5 {
                Free::MinNorm
            } else {
                Free::Robust
            };
            let problem = |eigenvalues, desired| Problem {
                desired: Some(desired),
                free,
                ..placement(n, m, &a, &b, eigenvalues)
            };
            let one = designer.design(&problem(&lams, &desired));
            let two = designer.design(&problem(&lams_p, &desired_p));
            let (one, two) = match (one, two) {
                (Ok(x), Ok(y)) => (x, y),
                (Err(x), Err(y)) => {
                    assert_eq!(x.kind, y.kind);
                    continue;
                }
                (x, y) => panic!("one order fails, the other not: {x:?} / {y:?}"),
            };
            if one.condition_number > 1e6 {
                continue;
            }
            compared += 1;
            let scale = one.k.iter().fold(0.0f64, |s, v| s.max(v.abs()));
            for (x, y) in one.k.iter().zip(&two.k) {
                assert!((x - y).abs() <= 1e-9 * scale, "{:?} vs {:?}", one.k, two.k);
            }
            let rel = |x: f64, y: f64| (x - y).abs() <= 1e-9 * x.abs().max(1.0);
            let abs_max = |v: &[f64]| v.iter().fold(0.0f64, |s, x| s.max(x.abs()));
            let acl = n as f64 * (abs_max(&a) + m as f64 * abs_max(&b) * scale);
            assert!(rel(one.condition_number, two.condition_number));
            assert!(rel(
                one.initial_condition_number,
                two.initial_condition_number
            ));
            assert_eq!(
                (one.iterations, one.converged),
                (two.iterations, two.converged)
            );
            for (jp, &j) in perm.iter().enumerate() {
                assert!(rel(one.residuals[j], two.residuals[jp]));
                assert!(rel(
                    one.eigenvalue_condition_numbers[j],
                    two.eigenvalue_condition_numbers[jp]
                ));
                // Both are computed eigenvalues of (nearly) the same matrix: each within
                // ~eps * kappa * |A - B K| of the truth.
                let tol = 1e-9 * lams[j].abs() + 1e-13 * one.eigenvalue_condition_numbers[j] * acl;
                assert!(
                    one.eigenvalues[j].dist(two.eigenvalues[jp]) <= tol,
                    "{:?} vs {:?} (cond {})",
                    one.eigenvalues,
                    two.eigenvalues,
                    one.condition_number
                );
            }
            let kinds = |d: &Design, map: &dyn Fn(usize) -> usize| {
                let mut v: Vec<_> = d
                    .warnings
                    .iter()
                    .map(|w| (w.column.map(map), w.kind as u8))
                    .collect();
                v.sort();
                v
            };
            assert_eq!(kinds(&one, &|j| j), kinds(&two, &|jp| perm[jp]));
        }
        assert!(compared > 150, "{compared}");
    }

    #[test]
    fn a_desired_column_s_scale_changes_only_its_eigenvector_and_residual() {
        // K does not depend on an eigenvector's scale. By a power of two the design is the
        // same to the bit; by 1e-160 or 1e160 (sums of squares under- or overflow) to rounding.
        let mut rng = Rng(0x2545_f491_4f6c_dd1d);
        let mut designer = Designer::new();
        let nan = Complex::new(f64::NAN, 0.0);
        let mut rounded = 0;
        for _ in 0..100 {
            let n = 3 + rng.below(5);
            let m = 1 + rng.below(3.min(n - 1));
            let (a, b, lams) = random_system(&mut rng, n, m);
            let mut desired = vec![nan; n * n];
            // Some columns left free: their choice sees the specified ones' vectors.
            let mut specified: Vec<usize> = (0..n)
                .filter(|&j| lams[j].im >= 0.0 && rng.next() < 0.6)
                .collect();
            if specified.is_empty() {
                specified.push(lams.iter().position(|l| l.im >= 0.0).unwrap());
            }
            for &j in &specified {
                for _ in 0..1 + rng.below(m + 1) {
                    let value = Complex::new(
                        rng.normal(),
                        if lams[j].im > 0.0 { rng.normal() } else { 0.0 },
                    );
                    desired[rng.below(n) + j * n] = value;
                }
            }
            let column = specified[rng.below(specified.len())];
            let free = if rng.next() < 0.5 {
                Free::MinNorm
            } else {
                Free::Robust
            };
            let base = Problem {
                free,
                ..placement(n, m, &a, &b, &lams)
            };
            let Ok(one) = designer.design(&Problem {
                desired: Some(&desired),
                ..base
            }) else {
                continue;
            };
            if one.condition_number > 1e6 {
                continue;
            }
            // Where a free column's choice is a tie that rounding decides, a scale that rounds
            // the targets moves K as far as any rounding-level change does: such a design is
            // compared only under the exact scales.
            let nudged: Vec<Complex> = desired
                .iter()
                .map(|d| Complex::new(d.re * (1.0 + 4.0 * f64::EPSILON), d.im))
                .collect();
            let k_scale = one.k.iter().fold(0.0f64, |t, v| t.max(v.abs()));
            let tie = designer
                .design(&Problem {
                    desired: Some(&nudged),
                    ..base
                })
                .map_or(true, |d| {
                    d.k.iter()
                        .zip(&one.k)
                        .any(|(x, y)| (x - y).abs() > 1e-9 * k_scale)
                });
            rounded += usize::from(!tie);
            let scales: &[(f64, bool)] = if tie {
                &[(0.125, true), (1024.0, true)]
            } else {
                &[
                    (0.125, true),
                    (1024.0, true),
                    (1e-160, false),
                    (1e160, false),
                ]
            };
            for &(s, bitwise) in scales {
                let mut scaled = desired.clone();
                for d in &mut scaled[column * n..(column + 1) * n] {
                    *d = Complex::new(d.re * s, d.im * s);
                }
                let two = designer
                    .design(&Problem {
                        desired: Some(&scaled),
                        ..base
                    })
                    .unwrap();
                let kinds = |d: &Design| {
                    d.warnings
                        .iter()
                        .map(|w| (w.column, w.kind as u8))
                        .collect::<Vec<_>>()
                };
                assert_eq!(kinds(&one), kinds(&two), "scale {s}");
                let close = |x: f64, y: f64, scale: f64| {
                    if bitwise {
                        x.to_bits() == y.to_bits()
                    } else {
                        // The scaled targets are rounded, and K moves with them.
                        (x - y).abs() <= 1e-9 * scale
                    }
                };
                // A met column's residual is rounding noise: compare it on the targets' scale.
                // The residual is the fit's optimum, whatever the sweeps below do.
                let r = desired[column * n..(column + 1) * n]
                    .iter()
                    .filter(|d| !d.re.is_nan())
                    .fold(one.residuals[column], |t, d| t.max(d.abs()));
                assert!(
                    close(one.residuals[column] * s, two.residuals[column], r * s),
                    "scale {s}"
                );
                if !bitwise && two.iterations != one.iterations {
                    // The conditioning sweeps stop on a threshold, which the rounded targets
                    // can cross at another sweep (here 26 against 19): both converged, K
                    // differs, the condition number is about the same.
                    assert!(one.converged && two.converged, "scale {s}");
                    assert!(
                        (two.condition_number - one.condition_number).abs()
                            <= 1e-3 * one.condition_number,
                        "scale {s}: condition number {} vs {}",
                        two.condition_number,
                        one.condition_number
                    );
                    continue;
                }
                for (x, y) in one.k.iter().zip(&two.k) {
                    assert!(
                        close(*x, *y, k_scale),
                        "scale {s}: {:?} vs {:?}",
                        one.k,
                        two.k
                    );
                }
                for i in 0..n {
                    let (x, y) = (
                        one.eigenvectors[i + column * n],
                        two.eigenvectors[i + column * n],
                    );
                    let v = x.abs() * s;
                    assert!(
                        close(x.re * s, y.re, v) && close(x.im * s, y.im, v),
                        "scale {s}: {x} vs {y}"
                    );
                }
            }
        }
        assert!(rounded > 50, "{rounded}");
    }

    #[test]
    fn robust_keeps_the_fit_and_never_conditions_worse() {
        let mut rng = Rng(0x2545_f491_4f6c_dd1d);
        let mut designer = Designer::new();
        let (mut better, mut total) = (0, 0);
        for _ in 0..150 {
            let n = 3 + rng.below(7);
            let m = 1 + rng.below(4.min(n - 1));
            let (a, b, lams) = random_system(&mut rng, n, m);
            let nan = Complex::new(f64::NAN, 0.0);
            let mut desired = vec![nan; n * n];
            for (j, lam) in lams.iter().enumerate() {
                if lam.im >= 0.0 && rng.next() < 0.5 {
                    desired[rng.below(n) + j * n] = Complex::new(1.0, 0.0);
                    if rng.next() < 0.5 {
                        desired[rng.below(n) + j * n] = Complex::new(0.0, 0.0);
                    }
                }
            }
            let run = |designer: &mut Designer, free| {
                designer.design(&Problem {
                    desired: Some(&desired),
                    free,
                    ..placement(n, m, &a, &b, &lams)
                })
            };
            let Ok(base) = run(&mut designer, Free::MinNorm) else {
                continue;
            };
            let robust = run(&mut designer, Free::Robust).unwrap();
            total += 1;
            assert!(
                robust.condition_number <= base.condition_number * (1.0 + 1e-9),
                "{} > {}",
                robust.condition_number,
                base.condition_number
            );
            assert!(
                // The same matrix, columns in another order: equal to ~eps * cond.
                (robust.initial_condition_number - base.condition_number).abs()
                    <= (1e-9 + 1e-15 * base.condition_number) * base.condition_number,
                "{} vs {}",
                robust.initial_condition_number,
                base.condition_number
            );
            for (r, b) in robust.residuals.iter().zip(&base.residuals) {
                assert!((r - b).abs() <= 1e-9 * b.max(1.0), "{r} vs {b}");
            }
            assert!(closed_loop_residual(&a, &b, n, m, &robust) < 1e-7 * robust.condition_number);
            better += usize::from(robust.condition_number < 0.9 * base.condition_number);
        }
        assert!(total > 100 && better > total / 4, "{better} of {total}");
    }

    #[test]
    fn achieved_eigenvalues_are_those_of_an_eigensolve_of_the_closed_loop() {
        // The first-order eigenvalues where their bound holds, an eigensolve where it does
        // not (exactly repeated values): both within a few eps * kappa_j * |A - B K| of what
        // the eigensolver finds for the same closed loop.
        let mut rng = Rng(0x2545_f491_4f6c_dd1d);
        let mut designer = Designer::new();
        let (mut checked, mut first_order) = (0, 0);
        for trial in 0..300 {
            let n = 2 + rng.below(7);
            let m = 1 + rng.below(3.min(n - 1));
            let (a, b, mut lams) = random_system(&mut rng, n, m);
            if trial % 3 == 0 && m >= 2 && lams[0].im == 0.0 && lams[1].im == 0.0 {
                lams[1] = lams[0];
            }
            let problem = placement(n, m, &a, &b, &lams);
            let Ok(d) = designer.design(&problem) else {
                continue;
            };
            let (closed, matched) = solved_closed_loop(&a, &b, n, m, &d, &lams);
            let scale = norm(&closed);
            // Which path the design took (its factors are still the designer's).
            first_order +=
                usize::from(designer.first_order_eigenvalues(&problem, &mut d.clone(), scale));
            for j in 0..n {
                let tol = 64.0 * f64::EPSILON * scale * d.eigenvalue_condition_numbers[j];
                assert!(
                    d.eigenvalues[j].dist(matched[j]) <= tol.max(1e-14 * scale),
                    "trial {trial}, eigenvalue {j}: {} against {} (kappa {})",
                    d.eigenvalues[j],
                    matched[j],
                    d.eigenvalue_condition_numbers[j]
                );
            }
            checked += 1;
        }
        assert!(checked > 200, "only {checked} designs");
        // Both paths ran: the repeated eigenvalues need the eigensolve.
        assert!(
            first_order > checked / 2 && first_order < checked,
            "{first_order} of {checked} first-order"
        );
    }

    #[test]
    fn a_pair_that_cannot_be_placed_in_double_precision_is_refused() {
        // A lone pair at 1e-10 on a plant of entries near 1e16: the imaginary parts of its
        // eigenvectors are about 1e-27 of their real parts, so the eigenvector matrix is
        // singular to working precision. The null space of the whole pencil, rounded at the
        // scale of A, had hidden this and produced a gain whose closed loop was far from the
        // request.
        let a = [
            -2.2805804913112684e16,
            -8.366341736091848e16,
            -4.532917582800317e16,
            -2.5225013081887964e16,
        ];
        let b = [-2.2485813984777625e-10, 1.1387261577566558e-11];
        let z = Complex::new(-8.589145337930585e-11, 1.0854930152398885e-11);
        let lams = [z, Complex::new(z.re, -z.im)];
        let problem = placement(2, 1, &a, &b, &lams);
        let e = Designer::new().design(&problem).unwrap_err();
        assert!(e.message.contains("singular"), "{}", e.message);
    }

    /// A gain that does not place its eigenvalues (here one entry of a good gain moved) is
    /// reported with the closed loop's eigenvalues, from an eigensolve (the first-order
    /// correction, with residuals as large as the eigenvalues, had reported -8.4e17 +/- 7.4e19j
    /// for a real loop), and warned about for each one.
    #[test]
    fn a_gain_that_does_not_place_is_reported_and_warned_about() {
        let mut rng = Rng(0x1234_5678_9abc_def1);
        let (a, b, lams) = random_system(&mut rng, 4, 1);
        let problem = placement(4, 1, &a, &b, &lams);
        let mut designer = Designer::new();
        let mut out = Design::default();
        designer.design_into(&problem, &mut out).unwrap();
        assert!(out.warnings.is_empty());
        out.k[0] += 1.0;
        designer.achieved_eigenvalues(&problem, &mut out).unwrap();
        designer.check_placement(&problem, &mut out);
        let (closed, matched) = solved_closed_loop(&a, &b, 4, 1, &out, &lams);
        for (got, want) in out.eigenvalues.iter().zip(&matched) {
            assert!(
                got.dist(*want) <= 1e-12 * norm(&closed),
                "{got} against {want}"
            );
        }
        assert!(out
            .warnings
            .iter()
            .any(|w| w.kind == WarningKind::NotPlaced && w.message.contains("is not placed")));
    }

    /// The accuracy of a placement does not depend on how large `B` is against `A`: the
    /// achievable `v` are computed without `B` (a null space of the whole pencil lost their
    /// accuracy in proportion to the ratio, either way: 1e-9 of an eigenvalue's sensitivity
    /// at a ratio of 1e8 or 1e-8).
    #[test]
    fn placement_accuracy_does_not_depend_on_the_scale_of_b() {
        let mut rng = Rng(0x853c_49e6_748f_ea9b);
        let mut designer = Designer::new();
        for _ in 0..60 {
            let n = 2 + rng.below(7);
            let m = 1 + rng.below(3.min(n));
            let (a, b0, lams) = random_system(&mut rng, n, m);
            for scale in [1e-8, 1.0, 1e8] {
                let b: Vec<f64> = b0.iter().map(|v| v * scale).collect();
                for free in [Free::MinNorm, Free::Robust] {
                    let problem = Problem {
                        free,
                        ..placement(n, m, &a, &b, &lams)
                    };
                    let d = designer.design(&problem).unwrap();
                    let (_, achieved) = solved_closed_loop(&a, &b, n, m, &d, &lams);
                    for ((got, want), kappa) in achieved
                        .iter()
                        .zip(&lams)
                        .zip(&d.eigenvalue_condition_numbers)
                    {
                        let error = got.dist(*want) / (kappa.max(1.0) * want.abs().max(1.0));
                        assert!(
                            error <= 1e-11,
                            "scale {scale}, {free:?}: {got} for {want} ({error:.1e})"
                        );
                    }
                }
            }
        }
    }

    /// A free complex pair whose subspace holds real vectors (every `v` for a square `B`)
    /// gets independent real and imaginary parts, though the farthest directions tie.
    #[test]
    fn a_free_pair_of_a_square_b_has_independent_parts() {
        let mut rng = Rng(0xda94_2042_e4dd_58b5);
        let mut designer = Designer::new();
        let z = Complex::new(-1.0, 1.0);
        let lams = [z, Complex::new(-1.0, -1.0)];
        let (zero, eye) = ([0.0; 4], [1.0, 0.0, 0.0, 1.0]);
        for method in [Method::Cls, Method::Projection] {
            let mut cases = vec![(zero.to_vec(), eye.to_vec())];
            for scale in [1.0, 1e8] {
                let a = (0..4).map(|_| rng.normal()).collect();
                cases.push((a, (0..4).map(|_| scale * rng.normal()).collect()));
            }
            for (a, b) in &cases {
                let problem = Problem {
                    method,
                    ..placement(2, 2, a, b, &lams)
                };
                let d = designer.design(&problem).unwrap();
                assert!(
                    d.condition_number < 10.0,
                    "{method:?}: condition number {:.3e}",
                    d.condition_number
                );
            }
        }
    }

    /// The sweep's gain-only design is the full design minus its report, to the bit, for
    /// every method and use of the freedom, with specifications that are met, not met and
    /// over-specified; and a designer switching between the two keeps no state across them.
    #[test]
    fn gain_only_design_is_the_full_design_to_the_bit() {
        let mut rng = Rng(0x2545_f491_4f6c_dd1d);
        let (mut full, mut lean) = (Designer::new(), Designer::new());
        let mut warned = 0;
        for trial in 0..120 {
            let n = 3 + rng.below(6);
            let m = 1 + rng.below(3.min(n - 1));
            let (a, b, lams) = random_system(&mut rng, n, m);
            let nan = Complex::new(f64::NAN, 0.0);
            let mut desired = vec![nan; n * n];
            for (j, lam) in lams.iter().enumerate() {
                if lam.im < 0.0 {
                    continue;
                }
                // Up to n specified entries: often more than the subspace can meet.
                for i in 0..n {
                    if rng.next() < 0.4 {
                        desired[i + j * n] = Complex::new(rng.normal(), 0.0);
                    }
                }
            }
            let method = if trial % 2 == 0 {
                Method::Cls
            } else {
                Method::Projection
            };
            let free = if trial % 3 == 0 {
                Free::Robust
            } else {
                Free::MinNorm
            };
            let problem = Problem {
                desired: Some(&desired),
                method,
                free,
                ..placement(n, m, &a, &b, &lams)
            };
            let expected = full.design(&problem);
            let mut got = Design::default();
            let result = lean.design_gain_into(&problem, &mut got);
            // Interleaved full designs on the lean designer must not see gain-only state.
            let again = lean.design(&problem);
            let (expected, again) = match (expected, again) {
                (Ok(e), Ok(g)) => (e, g),
                (Err(e), Err(g)) => {
                    assert_eq!(e.to_string(), g.to_string());
                    assert_eq!(e.to_string(), result.unwrap_err().to_string());
                    continue;
                }
                (e, g) => panic!("trial {trial}: {e:?} vs {g:?}"),
            };
            result.unwrap();
            warned += usize::from(!expected.warnings.is_empty());
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got.k), bits(&expected.k), "trial {trial}");
            assert_eq!(bits(&got.residuals), bits(&expected.residuals));
            assert_eq!(
                got.condition_number.to_bits(),
                expected.condition_number.to_bits()
            );
            assert_eq!(
                got.initial_condition_number.to_bits(),
                expected.initial_condition_number.to_bits()
            );
            assert_eq!(got.eigenvectors.len(), expected.eigenvectors.len());
            for (g, e) in got.eigenvectors.iter().zip(&expected.eigenvectors) {
                assert_eq!(
                    (g.re.to_bits(), g.im.to_bits()),
                    (e.re.to_bits(), e.im.to_bits())
                );
            }
            assert_eq!(
                (got.iterations, got.converged),
                (expected.iterations, expected.converged)
            );
            assert!(got.eigenvalues.is_empty() && got.warnings.is_empty());
            assert!(got.eigenvalue_condition_numbers.is_empty());
            assert_eq!(bits(&again.k), bits(&expected.k));
            assert_eq!(again.warnings, expected.warnings);
            assert_eq!(
                bits(&again.eigenvalue_condition_numbers),
                bits(&expected.eigenvalue_condition_numbers)
            );
        }
        assert!(
            warned > 10,
            "the specifications must exercise the warnings: {warned}"
        );
    }
}
