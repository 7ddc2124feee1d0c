//! Fixed-step classic RK4 for the closed loop `x' = A x + B u + G r`, `u = -K x`, optionally
//! with actuator saturation and a first-order actuator lag.
//!
//! Without saturation the loop is linear and time-invariant, and RK4 with references that are
//! linear inside each step collapses exactly (in exact arithmetic) to
//! `x_{k+1} = P x_k + G0 r(t_k+) + G1 r(t_k + h/2) + G2 r(t_{k+1}-)`, with `H = h (A - B K)`,
//! `P = I + H + H^2/2 + H^3/6 + H^4/24`, `G0 = h/6 (I + H + H^2/2 + H^3/4) G`,
//! `G1 = h/6 (4I + 2H + H^2/2) G` and `G2 = h/6 G`: one matrix-vector product per step
//! instead of four stages. With saturation the four-stage form is used. Both give the same
//! numbers up to rounding (tested). A sampled loop collapses too, limited or not: between
//! samples its plant runs open loop (`H = h A`, the integrator rows frozen) under the held
//! command, a constant input that RK4 integrates with the stage weights' sum
//! `h (I + H/2 + H^2/6 + H^3/24) B`.
//!
//! A lag `T_j u_j' = sat(u_cmd)_j - u_j` is integrated as extra states (applied input `u` in
//! the plant), so the lagged but unsaturated loop is still linear and collapses too.
//!
//! The step loops are generic over the state dimension: for up to 16 states they run on
//! nalgebra's stack-allocated const-generic matrices (unrolled products, no heap), beyond that
//! on dynamic ones. Nothing is allocated inside the step loop.

use nalgebra::allocator::Allocator;
use nalgebra::{Const, DMatrix, DVector, DefaultAllocator, Dim, Dyn, OMatrix, OVector};

use crate::antiwindup::{AntiWindup, Windup};
use crate::error::CoreError;
use crate::feedforward::{Feedforward, FeedforwardKind, RampPart};
use crate::metrics::MetricsAccumulator;
use crate::reference::GridReference;
use crate::sampled::{SampledController, Sampling};

/// Trajectory storage limit of one simulation.
pub const MAX_RECORDING_BYTES: u64 = 2 << 30;

/// Bytes of a recorded trajectory (`t`, `x`, `u`, `u_commanded`, `r`, `y`) of `n_steps` steps.
pub fn recording_bytes(n_steps: u64, n: u64, m: u64, p: u64) -> u64 {
    n_steps
        .saturating_add(1)
        .saturating_mul(1 + n + 2 * m + 2 * p)
        .saturating_mul(8)
}

/// How commanded inputs are limited before they reach the plant.
#[derive(Clone, Debug, PartialEq)]
pub enum Saturation {
    None,
    /// Per-input bounds.
    Box {
        lo: Vec<f64>,
        hi: Vec<f64>,
    },
    /// Actuator bounds through an allocation `u = P f` (`m x q`, column-major): the command is
    /// allocated with the minimum-norm `f = P^+ u`, each actuator clipped, and `u = P f` applied.
    Allocation {
        alloc: Vec<f64>,
        pinv: Vec<f64>,
        q: usize,
        lo: Vec<f64>,
        hi: Vec<f64>,
    },
}

impl Saturation {
    /// Allocation saturation from `P` (`m x q`, column-major) and actuator bounds.
    ///
    /// `P` must be finite with full row rank (`q >= m`, every input reachable). The
    /// minimum-norm allocation is then `P^+ = P^T (P P^T)^-1`, computed by a Cholesky
    /// factorisation: a direct method, so no input can make it iterate without end (an SVD
    /// would, on NaN).
    pub fn allocation(
        m: usize,
        alloc: Vec<f64>,
        lo: Vec<f64>,
        hi: Vec<f64>,
    ) -> Result<Self, CoreError> {
        let q = lo.len();
        if alloc.len() != m * q || hi.len() != q {
            return Err(CoreError::simulation(format!(
                "allocation matrix must be {m} x {q} (inputs x actuators) with {q} bounds"
            )));
        }
        if q < m {
            return Err(CoreError::simulation(format!(
                "the allocation matrix is {m} x {q}: {m} inputs need at least {m} actuators \
                 (one column per actuator)"
            )));
        }
        if alloc.iter().any(|v| !v.is_finite()) {
            return Err(CoreError::non_finite(
                crate::ErrorKind::Simulation,
                "the allocation matrix",
            ));
        }
        check_bounds(&lo, &hi, "actuator")?;
        let p = DMatrix::from_column_slice(m, q, &alloc);
        let rank_deficient = || {
            CoreError::simulation(
                "the allocation matrix must have full row rank (every input reachable by the \
                 actuators); check for an input no actuator drives",
            )
        };
        let gram = (&p * p.transpose()).cholesky().ok_or_else(rank_deficient)?;
        let pinv = p.transpose() * gram.inverse();
        if !pinv.iter().all(|v| v.is_finite())
            || (&p * &pinv - DMatrix::identity(m, m)).amax() > 1e-9
        {
            return Err(rank_deficient());
        }
        Ok(Saturation::Allocation {
            alloc,
            pinv: pinv.as_slice().to_vec(),
            q,
            lo,
            hi,
        })
    }

    pub fn boxed(lo: Vec<f64>, hi: Vec<f64>) -> Result<Self, CoreError> {
        check_bounds(&lo, &hi, "input")?;
        Ok(Saturation::Box { lo, hi })
    }

    /// `u = sat(cmd)`, marking which commands were changed. `scratch` holds `q` values.
    pub(crate) fn apply(
        &self,
        cmd: &[f64],
        u: &mut [f64],
        saturated: &mut [bool],
        scratch: &mut [f64],
    ) {
        match self {
            Saturation::None => {
                u.copy_from_slice(cmd);
                saturated.iter_mut().for_each(|s| *s = false);
            }
            Saturation::Box { lo, hi } => {
                for j in 0..cmd.len() {
                    u[j] = cmd[j].clamp(lo[j], hi[j]);
                    saturated[j] = u[j] != cmd[j];
                }
            }
            Saturation::Allocation {
                alloc,
                pinv,
                q,
                lo,
                hi,
            } => {
                let m = cmd.len();
                let mut clipped = false;
                for a in 0..*q {
                    let f: f64 = (0..m).map(|j| pinv[a + j * q] * cmd[j]).sum();
                    scratch[a] = f.clamp(lo[a], hi[a]);
                    clipped |= scratch[a] != f;
                }
                for j in 0..m {
                    u[j] = if clipped {
                        (0..*q).map(|a| alloc[j + a * m] * scratch[a]).sum()
                    } else {
                        cmd[j]
                    };
                    saturated[j] = clipped && (u[j] - cmd[j]).abs() > 1e-12 * cmd[j].abs().max(1.0);
                }
            }
        }
    }

    pub(crate) fn actuators(&self) -> usize {
        match self {
            Saturation::Allocation { q, .. } => *q,
            _ => 0,
        }
    }

    fn inputs(&self) -> Option<usize> {
        match self {
            Saturation::None => None,
            Saturation::Box { lo, .. } => Some(lo.len()),
            Saturation::Allocation { alloc, q, .. } => Some(alloc.len() / q.max(&1)),
        }
    }
}

fn check_bounds(lo: &[f64], hi: &[f64], what: &str) -> Result<(), CoreError> {
    if lo.len() != hi.len() {
        return Err(CoreError::simulation(format!(
            "{what} bounds: lower and upper differ in length"
        )));
    }
    for (j, (l, h)) in lo.iter().zip(hi).enumerate() {
        if l.is_nan() || h.is_nan() || l > h || *l > 0.0 || *h < 0.0 {
            return Err(CoreError::simulation(format!(
                "{what} {j}: bounds [{l}, {h}] must satisfy lower <= 0 <= upper (no NaN)"
            )));
        }
    }
    Ok(())
}

/// A closed loop to simulate (column-major matrices): plant `(A, B)`, reference entry `G`,
/// tracked outputs `E`, gain `K`, saturation, optional per-input lag time constants and
/// optional sampled control ([`crate::sampled`]; `None`: continuous `u = -K x`), optional
/// anti-windup ([`crate::antiwindup`]) and optional reference feedforward
/// ([`crate::feedforward`]: `u = -K x + F0 r + F1 r'`, `F0 r_s` on the reference's ramp
/// part, or the reference model's `F0 r_m + F1 v_f + N_u2 a` with the integrators on
/// `r - l`).
#[derive(Clone, Debug)]
pub struct ClosedLoop {
    pub n: usize,
    pub m: usize,
    pub p: usize,
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub g: Vec<f64>,
    pub e: Vec<f64>,
    pub k: Vec<f64>,
    pub saturation: Saturation,
    pub lag: Option<Vec<f64>>,
    pub sampling: Option<Sampling>,
    pub anti_windup: Option<AntiWindup>,
    pub feedforward: Option<Feedforward>,
}

impl ClosedLoop {
    pub fn validate(&self) -> Result<(), CoreError> {
        let (n, m, p) = (self.n, self.m, self.p);
        let shapes = [
            ("A", self.a.len(), n * n),
            ("B", self.b.len(), n * m),
            ("G", self.g.len(), n * p),
            ("E", self.e.len(), p * n),
            ("K", self.k.len(), m * n),
        ];
        for (name, got, want) in shapes {
            if got != want {
                return Err(CoreError::simulation(format!(
                    "{name} has {got} entries, expected {want} (n = {n} states, m = {m} inputs, p = {p} references)"
                )));
            }
        }
        for (name, v) in [
            ("A", &self.a),
            ("B", &self.b),
            ("G", &self.g),
            ("E", &self.e),
            ("K", &self.k),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(CoreError::non_finite(crate::ErrorKind::Simulation, name));
            }
        }
        if let Some(inputs) = self.saturation.inputs() {
            if inputs != m {
                return Err(CoreError::simulation(format!(
                    "saturation is for {inputs} inputs but the plant has {m}"
                )));
            }
        }
        if let Some(lag) = &self.lag {
            if lag.len() != m || lag.iter().any(|t| !(t.is_finite() && *t > 0.0)) {
                return Err(CoreError::simulation(format!(
                    "actuator lag needs {m} positive finite time constants"
                )));
            }
        }
        if let Some(s) = &self.sampling {
            s.validate(n)?;
        }
        if let Some(aw) = &self.anti_windup {
            aw.validate(n, self.sampling.is_some(), self.feedforward.is_some())?;
            if let Some(s) = self.sampling.as_ref().filter(|s| s.measured != aw.measured) {
                return Err(CoreError::simulation(format!(
                    "anti-windup splits {} plant states but the sampled controller measures {}",
                    aw.measured, s.measured
                )));
            }
        }
        if let Some(ff) = &self.feedforward {
            ff.validate(n, m, p)?;
        }
        Ok(())
    }

    /// Check that a run with step `h` can sample this loop (`h` divides `Ts`); the error
    /// has the caller's `kind`.
    pub fn check_step(&self, h: f64, kind: crate::ErrorKind) -> Result<(), CoreError> {
        match &self.sampling {
            Some(s) => s.steps_per_period(h, kind).map(|_| ()),
            None => Ok(()),
        }
    }

    /// Whether the loop is linear and time-invariant between grid points, so that its RK4
    /// step collapses to one matrix-vector product (see the module docs): a sampled loop
    /// (its plant runs open loop under the held command, whatever limited it at the
    /// sample), or continuous control without saturation and without a reference model.
    pub fn collapses(&self) -> bool {
        self.sampling.is_some()
            || (matches!(self.saturation, Saturation::None) && !self.follows_a_model())
    }

    /// Whether the feedforward follows a reference model, whose exponentials make the loop
    /// time-varying inside a step ([`crate::feedforward`]).
    pub fn follows_a_model(&self) -> bool {
        self.feedforward
            .as_ref()
            .is_some_and(|ff| matches!(ff.kind, FeedforwardKind::Model { .. }))
    }

    /// State dimension integrated (plant states plus lag states).
    pub fn dim(&self) -> usize {
        self.n + if self.lag.is_some() { self.m } else { 0 }
    }
}

/// Outcome of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunSummary {
    /// Grid samples written (`n_steps + 1` unless the run diverged).
    pub samples: usize,
    pub diverged: bool,
}

/// Where a run writes its trajectory (row-major, one row per grid sample).
pub struct Recording<'a> {
    pub x: &'a mut [f64],
    pub u: &'a mut [f64],
    pub u_commanded: &'a mut [f64],
}

/// Run options: step, initial state (`n`, plus lag states start at the applied input) and the
/// divergence limit on `max |x|`.
#[derive(Clone, Debug)]
pub struct RunOptions<'a> {
    pub x0: &'a [f64],
    pub divergence_limit: f64,
}

/// Simulate `cl` over the grid of `refs`; metrics go to `metrics`, the trajectory to `rec`.
pub fn simulate(
    cl: &ClosedLoop,
    refs: &GridReference,
    opts: &RunOptions,
    rec: Option<Recording>,
    metrics: &mut MetricsAccumulator,
) -> Result<RunSummary, CoreError> {
    let job = GridRun::new(cl, refs, opts, rec, cl.n, metrics)?;
    Ok(integrate(cl, refs.h, opts.x0, job))
}

/// The grid simulation: references sampled in advance, metrics streamed, optional recording.
pub(crate) struct GridRun<'a, 'r> {
    refs: &'a GridReference,
    limit: f64,
    rec: Option<Recording<'r>>,
    metrics: &'a mut MetricsAccumulator,
}

impl<'a, 'r> GridRun<'a, 'r> {
    /// Check a run of `cl` on `refs` from `opts.x0`, recording `recorded` states per sample.
    pub(crate) fn new(
        cl: &ClosedLoop,
        refs: &'a GridReference,
        opts: &RunOptions,
        rec: Option<Recording<'r>>,
        recorded: usize,
        metrics: &'a mut MetricsAccumulator,
    ) -> Result<Self, CoreError> {
        check_run(cl, refs, opts)?;
        if let Some(r) = &rec {
            let rows = refs.n_steps + 1;
            if r.x.len() < rows * recorded
                || r.u.len() < rows * cl.m
                || r.u_commanded.len() < rows * cl.m
            {
                return Err(CoreError::simulation(
                    "recording buffers too small for the grid",
                ));
            }
        }
        metrics.reset(&refs.shapes, cl.m, refs.h);
        Ok(GridRun {
            refs,
            limit: opts.divergence_limit,
            rec,
            metrics,
        })
    }
}

/// Check that `cl` can run on `refs` from `opts.x0` (what every grid run checks first).
pub(crate) fn check_run(
    cl: &ClosedLoop,
    refs: &GridReference,
    opts: &RunOptions,
) -> Result<(), CoreError> {
    cl.validate()?;
    if refs.p != cl.p {
        return Err(CoreError::simulation(format!(
            "{} reference signals for {} tracked outputs",
            refs.p, cl.p
        )));
    }
    if !(refs.h > 0.0 && refs.h.is_finite()) {
        return Err(CoreError::simulation(format!(
            "dt must be positive and finite, got {}",
            refs.h
        )));
    }
    cl.check_step(refs.h, crate::ErrorKind::Simulation)?;
    if opts.x0.len() != cl.n || opts.x0.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::simulation(format!(
            "x0 must hold {} finite values",
            cl.n
        )));
    }
    Ok(())
}

type Collapsed<D> = (OMatrix<f64, D, D>, Vec<OVector<f64, D>>);

/// A `rows x cols` matrix holding the column-major `src_rows x src_cols` block `src` in its
/// top-left corner (the lag states, if any, are the extra rows/columns).
fn embed<R: Dim, C: Dim>(
    rows: R,
    cols: C,
    src: &[f64],
    src_rows: usize,
    src_cols: usize,
) -> OMatrix<f64, R, C>
where
    DefaultAllocator: Allocator<R, C>,
{
    OMatrix::from_fn_generic(rows, cols, |i, j| {
        if i < src_rows && j < src_cols {
            src[i + j * src_rows]
        } else {
            0.0
        }
    })
}

fn columns<D: Dim>(m: &OMatrix<f64, D, Dyn>) -> Vec<OVector<f64, D>>
where
    DefaultAllocator: Allocator<D, Dyn> + Allocator<D>,
{
    m.column_iter().map(|c| c.into_owned()).collect()
}

/// `out[j] = scale * rows[j] . z`
#[inline]
fn mul_rows<D: Dim>(rows: &[OVector<f64, D>], z: &OVector<f64, D>, scale: f64, out: &mut [f64])
where
    DefaultAllocator: Allocator<D>,
{
    for (o, r) in out.iter_mut().zip(rows) {
        *o = scale * r.dot(z);
    }
}

/// `out += sum_c coef[c] * cols[c]`
#[inline]
fn add_cols<D: Dim>(cols: &[OVector<f64, D>], coef: &[f64], out: &mut OVector<f64, D>)
where
    DefaultAllocator: Allocator<D>,
{
    for (c, &a) in cols.iter().zip(coef) {
        out.axpy(a, c, 1.0);
    }
}

/// The storage the kernel needs for state dimension `D` (stack for `Const`, heap for `Dyn`).
pub(crate) trait KernelAlloc<D: Dim>:
    Allocator<D, D> + Allocator<D, Dyn> + Allocator<Dyn, D> + Allocator<D> + Allocator<Dyn>
{
}

impl<D: Dim, T> KernelAlloc<D> for T where
    T: Allocator<D, D> + Allocator<D, Dyn> + Allocator<Dyn, D> + Allocator<D> + Allocator<Dyn>
{
}

/// The loop in integrated coordinates `z = [x; u_lag]`: `z' = Az z + Bz sat(-Kz z) + Gz r`.
pub(crate) struct Kernel<D: Dim>
where
    DefaultAllocator: KernelAlloc<D>,
{
    pub(crate) az: OMatrix<f64, D, D>,
    // The thin matrices (m or p columns/rows) are kept as lists of D-vectors: their products
    // are then unrolled fixed-size dots and axpys instead of dynamic-dimension gemvs.
    pub(crate) b_cols: Vec<OVector<f64, D>>,
    pub(crate) k_rows: Vec<OVector<f64, D>>,
    pub(crate) g_cols: Vec<OVector<f64, D>>,
    pub(crate) e_rows: Vec<OVector<f64, D>>,
    /// When every output is a single state (the usual `E`), its index: a copy, not a dot.
    pub(crate) e_select: Option<Vec<usize>>,
    /// Collapsed LTI form `(P, [G0 G1 G2 G3 G4])` of a continuous loop without saturation
    /// (`G3`, the reference rate's column block, only with feedforward; `G4`, the ramp
    /// part's at the step's start, only with the ramp law), or `(P, [G0 G1 G2 Gu])` of a
    /// sampled loop (`P` and `G` of the open loop, `Gu` the held command's columns).
    pub(crate) lti: Option<Collapsed<D>>,
    dim: D,
}

impl<D: Dim> Kernel<D>
where
    DefaultAllocator: KernelAlloc<D>,
{
    fn new(cl: &ClosedLoop, h: f64, dim: D) -> Self {
        let (n, m, p) = (cl.n, cl.m, cl.p);
        let lag = cl.lag.as_deref();
        // A sampled controller updates its integrators itself: between samples their rows
        // are frozen.
        let frozen = |i: usize| {
            cl.sampling
                .as_ref()
                .is_some_and(|s| i >= s.measured && i < n)
        };
        // Plant block; with a lag the plant is driven by the lag states and the lag states by
        // the saturated command.
        let az =
            OMatrix::<f64, D, D>::from_fn_generic(dim, dim, |i, j| match (i < n, j < n, lag) {
                _ if frozen(i) => 0.0,
                (true, true, _) => cl.a[i + j * n],
                (true, false, Some(_)) => cl.b[i + (j - n) * n],
                (false, false, Some(t)) if i == j => -1.0 / t[i - n],
                _ => 0.0,
            });
        let bz = OMatrix::<f64, D, Dyn>::from_fn_generic(dim, Dyn(m), |i, j| match lag {
            _ if frozen(i) => 0.0,
            None => cl.b[i + j * n],
            Some(t) => {
                if i >= n && i - n == j {
                    1.0 / t[j]
                } else {
                    0.0
                }
            }
        });
        let kz = embed(Dyn(m), dim, &cl.k, m, n);
        let mut gz = embed(dim, Dyn(p), &cl.g, n, p);
        for i in (0..n).filter(|&i| frozen(i)) {
            gz.row_mut(i).fill(0.0);
        }
        let ez = embed(Dyn(p), dim, &cl.e, p, n);
        let sampled = cl.sampling.is_some();
        let lti = cl.collapses().then(|| {
            // A sampled loop's plant runs open loop between samples, the held command a
            // constant input (its integrator rows are frozen: rows of zeros).
            let hm = if sampled {
                &az * h
            } else {
                (&az - &bz * &kz) * h
            };
            let h2 = &hm * &hm;
            let h3 = &h2 * &hm;
            let h4 = &h3 * &hm;
            let eye = OMatrix::<f64, D, D>::identity_generic(dim, dim);
            let pm = &eye + &hm + &h2 * 0.5 + &h3 * (1.0 / 6.0) + &h4 * (1.0 / 24.0);
            let c = h / 6.0;
            let m0 = &eye + &hm + &h2 * 0.5 + &h3 * 0.25;
            let m1 = &eye * 4.0 + &hm * 2.0 + &h2 * 0.5;
            let gall = match &cl.feedforward {
                // The held command is constant over the step: RK4 integrates it with the
                // stage weights' sum `h (I + H/2 + H^2/6 + H^3/24)`, a column per input
                // after `G0 G1 G2` (the feedforward is in the command).
                _ if sampled => {
                    let sum = &eye + &hm * 0.5 + &h2 * (1.0 / 6.0) + &h3 * (1.0 / 24.0);
                    [&m0 * &gz * c, &m1 * &gz * c, &gz * c, &sum * &bz * h]
                        .iter()
                        .flat_map(columns)
                        .collect()
                }
                None => [&m0 * &gz * c, &m1 * &gz * c, &gz * c]
                    .iter()
                    .flat_map(columns)
                    .collect(),
                Some(ff) => {
                    // The command's `F0 r` is a reference entry `Bz F0` beside `Gz`; `F1 r'`
                    // is constant over the step, so RK4 integrates it with the stage
                    // weights' sum `h (I + H/2 + H^2/6 + H^3/24)`.
                    let f0 = OMatrix::<f64, Dyn, Dyn>::from_column_slice(m, p, &ff.f0);
                    let f1 = OMatrix::<f64, Dyn, Dyn>::from_column_slice(m, p, &ff.f1);
                    let bf0 = &bz * f0;
                    let sum = &eye + &hm * 0.5 + &h2 * (1.0 / 6.0) + &h3 * (1.0 / 24.0);
                    let g3 = &sum * (&bz * f1) * h;
                    let blocks = match ff.kind {
                        FeedforwardKind::Full => {
                            let gf = &gz + &bf0;
                            vec![&m0 * &gf * c, &m1 * &gf * c, &gf * c, g3]
                        }
                        // `F0` acts on `r_s0 + tau v` instead: the weights `G0/c`, `G1/c`,
                        // `G2/c` of the stages at tau = 0, h/2 and h give `r_s0` their sum,
                        // `h sum` again, and `v` the weights times tau,
                        // `c h (m1/2 + I)`.
                        // A continuous model law does not collapse (`ClosedLoop::collapses`).
                        FeedforwardKind::Ramp | FeedforwardKind::Model { .. } => vec![
                            &m0 * &gz * c,
                            &m1 * &gz * c,
                            &gz * c,
                            g3 + (&m1 * 0.5 + &eye) * &bf0 * (c * h),
                            &sum * &bf0 * h,
                        ],
                    };
                    blocks.iter().flat_map(columns).collect()
                }
            };
            (pm, gall)
        });
        Self {
            az,
            b_cols: columns(&bz),
            k_rows: columns(&kz.transpose()),
            g_cols: columns(&gz),
            e_rows: columns(&ez.transpose()),
            e_select: (0..p)
                .map(|i| {
                    let row: Vec<f64> = (0..n).map(|j| cl.e[i + j * p]).collect();
                    let ones: Vec<usize> = (0..n).filter(|&j| row[j] == 1.0).collect();
                    let zeros = row.iter().filter(|&&v| v == 0.0).count();
                    (ones.len() == 1 && zeros == n - 1).then(|| ones[0])
                })
                .collect(),
            lti,
            dim,
        }
    }
}

/// A closed loop being integrated: the kernel's matrices and the run's working vectors.
/// Callers drive it step by step, so the grid simulation and the bottom-following loop
/// (whose references are computed online) share one integrator.
pub(crate) struct Stepper<'a, D: Dim>
where
    DefaultAllocator: KernelAlloc<D>,
{
    kernel: &'a Kernel<D>,
    cl: &'a ClosedLoop,
    z: OVector<f64, D>,
    z_next: OVector<f64, D>,
    stage: OVector<f64, D>,
    acc: OVector<f64, D>,
    u_cmd: DVector<f64>,
    u_sat: DVector<f64>,
    saturated: Vec<bool>,
    y: DVector<f64>,
    r: DVector<f64>,
    /// The reference rate `r'` of the current step (feedforward).
    rate: DVector<f64>,
    /// The reference the feedforward's `F0` acts on.
    ramp: RampPart,
    scratch: Vec<f64>,
    /// The sampled controller, whose command `u_cmd`, `u_sat` hold between samples.
    sampled: Option<SampledController>,
    /// Continuous anti-windup (a sampled controller applies its own).
    windup: Option<Windup>,
    /// Whether `observe` left the command (`u_cmd`, `u_sat`, `saturated`) and the
    /// feedforward's stage values of a four-stage loop at `z`, `r` and `rate`, untouched
    /// since: a step's first stage is at that state and reference and reuses them.
    fresh: bool,
}

impl<'a, D: Dim> Stepper<'a, D>
where
    DefaultAllocator: KernelAlloc<D>,
{
    /// Start at plant state `x0` (length `n`); lag states start at the applied input. A
    /// sampled loop's period is checked against `h` by the run's setup.
    fn new(kernel: &'a Kernel<D>, cl: &'a ClosedLoop, h: f64, x0: &[f64]) -> Self {
        let (n, m, p) = (cl.n, cl.m, cl.p);
        let z = OVector::<f64, D>::zeros_generic(kernel.dim, Const::<1>);
        let mut s = Stepper {
            kernel,
            cl,
            z_next: z.clone(),
            stage: z.clone(),
            acc: z.clone(),
            z,
            u_cmd: DVector::zeros(m),
            u_sat: DVector::zeros(m),
            saturated: vec![false; m],
            y: DVector::zeros(p),
            r: DVector::zeros(p),
            rate: DVector::zeros(p),
            ramp: RampPart::of(cl),
            scratch: vec![0.0; cl.saturation.actuators()],
            sampled: cl
                .sampling
                .as_ref()
                .map(|smp| SampledController::new(cl, smp, h, x0, &vec![0.0; m])),
            windup: cl.sampling.is_none().then(|| Windup::of(cl)).flatten(),
            fresh: false,
        };
        for i in 0..n {
            s.z[i] = x0[i];
        }
        if cl.lag.is_some() {
            mul_rows(&kernel.k_rows, &s.z, -1.0, s.u_cmd.as_mut_slice());
            cl.saturation.apply(
                s.u_cmd.as_slice(),
                s.u_sat.as_mut_slice(),
                &mut s.saturated,
                &mut s.scratch,
            );
            for j in 0..m {
                s.z[n + j] = s.u_sat[j];
            }
        }
        s
    }

    /// `acc = Az stage + Bz sat(-Kz stage + F0 r + F1 r') + Gz r` at `tau` into the step of
    /// a continuous loop (the model law: its command, and `-G_i l` on the integrator rows),
    /// with the command already at `stage` if `commanded`.
    fn deriv(&mut self, tau: f64, commanded: bool) {
        let k = self.kernel;
        debug_assert!(self.sampled.is_none(), "a sampled loop collapses");
        if !commanded {
            mul_rows(&k.k_rows, &self.stage, -1.0, self.u_cmd.as_mut_slice());
            if let Some(ff) = &self.cl.feedforward {
                self.ramp.add(
                    ff,
                    self.r.as_slice(),
                    tau,
                    self.rate.as_slice(),
                    self.u_cmd.as_mut_slice(),
                );
            }
            self.cl.saturation.apply(
                self.u_cmd.as_slice(),
                self.u_sat.as_mut_slice(),
                &mut self.saturated,
                &mut self.scratch,
            );
        }
        self.acc.gemv(1.0, &k.az, &self.stage, 0.0);
        add_cols(&k.b_cols, self.u_sat.as_slice(), &mut self.acc);
        add_cols(&k.g_cols, self.r.as_slice(), &mut self.acc);
        if let Some(ff) = &self.cl.feedforward {
            let (cl, nb) = (self.cl, ff.measured);
            let rates = &mut self.acc.as_mut_slice()[nb..cl.n];
            self.ramp.correct_integrators(&cl.g, cl.n, nb, rates);
        }
        if let (Some(w), Some(aw)) = (&self.windup, &self.cl.anti_windup) {
            let rates = &mut self.acc.as_mut_slice()[aw.measured..self.cl.n];
            w.add(self.u_cmd.as_slice(), self.u_sat.as_slice(), rates);
        }
    }

    /// Take the sampled controller's sample at the current state and reference `r` if it is
    /// due.
    fn sample(&mut self, r: &[f64]) {
        if let Some(c) = self.sampled.as_mut() {
            c.sample(
                self.cl,
                self.z.as_slice(),
                &mut self.ramp,
                r,
                self.rate.as_slice(),
                self.u_cmd.as_mut_slice(),
                self.u_sat.as_mut_slice(),
                &mut self.saturated,
                &mut self.scratch,
            );
        }
    }
}

/// Whether two vectors hold the same values to the bit (`-0.0` is not `0.0`).
#[inline]
pub(crate) fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Step `a` after an `observe` (sometimes one with other references since) and `b` without
/// one, then both without an observation between steps at constant references; their states
/// and applied inputs must agree to the bit. Returns whether `a` ever clipped its command. The
/// check of a stepper's reuse of the observed command in a step's first stage.
#[cfg(test)]
pub(crate) fn check_observed_reuse(a: &mut impl Step, b: &mut impl Step, what: &str) -> bool {
    let (h, rate) = (0.01, [0.3]);
    let mut clipped = false;
    for k in 0..200 {
        let r = [rate[0] * h * k as f64];
        let (rh, r1) = ([r[0] + 0.5 * h * rate[0]], [r[0] + h * rate[0]]);
        a.observe(&r, &rate);
        clipped |= a.saturated()[0];
        if k % 3 == 0 {
            a.observe(&[r[0] - 1.0], &rate);
        } else if k % 3 == 1 {
            a.observe(&r, &[rate[0] + 1.0]);
        }
        let ok = a.step(h, [&r, &rh, &r1], &rate, 1e10);
        assert_eq!(
            ok,
            b.step(h, [&r, &rh, &r1], &rate, 1e10),
            "{what}, step {k}"
        );
        assert_eq!(a.recorded(), b.recorded(), "{what}, step {k}");
        assert_eq!(a.applied(), b.applied(), "{what}, step {k}");
    }
    // The next step's start is the last one's end, but the command there was not observed.
    let (r, still) = ([0.6], [0.0]);
    a.observe(&r, &still);
    b.observe(&r, &still);
    for k in 0..50 {
        a.step(h, [&r, &r, &r], &still, 1e10);
        b.observe(&r, &still);
        b.step(h, [&r, &r, &r], &still, 1e10);
        assert_eq!(a.recorded(), b.recorded(), "{what}, unobserved step {k}");
        assert_eq!(a.applied(), b.applied(), "{what}, unobserved step {k}");
    }
    clipped
}

/// Classic RK4's stages `(c_s, b_s, r(t + c_s h))`: stage `s` evaluates `f` at
/// `z + c_s h k_{s-1}` (at `z` for the first) and adds `b_s k_s`; the step is then
/// `z + h/6 sum_s b_s k_s`. References are linear inside a step, so the middle ones are equal.
#[inline(always)]
pub(crate) fn rk4_stages<'r>(
    r0: &'r [f64],
    rh: &'r [f64],
    r1: &'r [f64],
) -> [(f64, f64, &'r [f64]); 4] {
    [
        (0.0, 1.0, r0),
        (0.5, 2.0, rh),
        (0.5, 2.0, rh),
        (1.0, 1.0, r1),
    ]
}

/// A closed loop advanced step by step. The grid simulation and the bottom-following loop
/// (whose references are computed online) are written once against it; the linear kernel
/// ([`Stepper`]) and the truth-model loop ([`crate::truth`]) implement it.
pub(crate) trait Step {
    /// Evaluate the commanded and applied inputs and the tracked outputs at the current state,
    /// with the reference `r` and the rate `rate` of the step that starts here.
    fn observe(&mut self, r: &[f64], rate: &[f64]);
    /// Bring [`state`](Self::state) and [`plant_value`](Self::plant_value) to the current
    /// state without a command (a caller that computes the references from the state, then
    /// observes with them).
    fn read_state(&mut self) {}
    /// The controller's state (plant deviations, then integrators), as `K` multiplies it.
    fn state(&self) -> &[f64];
    /// The state written to a recording (the truth model records its own physical state).
    fn recorded(&self) -> &[f64] {
        self.state()
    }
    /// Applied input at the last [`observe`](Self::observe).
    fn applied(&self) -> &[f64];
    fn commanded(&self) -> &[f64];
    fn saturated(&self) -> &[bool];
    fn outputs(&self) -> &[f64];
    fn inputs(&self) -> usize;
    fn references(&self) -> usize;
    /// One RK4 step of length `h` with references `r0`, `rh`, `r1` at its start, middle and
    /// end and the reference rate `rate` over it (the feedforward's `r'`: `(r1 - r0) / h` on
    /// a grid); returns `false` if the new state is NaN or beyond `limit`.
    fn step(&mut self, h: f64, refs: [&[f64]; 3], rate: &[f64], limit: f64) -> bool;
    /// The physical value of the controller's plant state `i`: a truth model's own
    /// (absolute) state; the linear kernel's states are already the plant's coordinates.
    fn plant_value(&self, i: usize) -> f64 {
        self.state()[i]
    }
    /// The along-track position when the integrated model has it as a state (exact
    /// kinematics); `None` leaves it to the caller.
    fn along_track(&self) -> Option<f64> {
        None
    }
}

impl<D: Dim> Step for Stepper<'_, D>
where
    DefaultAllocator: KernelAlloc<D>,
{
    #[inline(always)]
    fn observe(&mut self, r: &[f64], rate: &[f64]) {
        let k = self.kernel;
        if self.cl.feedforward.is_some() {
            self.rate.as_mut_slice().copy_from_slice(rate);
            self.ramp.begin(r);
        }
        if self.sampled.is_some() {
            self.sample(r);
        } else {
            mul_rows(&k.k_rows, &self.z, -1.0, self.u_cmd.as_mut_slice());
            if let Some(ff) = &self.cl.feedforward {
                self.ramp.add(ff, r, 0.0, rate, self.u_cmd.as_mut_slice());
            }
        }
        if k.lti.is_none() {
            self.cl.saturation.apply(
                self.u_cmd.as_slice(),
                self.u_sat.as_mut_slice(),
                &mut self.saturated,
                &mut self.scratch,
            );
            // The four-stage step's first stage is at this state and reference.
            self.fresh = self.sampled.is_none();
            self.r.as_mut_slice().copy_from_slice(r);
            self.rate.as_mut_slice().copy_from_slice(rate);
        }
        match &k.e_select {
            Some(idx) => self
                .y
                .iter_mut()
                .zip(idx)
                .for_each(|(yj, &i)| *yj = self.z[i]),
            None => mul_rows(&k.e_rows, &self.z, 1.0, self.y.as_mut_slice()),
        }
    }

    #[inline]
    fn state(&self) -> &[f64] {
        &self.z.as_slice()[..self.cl.n]
    }

    #[inline]
    fn applied(&self) -> &[f64] {
        let (n, m) = (self.cl.n, self.cl.m);
        if self.cl.lag.is_some() {
            &self.z.as_slice()[n..n + m]
        } else if self.kernel.lti.is_none() || self.sampled.is_some() {
            self.u_sat.as_slice()
        } else {
            // Without saturation nothing is ever clipped (`saturated` stays false).
            self.u_cmd.as_slice()
        }
    }

    fn inputs(&self) -> usize {
        self.cl.m
    }

    fn references(&self) -> usize {
        self.cl.p
    }

    #[inline]
    fn commanded(&self) -> &[f64] {
        self.u_cmd.as_slice()
    }

    #[inline]
    fn saturated(&self) -> &[bool] {
        &self.saturated
    }

    #[inline]
    fn outputs(&self) -> &[f64] {
        self.y.as_slice()
    }

    #[inline(always)]
    fn step(&mut self, h: f64, refs: [&[f64]; 3], rate: &[f64], limit: f64) -> bool {
        let [r0, rh, r1] = refs;
        let k = self.kernel;
        let p = self.cl.p;
        // Unless the references changed since `observe`, its command is the first stage's
        // (computed again, it is the same to the bit).
        let observed = std::mem::take(&mut self.fresh)
            && same_bits(self.r.as_slice(), r0)
            && same_bits(self.rate.as_slice(), rate);
        if self.cl.feedforward.is_some() {
            self.rate.as_mut_slice().copy_from_slice(rate);
            self.ramp.begin(r0);
        }
        self.sample(r0);
        match &k.lti {
            Some((pm, gall)) => {
                self.z_next.gemv(1.0, pm, &self.z, 0.0);
                add_cols(&gall[..p], r0, &mut self.z_next);
                add_cols(&gall[p..2 * p], rh, &mut self.z_next);
                add_cols(&gall[2 * p..3 * p], r1, &mut self.z_next);
                if self.sampled.is_some() {
                    add_cols(&gall[3 * p..], self.u_sat.as_slice(), &mut self.z_next);
                } else {
                    add_cols(&gall[3 * p..], rate, &mut self.z_next);
                    if self.ramp.is_ramp() {
                        add_cols(&gall[4 * p..], self.ramp.begin(r0), &mut self.z_next);
                    }
                }
            }
            None => {
                self.z_next.fill(0.0);
                for (s, (c, b, rs)) in rk4_stages(r0, rh, r1).into_iter().enumerate() {
                    self.stage.copy_from(&self.z);
                    if s > 0 {
                        self.stage.axpy(c * h, &self.acc, 1.0);
                    }
                    self.r.as_mut_slice().copy_from_slice(rs);
                    self.deriv(c * h, s == 0 && observed);
                    self.z_next.axpy(b, &self.acc, 1.0);
                }
                self.z_next.axpy(1.0, &self.z, h / 6.0);
            }
        }
        std::mem::swap(&mut self.z, &mut self.z_next);
        self.ramp.end_step(h, rate);
        if let Some(c) = self.sampled.as_mut() {
            let lag = self.ramp.lag();
            if let Some(xi) = c.tick(
                self.cl,
                r0,
                lag,
                self.u_cmd.as_slice(),
                self.u_sat.as_slice(),
            ) {
                let n = self.cl.n;
                self.z.as_mut_slice()[n - xi.len()..n].copy_from_slice(xi);
            }
        }
        // Branch-free so that it vectorises; NaN fails the comparison.
        let mut finite = true;
        for v in self.z.iter() {
            finite &= v.abs() <= limit;
        }
        finite
    }
}

/// Work run on a [`Stepper`] of whatever state dimension the loop has: the state dimension
/// is a type parameter, so the dispatch to const-generic kernels goes through this trait.
pub(crate) trait Integration {
    type Output;
    fn integrate<D: Dim>(self, stepper: Stepper<'_, D>) -> Self::Output
    where
        DefaultAllocator: KernelAlloc<D>;
}

/// Work on the [`Kernel`] of a loop, whatever its state dimension (see [`Integration`]).
pub(crate) trait KernelJob {
    type Output;
    fn run<D: Dim>(self, kernel: &Kernel<D>) -> Self::Output
    where
        DefaultAllocator: KernelAlloc<D>;
}

/// Build the kernel of `cl` for step `h` (stack-allocated for up to 16 integrated states)
/// and hand it to `job`. `cl` must be validated.
pub(crate) fn with_kernel<J: KernelJob>(cl: &ClosedLoop, h: f64, job: J) -> J::Output {
    macro_rules! dispatch {
        ($($d:literal)*) => {
            match cl.dim() {
                $($d => job.run(&Kernel::<Const<$d>>::new(cl, h, Const::<$d>)),)*
                d => job.run(&Kernel::<Dyn>::new(cl, h, Dyn(d))),
            }
        };
    }
    dispatch!(1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
}

/// Hand a stepper of `cl` for step `h` starting at `x0` to `job`. `cl` must be validated.
pub(crate) fn integrate<I: Integration>(cl: &ClosedLoop, h: f64, x0: &[f64], job: I) -> I::Output {
    struct Fly<'a, I> {
        cl: &'a ClosedLoop,
        h: f64,
        x0: &'a [f64],
        job: I,
    }
    impl<I: Integration> KernelJob for Fly<'_, I> {
        type Output = I::Output;
        fn run<D: Dim>(self, kernel: &Kernel<D>) -> I::Output
        where
            DefaultAllocator: KernelAlloc<D>,
        {
            self.job
                .integrate(Stepper::new(kernel, self.cl, self.h, self.x0))
        }
    }
    with_kernel(cl, h, Fly { cl, h, x0, job })
}

impl Integration for GridRun<'_, '_> {
    type Output = RunSummary;

    fn integrate<D: Dim>(self, s: Stepper<'_, D>) -> RunSummary
    where
        DefaultAllocator: KernelAlloc<D>,
    {
        self.run(s)
    }
}

impl GridRun<'_, '_> {
    pub(crate) fn run<S: Step>(mut self, mut s: S) -> RunSummary {
        let refs = self.refs;
        let (m, p) = (s.inputs(), s.references());
        for k in 0..=refs.n_steps {
            let r_k = &refs.start[k * p..(k + 1) * p];
            let rate = refs.rate_at(k);
            s.observe(r_k, rate);
            self.metrics
                .push(k, s.outputs(), r_k, s.applied(), s.saturated());
            if let Some(rec) = self.rec.as_mut() {
                let x = s.recorded();
                let n = x.len();
                rec.x[k * n..(k + 1) * n].copy_from_slice(x);
                rec.u[k * m..(k + 1) * m].copy_from_slice(s.applied());
                rec.u_commanded[k * m..(k + 1) * m].copy_from_slice(s.commanded());
            }
            if k == refs.n_steps {
                break;
            }
            let ok = s.step(
                refs.h,
                [
                    r_k,
                    &refs.mid[k * p..(k + 1) * p],
                    &refs.end[k * p..(k + 1) * p],
                ],
                rate,
                self.limit,
            );
            if !ok {
                return RunSummary {
                    samples: k + 1,
                    diverged: true,
                };
            }
        }
        RunSummary {
            samples: refs.n_steps + 1,
            diverged: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::antiwindup::{AntiWindup, Law};
    use crate::feedforward::{Feedforward, FeedforwardKind};
    use crate::metrics::Metrics;
    use crate::reference::Signal;
    use crate::ErrorKind;

    #[test]
    fn a_four_stage_step_after_observe_is_the_step_without_it_to_the_bit() {
        // Clipped, with and without a lag, with anti-windup and each feedforward law.
        struct Check<'a>(&'a ClosedLoop, String);
        impl KernelJob for Check<'_> {
            type Output = ();
            fn run<D: Dim>(self, kernel: &Kernel<D>)
            where
                DefaultAllocator: KernelAlloc<D>,
            {
                assert!(kernel.lti.is_none(), "{}: the four-stage step", self.1);
                let x0 = [-0.5, 0.2, 0.05];
                let mut a = Stepper::new(kernel, self.0, 0.01, &x0);
                let mut b = Stepper::new(kernel, self.0, 0.01, &x0);
                assert!(check_observed_reuse(&mut a, &mut b, &self.1), "{}", self.1);
            }
        }
        let laws = [
            FeedforwardKind::Full,
            FeedforwardKind::Ramp,
            FeedforwardKind::Model { tau: 0.05 },
        ];
        for lag in [None, Some(vec![0.05])] {
            for kind in laws {
                let plain = tracking_loop(Saturation::None);
                let ff = Feedforward::new(&plain, 2, ErrorKind::Simulation).unwrap();
                let cl = ClosedLoop {
                    lag: lag.clone(),
                    anti_windup: Some(AntiWindup {
                        law: Law::BackCalculation { gain: 4.0 },
                        measured: 2,
                    }),
                    feedforward: Some(ff.with_kind(kind)),
                    ..tracking_loop(Saturation::boxed(vec![-3.0], vec![0.6]).unwrap())
                };
                with_kernel(&cl, 0.01, Check(&cl, format!("{kind:?}, lag {lag:?}")));
            }
        }
    }

    /// Double integrator with an integrator on x0: states [x0, x1, xi], u = -K x.
    fn tracking_loop(saturation: Saturation) -> ClosedLoop {
        // x0' = x1, x1' = u, xi' = r - x0.
        let a = vec![0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        ClosedLoop {
            n: 3,
            m: 1,
            p: 1,
            a,
            b: vec![0.0, 1.0, 0.0],
            g: vec![0.0, 0.0, 1.0],
            e: vec![1.0, 0.0, 0.0],
            // Poles at -1, -2, -3: s^3 + 6 s^2 + 11 s + 6 -> K = [11, 6, -6].
            k: vec![11.0, 6.0, -6.0],
            saturation,
            lag: None,
            sampling: None,
            anti_windup: None,
            feedforward: None,
        }
    }

    fn run(cl: &ClosedLoop, h: f64, n_steps: usize) -> (Vec<f64>, Metrics) {
        let step = Signal::new(vec![1.0], vec![0.0], vec![1.0], 0.0).unwrap();
        let (refs, _) = GridReference::sample(&[step], h, n_steps);
        let rows = n_steps + 1;
        let (mut x, mut u, mut uc) = (
            vec![0.0; rows * cl.n],
            vec![0.0; rows * cl.m],
            vec![0.0; rows * cl.m],
        );
        let mut acc = MetricsAccumulator::default();
        let opts = RunOptions {
            x0: &[0.0; 3],
            divergence_limit: 1e10,
        };
        let s = simulate(
            cl,
            &refs,
            &opts,
            Some(Recording {
                x: &mut x,
                u: &mut u,
                u_commanded: &mut uc,
            }),
            &mut acc,
        )
        .unwrap();
        assert_eq!(s.samples, rows);
        let mut m = Metrics::default();
        acc.finish(&mut m);
        (x, m)
    }

    #[test]
    fn a_sampled_loop_collapses_to_rk4_under_its_held_command() {
        // Limits that clip, a period of 5 steps: the collapsed step is RK4's four stages of
        // x0' = x1, x1' = u_k with the held, clipped u_k, the integrator frozen between
        // samples and advanced by forward Euler at them.
        let mut cl = tracking_loop(Saturation::boxed(vec![-0.5], vec![0.5]).unwrap());
        let (h, per) = (0.01, 5);
        cl.sampling = Some(Sampling {
            period: h * per as f64,
            delay: 0,
            measured: 2,
        });
        assert!(cl.collapses());
        let (x, _) = run(&cl, h, 400);
        let (mut z, mut u, mut xi_next, mut clipped) = ([0.0f64; 3], 0.0, 0.0, false);
        for k in 0..400 {
            let r = if k >= 100 { 1.0 } else { 0.0 };
            if k % per == 0 {
                let cmd = -(11.0 * z[0] + 6.0 * z[1] - 6.0 * z[2]);
                u = cmd.clamp(-0.5, 0.5);
                clipped |= u != cmd;
                xi_next = z[2] + h * per as f64 * (r - z[0]);
            }
            let f = |x1: f64| [x1, u];
            let k1 = f(z[1]);
            let k2 = f(z[1] + 0.5 * h * k1[1]);
            let k3 = f(z[1] + 0.5 * h * k2[1]);
            let k4 = f(z[1] + h * k3[1]);
            for i in 0..2 {
                z[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            if (k + 1) % per == 0 {
                z[2] = xi_next;
            }
            for i in 0..3 {
                let got = x[(k + 1) * 3 + i];
                assert!(
                    (got - z[i]).abs() < 1e-12,
                    "step {k}, state {i}: {got} != {}",
                    z[i]
                );
            }
        }
        assert!(clipped, "the limits acted");
    }

    #[test]
    fn collapsed_lti_equals_four_stage_rk4() {
        let lti = tracking_loop(Saturation::None);
        // Bounds never reached: the four-stage path on the same linear loop.
        let wide = tracking_loop(Saturation::boxed(vec![-1e9], vec![1e9]).unwrap());
        let (x1, m1) = run(&lti, 0.01, 1000);
        let (x2, _) = run(&wide, 0.01, 1000);
        let diff = x1
            .iter()
            .zip(&x2)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(diff < 1e-13, "{diff}");
        assert!(m1.outputs[0].steady_state_error.abs() < 1e-3);
    }

    /// `cl` with the feedforward of its two plant states under `kind` (`None`: without), on
    /// `signal` from `x0` for 10 s; returns the recorded states and commands.
    fn flown(
        cl: &ClosedLoop,
        kind: Option<FeedforwardKind>,
        signal: Signal,
        x0: &[f64],
        sampling: Option<Sampling>,
    ) -> (Vec<f64>, Vec<f64>) {
        let ff = kind.map(|kind| {
            Feedforward::new(cl, 2, crate::ErrorKind::Simulation)
                .unwrap()
                .with_kind(kind)
        });
        let cl = ClosedLoop {
            feedforward: ff,
            sampling,
            ..cl.clone()
        };
        let n_steps = 1000;
        let (refs, _) = GridReference::sample(&[signal], 0.01, n_steps);
        let rows = n_steps + 1;
        let (mut x, mut u, mut uc) = (vec![0.0; rows * 3], vec![0.0; rows], vec![0.0; rows]);
        let opts = RunOptions {
            x0,
            divergence_limit: 1e10,
        };
        let rec = Recording {
            x: &mut x,
            u: &mut u,
            u_commanded: &mut uc,
        };
        simulate(
            &cl,
            &refs,
            &opts,
            Some(rec),
            &mut MetricsAccumulator::default(),
        )
        .unwrap();
        (x, uc)
    }

    /// The ramp `r = 0.5 t`.
    fn ramp() -> Signal {
        Signal::new(vec![0.0], vec![0.0], vec![0.0], 0.5).unwrap()
    }

    /// `cl` with the full feedforward on [`ramp`] from `x0`; returns the recorded states.
    fn ramp_with_feedforward(cl: &ClosedLoop, x0: &[f64], sampling: Option<Sampling>) -> Vec<f64> {
        flown(cl, Some(FeedforwardKind::Full), ramp(), x0, sampling).0
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
    }

    #[test]
    fn the_ramp_law_collapses_exactly_and_leaves_steps_to_the_feedback() {
        let lti = tracking_loop(Saturation::None);
        let wide = tracking_loop(Saturation::boxed(vec![-1e9], vec![1e9]).unwrap());
        // A unit step at 0.5 s, then a 0.5/s ramp from 2 s: `r_s` is the ramp alone.
        let mixed = || Signal::new(vec![0.5, 2.0], vec![0.0, 1.0], vec![1.0, 1.0], 0.5).unwrap();
        let ramp_law = Some(FeedforwardKind::Ramp);
        let x0 = [0.0; 3];
        let (xc, uc) = flown(&lti, ramp_law, mixed(), &x0, None);
        let (xf, uf) = flown(&wide, ramp_law, mixed(), &x0, None);
        assert!(max_diff(&xc, &xf) < 1e-12, "{}", max_diff(&xc, &xf));
        assert!(max_diff(&uc, &uf) < 1e-12, "{}", max_diff(&uc, &uf));
        // Before the ramp the command is the feedback's alone; the full law differs there.
        let (x_none, u_none) = flown(&lti, None, mixed(), &x0, None);
        let (x_full, _) = flown(&lti, Some(FeedforwardKind::Full), mixed(), &x0, None);
        let before = 3 * 200;
        assert_eq!(xc[..=before], x_none[..=before]);
        assert_eq!(uc[..200], u_none[..200]);
        assert!(max_diff(&x_full[..before], &x_none[..before]) > 0.1);
        // On the ramp the ramp part is `0.5 (t - 2)`, `F0 r_s` stays `F0` short of `F0 r`
        // by the step: the integrator takes it up and the ramp is tracked without error.
        let end = &xc[3 * 1000..];
        assert!((end[0] - (1.0 + 0.5 * 8.0)).abs() < 1e-3, "{end:?}");
        assert!((x_none[3 * 1000] - end[0]).abs() > 0.1);
        // A sampled controller takes `r_s(t_k)`: the same loop sampled at 10 ms is the
        // continuous one held over each step, close to it.
        let fine = Sampling {
            period: 0.01,
            delay: 0,
            measured: 2,
        };
        let (xs, _) = flown(&lti, ramp_law, mixed(), &x0, Some(fine));
        assert!((xs[3 * 1000] - end[0]).abs() < 1e-2, "{}", xs[3 * 1000]);
    }

    #[test]
    fn without_jumps_the_ramp_law_is_the_full_law() {
        let lti = tracking_loop(Saturation::None);
        for sampling in [
            None,
            Some(Sampling {
                period: 0.1,
                delay: 0,
                measured: 2,
            }),
        ] {
            let x0 = [0.2, 0.5, 0.0];
            let (full, _) = flown(
                &lti,
                Some(FeedforwardKind::Full),
                ramp(),
                &x0,
                sampling.clone(),
            );
            let (part, _) = flown(
                &lti,
                Some(FeedforwardKind::Ramp),
                ramp(),
                &x0,
                sampling.clone(),
            );
            // `r_s` sums the steps' rates where `r` is sampled: equal up to rounding.
            assert!(max_diff(&full, &part) < 1e-10, "{}", max_diff(&full, &part));
        }
    }

    #[test]
    fn feedforward_collapsed_equals_four_stage_and_holds_a_ramp_exactly() {
        let lti = tracking_loop(Saturation::None);
        let wide = tracking_loop(Saturation::boxed(vec![-1e9], vec![1e9]).unwrap());
        // Starting on the ramp's steady state (x0 = 0, x1 = v), the error stays zero.
        let x1 = ramp_with_feedforward(&lti, &[0.0, 0.5, 0.0], None);
        let x2 = ramp_with_feedforward(&wide, &[0.0, 0.5, 0.0], None);
        let diff = x1
            .iter()
            .zip(&x2)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(diff < 1e-12, "{diff}");
        for (k, row) in x1.chunks(3).enumerate() {
            let t = k as f64 * 0.01;
            let err = [row[0] - 0.5 * t, row[1] - 0.5, row[2]];
            assert!(err.iter().all(|e| e.abs() < 1e-11), "t = {t}: {err:?}");
        }
        // A sampled controller with the same feedforward holds it too.
        let sampled = Sampling {
            period: 0.1,
            delay: 0,
            measured: 2,
        };
        let xs = ramp_with_feedforward(&lti, &[0.0, 0.5, 0.0], Some(sampled));
        for (k, row) in xs.chunks(3).enumerate() {
            let err = row[0] - 0.5 * k as f64 * 0.01;
            assert!(err.abs() < 1e-11, "{err}");
        }
    }

    #[test]
    fn feedforward_error_decays_with_the_closed_loop_eigenvalues() {
        // From an error e(0) = (1, 0, 0) off the ramp's steady state, the error is that of
        // the autonomous loop's: poles -1, -2, -3 with e0(0) = 1, e0'(0) = 0 and
        // e0''(0) = -K e(0) = -11 give e0(t) = -2.5 e^-t + 8 e^-2t - 4.5 e^-3t.
        let lti = tracking_loop(Saturation::None);
        let x = ramp_with_feedforward(&lti, &[1.0, 0.5, 0.0], None);
        for (k, row) in x.chunks(3).enumerate() {
            let t = k as f64 * 0.01;
            let want = -2.5 * (-t).exp() + 8.0 * (-2.0 * t).exp() - 4.5 * (-3.0 * t).exp();
            assert!((row[0] - 0.5 * t - want).abs() < 1e-8, "t = {t}");
        }
    }

    #[test]
    fn saturation_bounds_the_applied_input() {
        let cl = tracking_loop(Saturation::boxed(vec![-0.5], vec![0.5]).unwrap());
        let (_, m) = run(&cl, 0.01, 2000);
        assert!(m.inputs[0].peak <= 0.5 + 1e-15);
        assert!(m.inputs[0].saturated_fraction > 0.0);
    }

    #[test]
    fn divergence_is_flagged() {
        let mut cl = tracking_loop(Saturation::None);
        cl.k = vec![-10.0, 0.0, 0.0];
        let step = Signal::constant(1.0);
        let (refs, _) = GridReference::sample(&[step], 0.1, 10_000);
        let mut acc = MetricsAccumulator::default();
        let opts = RunOptions {
            x0: &[1.0, 0.0, 0.0],
            divergence_limit: 1e6,
        };
        let s = simulate(&cl, &refs, &opts, None, &mut acc).unwrap();
        assert!(s.diverged && s.samples < 10_001);
    }

    #[test]
    fn bad_allocations_are_errors_not_hangs_or_panics() {
        let bounds = |q: usize| (vec![-1.0; q], vec![1.0; q]);
        let (lo, hi) = bounds(4);
        let mut p = vec![
            1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.45, 0.0, 1.0, -0.45,
        ];
        p[0] = f64::NAN;
        let e = Saturation::allocation(3, p, lo.clone(), hi.clone()).unwrap_err();
        assert!(e.message.contains("NaN"), "{}", e.message);
        let inf = vec![f64::INFINITY; 12];
        assert!(Saturation::allocation(3, inf, lo.clone(), hi.clone()).is_err());
        // No actuators at all, and fewer actuators than inputs.
        assert!(Saturation::allocation(3, vec![], vec![], vec![]).is_err());
        let (lo2, hi2) = bounds(2);
        assert!(Saturation::allocation(3, vec![1.0; 6], lo2, hi2).is_err());
        // Rank deficient: the third input (row) is reached by no actuator.
        let flat = vec![1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0];
        let e = Saturation::allocation(3, flat, lo, hi).unwrap_err();
        assert!(e.message.contains("full row rank"), "{}", e.message);
    }

    #[test]
    fn recording_size_saturates_instead_of_wrapping() {
        assert_eq!(recording_bytes(u64::MAX, 7, 3, 2), u64::MAX);
        assert!(recording_bytes(u64::MAX - 1, 1, 1, 1) > MAX_RECORDING_BYTES);
    }

    #[test]
    fn allocation_saturation_clips_each_actuator() {
        // Two actuators driving one input: u = f1 + f2, each |f| <= 1.
        let s =
            Saturation::allocation(1, vec![1.0, 1.0], vec![-1.0, -1.0], vec![1.0, 1.0]).unwrap();
        let (mut u, mut sat, mut scratch) = ([0.0], [false], [0.0; 2]);
        s.apply(&[5.0], &mut u, &mut sat, &mut scratch);
        assert_eq!(u[0], 2.0);
        assert!(sat[0]);
        s.apply(&[1.5], &mut u, &mut sat, &mut scratch);
        assert_eq!(u[0], 1.5);
        assert!(!sat[0]);
    }
}
