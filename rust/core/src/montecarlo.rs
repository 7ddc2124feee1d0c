//! Monte Carlo robustness sweeps: perturbed plants, their closed-loop spectra and time-domain
//! metrics, in parallel and deterministically.
//!
//! Sample `i` draws its parameters from its own stream (`seed`, [`Purpose::SweepParameters`],
//! index `i`; see [`crate::random`]), one uniform per parameter mapped through the inverse CDF
//! of the parameter's distribution, and a bottom-following sample its terrain and sensor
//! streams under the same `(seed, i)`, so its result depends only on `(seed, i)`:
//! bit-identical whatever the number of threads or the chunking, for the same build on the
//! same kind of machine (SIMD kernels and libm may differ in the last bits across CPUs and
//! platforms). Samples are independent; there is no
//! cross-sample reduction in the engine.

use rayon::prelude::*;

use crate::bottom::follow::{DIVERGED as FOLLOW_DIVERGED, METRIC_NAMES as FOLLOW_METRICS};
use crate::bottom::{follow, Follow, Seabed};
use crate::eigenstructure::{Design, Designer, Free, Method, Problem};
use crate::error::{CoreError, ErrorKind};
use crate::mares;
use crate::metrics::{Metrics, MetricsAccumulator, INPUT_METRICS, OUTPUT_METRICS};
use crate::random::{norm_ppf, stream, truncated_normal_ppf, uniform, Purpose, StreamKey};
use crate::reference::GridReference;
use crate::simulate::{simulate, ClosedLoop, RunOptions, Saturation};
use crate::spectrum::{min_damping, spectral_abscissa, Complex, Eigensolver};

/// A parameter's distribution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Distribution {
    Fixed(f64),
    Uniform {
        low: f64,
        high: f64,
    },
    Normal {
        mean: f64,
        sigma: f64,
    },
    TruncatedNormal {
        mean: f64,
        sigma: f64,
        low: f64,
        high: f64,
    },
}

impl Distribution {
    pub fn validate(&self, name: &str) -> Result<(), CoreError> {
        let bad = |m: String| Err(CoreError::sweep(format!("parameter {name}: {m}")));
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        match *self {
            Distribution::Fixed(v) if !v.is_finite() => bad(format!("value {v} is not finite")),
            Distribution::Uniform { low, high } if !finite(&[low, high]) || low > high => bad(
                format!("uniform bounds [{low}, {high}] must be finite with low <= high"),
            ),
            Distribution::Normal { mean, sigma }
            | Distribution::TruncatedNormal { mean, sigma, .. }
                if !finite(&[mean, sigma]) || sigma < 0.0 =>
            {
                bad(format!(
                    "normal needs a finite mean and sigma >= 0, got mean {mean}, sigma {sigma}"
                ))
            }
            Distribution::TruncatedNormal { low, high, .. }
                if low.is_nan() || high.is_nan() || low >= high =>
            {
                bad(format!(
                    "truncation bounds [{low}, {high}] must satisfy low < high"
                ))
            }
            _ => Ok(()),
        }
    }

    /// The value at probability `u` in (0, 1).
    pub fn quantile(&self, u: f64) -> f64 {
        match *self {
            Distribution::Fixed(v) => v,
            Distribution::Uniform { low, high } => low + (high - low) * u,
            Distribution::Normal { mean, sigma } => mean + sigma * norm_ppf(u),
            Distribution::TruncatedNormal {
                mean,
                sigma,
                low,
                high,
            } => {
                if sigma == 0.0 {
                    return mean.clamp(low, high);
                }
                truncated_normal_ppf(u, mean, sigma, low, high)
            }
        }
    }
}

/// Which entries of the plant the parameters are.
#[derive(Clone, Debug, PartialEq)]
pub enum Model {
    /// The MARES diving model in its 11 physical parameters ([`mares::PARAMETER_NAMES`]).
    Mares,
    /// Entries of a generic plant: `(in_b, row, col)` per parameter, nominal `A`, `B`
    /// (column-major, `n x n` and `n x m`).
    Entries {
        n: usize,
        m: usize,
        a: Vec<f64>,
        b: Vec<f64>,
        entries: Vec<(bool, usize, usize)>,
    },
}

impl Model {
    pub fn dims(&self) -> (usize, usize) {
        match self {
            Model::Mares => (mares::N_STATES, mares::N_INPUTS),
            Model::Entries { n, m, .. } => (*n, *m),
        }
    }

    pub fn n_params(&self) -> usize {
        match self {
            Model::Mares => mares::PARAMETER_NAMES.len(),
            Model::Entries { entries, .. } => entries.len(),
        }
    }

    /// Plant `(A, B)` of a parameter vector; `false` if the parameters are not physical
    /// (a parameter that is not finite, or a MARES mass, inertia or lever arm not positive).
    pub fn build(&self, params: &[f64], a: &mut [f64], b: &mut [f64]) -> bool {
        let physical = match self {
            Model::Mares => {
                let p: [f64; 11] = params.try_into().expect("11 MARES parameters");
                mares::diving_model(&p, a, b);
                (0..p.len()).all(|i| !mares::must_be_positive(i) || p[i] > 0.0)
            }
            Model::Entries {
                n,
                a: a0,
                b: b0,
                entries,
                ..
            } => {
                a.copy_from_slice(a0);
                b.copy_from_slice(b0);
                for (&(in_b, i, j), &v) in entries.iter().zip(params) {
                    if in_b {
                        b[i + j * n] = v;
                    } else {
                        a[i + j * n] = v;
                    }
                }
                true
            }
        };
        physical && params.iter().all(|v| v.is_finite())
    }
}

/// How each sample gets its gain.
#[derive(Clone, Debug)]
pub enum GainMode {
    /// The nominal gain on every sample (`m x n_aug`, column-major).
    Fixed(Vec<f64>),
    /// Eigenstructure assignment redone per sample with this specification.
    Redesign {
        eigenvalues: Vec<Complex>,
        desired: Option<Vec<Complex>>,
        weights: Option<Vec<f64>>,
        method: Method,
        free: Free,
    },
}

/// Actuator limits in a sweep.
#[derive(Clone, Debug)]
pub enum SweepSaturation {
    None,
    /// The same limits on every sample.
    Fixed(Saturation),
    /// MARES thrusters `|F| <= limit` with the sample's own lever arm `l_v`.
    MaresThrusters {
        limit: f64,
    },
}

/// What each sample runs after its spectrum.
#[derive(Clone, Debug)]
pub enum Scenario {
    /// Nothing: the closed-loop spectrum only.
    Spectrum,
    /// A reference-tracking simulation on this grid ([`crate::metrics`] metrics).
    Tracking(GridReference),
    /// A bottom-following run ([`crate::bottom::follow()`] metrics). Sample `i` flies with the
    /// sensor stream `(seed, i)` and, with `vary_terrain`, random terrain from the terrain
    /// stream `(seed, i)` ([`crate::random`]); with the MARES model the sample's `u0` replaces
    /// the run's forward speed.
    Follow {
        spec: Box<Follow>,
        vary_terrain: bool,
    },
}

/// Everything a sweep needs; validated by [`Plan::new`].
#[derive(Clone, Debug)]
pub struct Plan {
    pub model: Model,
    pub distributions: Vec<Distribution>,
    pub seed: u64,
    /// Augmented (integrator) structure: `n_aug x n_aug` nominal `A_aug` whose top-left
    /// `n x n` block and `B_aug` top rows are replaced per sample; `G`, `E` as in a
    /// [`ClosedLoop`].
    pub n_aug: usize,
    pub a_aug: Vec<f64>,
    pub g: Vec<f64>,
    pub e: Vec<f64>,
    pub p: usize,
    pub gain: GainMode,
    pub scenario: Scenario,
    pub saturation: SweepSaturation,
    pub divergence_limit: f64,
}

/// Column offsets of one sample's row in the output table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    pub params: usize,
    pub spectral_abscissa: usize,
    pub min_damping: usize,
    pub valid: usize,
    pub design_ok: usize,
    pub diverged: usize,
    pub condition_number: usize,
    /// Per-eigenvector residuals of the redesign (`n_aug` columns).
    pub residuals: usize,
    pub metrics: usize,
    pub n_metrics: usize,
    pub eigenvalues: usize,
    pub width: usize,
}

impl Plan {
    pub fn new(plan: Plan) -> Result<Plan, CoreError> {
        let (n, m) = plan.model.dims();
        let na = plan.n_aug;
        if plan.distributions.len() != plan.model.n_params() {
            return Err(CoreError::sweep(format!(
                "{} distributions for a model with {} parameters",
                plan.distributions.len(),
                plan.model.n_params()
            )));
        }
        for (i, d) in plan.distributions.iter().enumerate() {
            d.validate(&format!("#{i}"))?;
        }
        if let Model::Entries { n, m, a, b, .. } = &plan.model {
            if a.len() != n * n || b.len() != n * m {
                return Err(CoreError::sweep(format!(
                    "the model needs A {n} x {n} and B {n} x {m}"
                )));
            }
        }
        if na < n
            || plan.a_aug.len() != na * na
            || plan.g.len() != na * plan.p
            || plan.e.len() != plan.p * na
        {
            return Err(CoreError::sweep(
                "augmented structure (A_aug, G, E) has inconsistent shapes",
            ));
        }
        match &plan.gain {
            GainMode::Fixed(k) if k.len() != m * na => {
                return Err(CoreError::sweep(format!("the gain must be {m} x {na}")))
            }
            GainMode::Redesign {
                eigenvalues,
                desired,
                weights,
                ..
            } if eigenvalues.len() != na
                || desired.as_ref().is_some_and(|d| d.len() != na * na)
                || weights.as_ref().is_some_and(|w| w.len() != na * na) =>
            {
                return Err(CoreError::sweep(format!(
                    "redesign needs {na} eigenvalues and {na} x {na} desired eigenvectors/weights"
                )))
            }
            _ => {}
        }
        match &plan.scenario {
            Scenario::Tracking(s) if s.p != plan.p => {
                return Err(CoreError::sweep(
                    "scenario references do not match the tracked outputs",
                ));
            }
            Scenario::Follow { spec, .. } => {
                let probe = plan.closed_loop();
                // Building the seabed once catches profiles too fine for the run's length.
                let (lo, hi) = spec.seabed_range();
                spec.validate(&probe)
                    .and_then(|_| Seabed::new(&spec.profile, lo, hi))
                    .and_then(|seabed| spec.start_depth(&seabed))
                    .map_err(|e| CoreError::sweep(e.message))?;
            }
            _ => {}
        }
        match &plan.saturation {
            SweepSaturation::MaresThrusters { .. } if plan.model != Model::Mares => {
                return Err(CoreError::sweep(
                    "thruster saturation needs the MARES model",
                ));
            }
            SweepSaturation::MaresThrusters { limit } if !(limit.is_finite() && *limit > 0.0) => {
                return Err(CoreError::sweep(format!(
                    "thruster limit must be positive, got {limit}"
                )));
            }
            SweepSaturation::Fixed(Saturation::Box { lo, .. }) if lo.len() != m => {
                return Err(CoreError::sweep(format!(
                    "{} input bounds for {m} inputs",
                    lo.len()
                )));
            }
            _ => {}
        }
        if plan.divergence_limit.is_nan() || plan.divergence_limit <= 0.0 {
            return Err(CoreError::sweep("divergence_limit must be positive"));
        }
        Ok(plan)
    }

    pub fn layout(&self) -> Layout {
        let np = self.model.n_params();
        let (_, m) = self.model.dims();
        let n_metrics = match self.scenario {
            Scenario::Spectrum => 0,
            Scenario::Tracking(_) => self.p * OUTPUT_METRICS + m * INPUT_METRICS,
            Scenario::Follow { .. } => FOLLOW_METRICS.len() + 2 * m,
        };
        let metrics = np + 6 + self.n_aug;
        let eigenvalues = metrics + n_metrics;
        Layout {
            params: 0,
            spectral_abscissa: np,
            min_damping: np + 1,
            valid: np + 2,
            design_ok: np + 3,
            diverged: np + 4,
            condition_number: np + 5,
            residuals: np + 6,
            metrics,
            n_metrics,
            eigenvalues,
            width: eigenvalues + 2 * self.n_aug,
        }
    }

    /// The augmented loop with the nominal `A_aug` and zero `B`, `K`, which each sample fills.
    fn closed_loop(&self) -> ClosedLoop {
        let (na, m) = (self.n_aug, self.model.dims().1);
        ClosedLoop {
            n: na,
            m,
            p: self.p,
            a: self.a_aug.clone(),
            b: vec![0.0; na * m],
            g: self.g.clone(),
            e: self.e.clone(),
            k: vec![0.0; m * na],
            saturation: Saturation::None,
            lag: None,
        }
    }

    /// The key of sample `index`'s streams (parameters, terrain, sensor).
    pub fn sample_key(&self, index: u64) -> StreamKey {
        StreamKey {
            seed: self.seed,
            index,
        }
    }

    /// The parameters of sample `index` (the same numbers the sweep uses).
    pub fn sample_parameters(&self, index: u64, out: &mut [f64]) {
        let mut rng = stream(self.sample_key(index), Purpose::SweepParameters);
        for (slot, d) in out.iter_mut().zip(&self.distributions) {
            *slot = d.quantile(uniform(&mut rng));
        }
    }

    /// Run samples `start..start + rows` into `out` (`rows x width`, row-major) on `pool`.
    pub fn run(&self, start: u64, out: &mut [f64], pool: &rayon::ThreadPool) {
        let width = self.layout().width;
        pool.install(|| {
            out.par_chunks_mut(width).enumerate().for_each_init(
                || Worker::new(self),
                |w, (i, row)| w.sample(self, start + i as u64, row),
            )
        });
    }
}

/// Per-thread buffers, reused across samples.
struct Worker {
    a: Vec<f64>,
    b: Vec<f64>,
    b_aug: Vec<f64>,
    acl: Vec<f64>,
    cl: ClosedLoop,
    designer: Designer,
    design: Design,
    eig: Eigensolver,
    eigs: Vec<Complex>,
    acc: MetricsAccumulator,
    metrics: Metrics,
    x0: Vec<f64>,
}

impl Worker {
    fn new(plan: &Plan) -> Self {
        let (n, m) = plan.model.dims();
        let na = plan.n_aug;
        Worker {
            a: vec![0.0; n * n],
            b: vec![0.0; n * m],
            b_aug: vec![0.0; na * m],
            acl: vec![0.0; na * na],
            cl: plan.closed_loop(),
            designer: Designer::new(),
            design: Design::default(),
            eig: Eigensolver::new(na),
            eigs: vec![Complex::default(); na],
            acc: MetricsAccumulator::default(),
            metrics: Metrics::default(),
            x0: vec![0.0; na],
        }
    }

    fn sample(&mut self, plan: &Plan, index: u64, row: &mut [f64]) {
        let lay = plan.layout();
        let (n, m) = plan.model.dims();
        let na = plan.n_aug;
        row.iter_mut().for_each(|v| *v = f64::NAN);
        let np = plan.model.n_params();
        plan.sample_parameters(index, &mut row[..np]);
        let physical = plan.model.build(&row[..np], &mut self.a, &mut self.b);
        row[lay.valid] = physical as u8 as f64;
        row[lay.design_ok] = 0.0;
        row[lay.diverged] = 0.0;
        if !physical {
            return;
        }
        // Embed the perturbed plant in the augmented structure.
        for j in 0..n {
            for i in 0..n {
                self.cl.a[i + j * na] = self.a[i + j * n];
            }
        }
        for j in 0..m {
            for i in 0..n {
                self.b_aug[i + j * na] = self.b[i + j * n];
            }
        }
        self.cl.b.copy_from_slice(&self.b_aug);
        match &plan.gain {
            GainMode::Fixed(k) => self.cl.k.copy_from_slice(k),
            GainMode::Redesign {
                eigenvalues,
                desired,
                weights,
                method,
                free,
            } => {
                let problem = Problem {
                    n: na,
                    m,
                    a: &self.cl.a,
                    b: &self.cl.b,
                    eigenvalues,
                    desired: desired.as_deref(),
                    weights: weights.as_deref(),
                    method: *method,
                    free: *free,
                    state_names: &[],
                };
                if self
                    .designer
                    .design_into(&problem, &mut self.design)
                    .is_err()
                {
                    return;
                }
                self.cl.k.copy_from_slice(&self.design.k);
                row[lay.condition_number] = self.design.condition_number;
                row[lay.residuals..lay.residuals + na].copy_from_slice(&self.design.residuals);
            }
        }
        row[lay.design_ok] = 1.0;

        // Closed-loop spectrum.
        self.acl.copy_from_slice(&self.cl.a);
        for j in 0..na {
            for i in 0..na {
                self.acl[i + j * na] -= (0..m)
                    .map(|r| self.cl.b[i + r * na] * self.cl.k[r + j * m])
                    .sum::<f64>();
            }
        }
        if self
            .eig
            .eigenvalues(&self.acl, &mut self.eigs, ErrorKind::Sweep)
            .is_err()
        {
            return;
        }
        row[lay.spectral_abscissa] = spectral_abscissa(&self.eigs);
        row[lay.min_damping] = min_damping(&self.eigs);
        for (k, e) in self.eigs.iter().enumerate() {
            row[lay.eigenvalues + 2 * k] = e.re;
            row[lay.eigenvalues + 2 * k + 1] = e.im;
        }

        if matches!(plan.scenario, Scenario::Spectrum) {
            return;
        }
        self.cl.saturation = match &plan.saturation {
            SweepSaturation::None => Saturation::None,
            SweepSaturation::Fixed(s) => s.clone(),
            SweepSaturation::MaresThrusters { limit } => {
                let mut p = [0.0; mares::N_INPUTS * mares::N_THRUSTERS];
                mares::allocation(row[10], &mut p);
                match Saturation::allocation(m, p.to_vec(), vec![-limit; 4], vec![*limit; 4]) {
                    Ok(s) => s,
                    Err(_) => return,
                }
            }
        };
        let metrics = lay.metrics..lay.metrics + lay.n_metrics;
        match &plan.scenario {
            Scenario::Spectrum => {}
            Scenario::Tracking(refs) => {
                let opts = RunOptions {
                    x0: &self.x0,
                    divergence_limit: plan.divergence_limit,
                };
                match simulate(&self.cl, refs, &opts, None, &mut self.acc) {
                    Ok(summary) if !summary.diverged => {
                        self.acc.finish(&mut self.metrics);
                        self.metrics.flatten(&mut row[metrics]);
                    }
                    Ok(_) => row[lay.diverged] = 1.0,
                    Err(_) => {}
                }
            }
            Scenario::Follow { spec, vary_terrain } => {
                let mut run = (**spec).clone();
                let key = plan.sample_key(index);
                run.seed = key;
                if *vary_terrain {
                    run.profile = run.profile.with_seed(key);
                }
                if plan.model == Model::Mares {
                    run.speed = row[9];
                }
                match follow(&self.cl, &run, None) {
                    // As for tracking runs, a diverged run keeps NaN metrics.
                    Ok(result) if result.values[FOLLOW_DIVERGED] != 0.0 => {
                        row[lay.diverged] = 1.0;
                    }
                    Ok(result) => row[metrics].copy_from_slice(&result.values),
                    // A sample that cannot fly the run (its u0 <= 0, or its faster u0 needs a
                    // seabed beyond the point limit) is not a plant the statistics can use.
                    Err(_) => row[lay.valid] = 0.0,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truncated_normal_stays_in_bounds_even_in_far_tails() {
        let d = Distribution::TruncatedNormal {
            mean: 0.0,
            sigma: 1.0,
            low: 8.0,
            high: 9.0,
        };
        for u in [1e-9, 0.5, 1.0 - 1e-9] {
            let v = d.quantile(u);
            assert!((8.0..=9.0).contains(&v), "{v}");
        }
    }

    fn mares_plan(distributions: Vec<Distribution>) -> Plan {
        Plan {
            model: Model::Mares,
            distributions,
            seed: 7,
            n_aug: 5,
            a_aug: vec![0.0; 25],
            g: vec![],
            e: vec![],
            p: 0,
            gain: GainMode::Fixed(vec![0.0; 15]),
            scenario: Scenario::Spectrum,
            saturation: SweepSaturation::None,
            divergence_limit: 1e10,
        }
    }

    fn sample_row(plan: &Plan, index: u64) -> Vec<f64> {
        let mut row = vec![0.0; plan.layout().width];
        Worker::new(plan).sample(plan, index, &mut row);
        row
    }

    #[test]
    fn a_parameter_38_sigma_out_is_drawn_and_usable() {
        // X_u (index 3) need not be positive: a NaN draw here used to pass as physical and
        // show up as an unstable sample.
        let mut d: Vec<_> = mares::nominal()
            .iter()
            .map(|&v| Distribution::Fixed(v))
            .collect();
        let x_u = mares::nominal()[3];
        d[3] = Distribution::TruncatedNormal {
            mean: x_u,
            sigma: 0.01,
            low: x_u + 0.38,
            high: x_u + 0.39,
        };
        let plan = Plan::new(mares_plan(d)).unwrap();
        let lay = plan.layout();
        for i in 0..20 {
            let row = sample_row(&plan, i);
            assert!((x_u + 0.38..=x_u + 0.39).contains(&row[3]), "{}", row[3]);
            assert_eq!(row[lay.valid], 1.0);
            assert!(row[lay.spectral_abscissa].is_finite());
        }
    }

    #[test]
    fn a_parameter_that_is_not_finite_makes_the_sample_invalid() {
        // Plan::new refuses such a distribution; the engine must still not count the sample.
        let mut d: Vec<_> = mares::nominal()
            .iter()
            .map(|&v| Distribution::Fixed(v))
            .collect();
        d[3] = Distribution::Fixed(f64::NAN);
        let plan = mares_plan(d);
        assert_eq!(sample_row(&plan, 0)[plan.layout().valid], 0.0);
    }

    #[test]
    fn invalid_distributions_are_rejected() {
        assert!(Distribution::Normal {
            mean: 0.0,
            sigma: -1.0
        }
        .validate("x")
        .is_err());
        assert!(Distribution::Uniform {
            low: 1.0,
            high: 0.0
        }
        .validate("x")
        .is_err());
        assert!(Distribution::TruncatedNormal {
            mean: 0.0,
            sigma: 1.0,
            low: 1.0,
            high: 1.0
        }
        .validate("x")
        .is_err());
    }

    #[test]
    fn parameters_depend_only_on_seed_and_index() {
        let plan = mares_plan(
            mares::nominal()
                .iter()
                .map(|&v| Distribution::Uniform {
                    low: (0.8 * v).min(1.2 * v),
                    high: (0.8 * v).max(1.2 * v),
                })
                .collect(),
        );
        let (mut a, mut b) = ([0.0; 11], [0.0; 11]);
        plan.sample_parameters(42, &mut a);
        plan.sample_parameters(42, &mut b);
        assert_eq!(a, b);
        plan.sample_parameters(43, &mut b);
        assert_ne!(a, b);
    }
}
