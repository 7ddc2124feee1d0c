//! Monte Carlo robustness sweeps: perturbed plants, their closed-loop spectra and time-domain
//! metrics, in parallel and deterministically.
//!
//! The engine ([`Plan`]) is written once against two traits: a plant [`Family`] (what a
//! parameter vector means: [`MaresFamily`], [`Entries`] of a linear plant, a [`Batch`] of
//! given plants) and a
//! [`Scenario`] (what each sample runs after its spectrum: [`Spectrum`], [`Tracking`],
//! [`Following`]). Each names the table columns it fills; [`Plan::columns`] lists them all.
//!
//! Sample `i` draws its parameters from its own stream (`seed`, [`Purpose::SweepParameters`],
//! index `i`; see [`crate::random`]), one uniform per parameter mapped through the inverse CDF
//! of the parameter's distribution, and a bottom-following sample its terrain and sensor
//! streams under the same `(seed, i)`, so its result depends only on `(seed, i)`:
//! bit-identical whatever the number of threads or the chunking, for the same build on the
//! same kind of machine (SIMD kernels and libm may differ in the last bits across CPUs and
//! platforms). Samples are independent; there is no
//! cross-sample reduction in the engine.

pub mod family;
pub mod scenario;

use rayon::prelude::*;

pub use family::{Batch, Entries, Entry, Family, MaresFamily, Sampler, VehicleFamily};
pub use scenario::{Following, Outcome, Runner, Sample, Scenario, Slot, Spectrum, Tracking};

use crate::antiwindup::AntiWindup;
use crate::eigenstructure::{Design, Designer, Free, Method, Problem};
use crate::error::{CoreError, ErrorKind};
use crate::feedforward::Feedforward;
use crate::random::{norm_ppf, stream, truncated_normal_ppf, uniform, Purpose, StreamKey};
use crate::sampled::{s_plane, transition, Sampling};
use crate::simulate::{ClosedLoop, Saturation};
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
    /// The family's own actuators, as each sample has them ([`Sampler::actuators`]).
    Actuators,
}

/// Everything a sweep needs; validated by [`Plan::new`].
#[derive(Debug)]
pub struct Plan {
    /// What a sample's parameters mean.
    pub family: Box<dyn Family>,
    /// One per family parameter, in [`Family::parameter_names`] order.
    pub distributions: Vec<Distribution>,
    /// Seed of every sample's random streams ([`Plan::sample_key`]).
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
    /// What each sample runs after its spectrum.
    pub scenario: Box<dyn Scenario>,
    pub saturation: SweepSaturation,
    /// Sampled control of every sample's loop (`None`: continuous); its measured states
    /// are the family's plant states.
    pub sampling: Option<Sampling>,
    /// Anti-windup of every sample's loop (`None`: none); its plant states are the
    /// family's.
    pub anti_windup: Option<AntiWindup>,
    /// Reference feedforward of every sample's loop (`None`: none); its plant states are the
    /// family's. A fixed gain flies the given one (the design model's: the integrators absorb
    /// the sample's mismatch); a redesign recomputes it per sample from the sample's model
    /// and gain under the given one's law (a sample whose steady state does not exist then
    /// counts as a failed design).
    pub feedforward: Option<Feedforward>,
}

/// Column offsets of one sample's row in the output table: the parameters, the flags and
/// spectral measures, the redesign's conditioning (redesign mode only), the scenario's
/// metrics and the eigenvalues (`re, im` pairs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    pub params: usize,
    pub spectral_abscissa: usize,
    pub min_damping: usize,
    pub valid: usize,
    pub design_ok: usize,
    pub diverged: usize,
    /// The redesign's condition number, then its per-eigenvector residuals (`n_aug`).
    pub redesign: Option<usize>,
    pub metrics: usize,
    pub n_metrics: usize,
    pub eigenvalues: usize,
    pub width: usize,
}

/// Names of the flag and spectrum columns after the parameters, in [`Layout`] order.
const SPECTRAL_COLUMNS: [&str; 5] = [
    "spectral_abscissa",
    "min_damping",
    "valid",
    "design_ok",
    "diverged",
];

impl Plan {
    /// `plan`, checked once: distributions against the family, shapes of the augmented
    /// structure and gain, the scenario against the nominal loop, the saturation against
    /// the family and scenario.
    pub fn new(plan: Plan) -> Result<Plan, CoreError> {
        let (n, m) = plan.family.dims();
        let na = plan.n_aug;
        let np = plan.family.parameter_names().len();
        if plan.distributions.len() != np {
            return Err(CoreError::sweep(format!(
                "{} distributions for a family with {np} parameters",
                plan.distributions.len()
            )));
        }
        for (d, name) in plan.distributions.iter().zip(plan.family.parameter_names()) {
            d.validate(name)?;
        }
        if na < n
            || plan.a_aug.len() != na * na
            || plan.g.len() != na * plan.p
            || plan.e.len() != plan.p * na
        {
            return Err(CoreError::sweep(format!(
                "augmented structure (A_aug, G, E) has inconsistent shapes for a plant of {n} \
                 states"
            )));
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
        if let Some(s) = &plan.sampling {
            s.validate(n).map_err(|e| CoreError::sweep(e.message))?;
            if !plan.scenario.simulates() {
                return Err(CoreError::sweep(
                    "a control period Ts only matters with a scenario to simulate",
                ));
            }
            if s.measured != n {
                return Err(CoreError::sweep(format!(
                    "sampling measures {} states but the family's plant has {n}",
                    s.measured
                )));
            }
        }
        if let Some(aw) = &plan.anti_windup {
            if !plan.scenario.simulates() {
                return Err(CoreError::sweep(
                    "anti-windup only matters with a scenario to simulate",
                ));
            }
            if aw.measured != n {
                return Err(CoreError::sweep(format!(
                    "anti-windup splits {} plant states but the family's plant has {n}",
                    aw.measured
                )));
            }
            aw.validate(
                plan.n_aug,
                plan.sampling.is_some(),
                plan.feedforward.is_some(),
            )
            .map_err(|e| CoreError::sweep(e.message))?;
        }
        if let Some(ff) = &plan.feedforward {
            if !plan.scenario.simulates() {
                return Err(CoreError::sweep(
                    "feedforward only matters with a scenario to simulate",
                ));
            }
            if ff.measured != n {
                return Err(CoreError::sweep(format!(
                    "the feedforward holds {} plant states but the family's plant has {n}",
                    ff.measured
                )));
            }
            ff.validate(na, m, plan.p)
                .map_err(|e| CoreError::sweep(e.message))?;
        }
        plan.scenario.validate(&plan.closed_loop())?;
        match &plan.saturation {
            SweepSaturation::None => {}
            _ if !plan.scenario.simulates() => {
                return Err(CoreError::sweep(
                    "saturation only matters with a scenario to simulate",
                ))
            }
            SweepSaturation::Actuators if !plan.family.has_actuators() => {
                return Err(CoreError::sweep(
                    "this plant family has no actuator model; pass the actuator limits as a \
                     Saturation",
                ));
            }
            SweepSaturation::Fixed(Saturation::Box { lo, .. }) if lo.len() != m => {
                return Err(CoreError::sweep(format!(
                    "{} input bounds for {m} inputs",
                    lo.len()
                )));
            }
            _ => {}
        }
        Ok(plan)
    }

    /// Closed-loop eigenvalues per sample: the augmented loop's `n_aug`, and with a
    /// measurement delay of `d` periods the `d` delayed copies of the plant states too
    /// ([`crate::sampled::transition`]).
    pub fn n_eigenvalues(&self) -> usize {
        self.n_aug + self.sampling.as_ref().map_or(0, |s| s.delay * s.measured)
    }

    fn redesigns(&self) -> bool {
        matches!(self.gain, GainMode::Redesign { .. })
    }

    /// Where each part of a sample's row is ([`Plan::columns`] names every column).
    pub fn layout(&self) -> Layout {
        let np = self.family.parameter_names().len();
        let n_metrics = self.scenario.metric_names(self.family.input_names()).len();
        let after_flags = np + SPECTRAL_COLUMNS.len();
        let (redesign, metrics) = if self.redesigns() {
            (Some(after_flags), after_flags + 1 + self.n_aug)
        } else {
            (None, after_flags)
        };
        let eigenvalues = metrics + n_metrics;
        Layout {
            params: 0,
            spectral_abscissa: np,
            min_damping: np + 1,
            valid: np + 2,
            design_ok: np + 3,
            diverged: np + 4,
            redesign,
            metrics,
            n_metrics,
            eigenvalues,
            width: eigenvalues + 2 * self.n_eigenvalues(),
        }
    }

    /// The name of every column of the table [`Plan::run`] writes, in order: the family's
    /// parameter names, the flags and spectral measures ([`Layout`]), in redesign mode
    /// `condition_number` and `residual_v1..`, the scenario's metric names, and
    /// `eigenvalue_re_1, eigenvalue_im_1, ..`.
    pub fn columns(&self) -> Vec<String> {
        let mut names = self.family.parameter_names().to_vec();
        names.extend(SPECTRAL_COLUMNS.iter().map(|s| s.to_string()));
        if self.redesigns() {
            names.push("condition_number".into());
            names.extend((1..=self.n_aug).map(|k| format!("residual_v{k}")));
        }
        names.extend(self.scenario.metric_names(self.family.input_names()));
        for k in 1..=self.n_eigenvalues() {
            names.push(format!("eigenvalue_re_{k}"));
            names.push(format!("eigenvalue_im_{k}"));
        }
        names
    }

    /// The augmented loop with the nominal `A_aug`, zero `B`, `K` (which each sample fills)
    /// and the shared saturation.
    fn closed_loop(&self) -> ClosedLoop {
        let (na, m) = (self.n_aug, self.family.dims().1);
        ClosedLoop {
            n: na,
            m,
            p: self.p,
            a: self.a_aug.clone(),
            b: vec![0.0; na * m],
            g: self.g.clone(),
            e: self.e.clone(),
            k: vec![0.0; m * na],
            saturation: self.shared_saturation(),
            lag: None,
            sampling: self.sampling.clone(),
            anti_windup: self.anti_windup.clone(),
            feedforward: self.feedforward.clone(),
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

    /// Check that samples `start..start + count` exist (a batch family holds finitely many).
    pub fn check_range(&self, start: u64, count: u64) -> Result<(), CoreError> {
        match self.family.n_plants() {
            Some(n) if start.checked_add(count).is_none_or(|end| end > n) => Err(CoreError::sweep(
                format!("samples {start}..{start}+{count} asked of a family of {n} plants"),
            )),
            _ => Ok(()),
        }
    }

    /// The limits every sample runs with, unless the family gives each its own.
    fn shared_saturation(&self) -> Saturation {
        match &self.saturation {
            SweepSaturation::Fixed(s) => s.clone(),
            SweepSaturation::None | SweepSaturation::Actuators => Saturation::None,
        }
    }

    /// The actuator limits sample `index` runs with, to fly it again outside the sweep.
    pub fn sample_saturation(&self, index: u64) -> Result<Saturation, CoreError> {
        let (n, m) = self.family.dims();
        let mut params = vec![0.0; self.distributions.len()];
        self.sample_parameters(index, &mut params);
        let mut sampler = self.family.sampler();
        if !sampler.build(index, &params, &mut vec![0.0; n * n], &mut vec![0.0; n * m]) {
            return Err(CoreError::sweep(format!(
                "sample {index} is not physical; it has no actuator limits"
            )));
        }
        let mut sat = self.shared_saturation();
        if let SweepSaturation::Actuators = self.saturation {
            sampler.actuators(&mut sat)?;
        }
        Ok(sat)
    }

    /// The tasks [`Plan::run`] splits `rows` samples into: threads beyond them idle.
    pub fn tasks(&self, rows: usize) -> usize {
        rows.div_ceil(self.scenario.group().max(1))
    }

    /// Run samples `start..start + rows` into `out` (`rows x width`, row-major) on `pool`.
    ///
    /// Each task takes [`Scenario::group`] consecutive samples: it builds, designs and
    /// solves each in turn, then runs the group's scenario runs together
    /// ([`Runner::run_group`]), so a sample's row does not depend on where the chunks and
    /// groups fall.
    pub fn run(&self, start: u64, out: &mut [f64], pool: &rayon::ThreadPool) {
        let width = self.layout().width;
        let group = self.scenario.group().max(1);
        pool.install(|| {
            out.par_chunks_mut(width * group).enumerate().for_each_init(
                || Worker::new(self, group),
                |w, (c, rows)| w.group(self, start + (c * group) as u64, rows),
            )
        });
    }
}

/// One sample of a worker's group: its builder, its closed loop and whether its scenario is
/// to run.
struct Lane<'p> {
    plant: Box<dyn Sampler + 'p>,
    cl: ClosedLoop,
    ready: bool,
}

/// Per-thread buffers, reused across samples.
struct Worker<'p> {
    layout: Layout,
    lanes: Vec<Lane<'p>>,
    runner: Box<dyn Runner + 'p>,
    a: Vec<f64>,
    b: Vec<f64>,
    acl: Vec<f64>,
    designer: Designer,
    design: Design,
    eig: Eigensolver,
    eigs: Vec<Complex>,
}

impl<'p> Worker<'p> {
    /// Buffers for groups of up to `group` samples.
    fn new(plan: &'p Plan, group: usize) -> Self {
        let (n, m) = plan.family.dims();
        let (na, ne) = (plan.n_aug, plan.n_eigenvalues());
        Worker {
            layout: plan.layout(),
            lanes: (0..group)
                .map(|_| Lane {
                    plant: plan.family.sampler(),
                    cl: plan.closed_loop(),
                    ready: false,
                })
                .collect(),
            runner: plan.scenario.runner(na),
            a: vec![0.0; n * n],
            b: vec![0.0; n * m],
            acl: vec![0.0; ne * ne],
            designer: Designer::new(),
            design: Design::default(),
            eig: Eigensolver::new(ne),
            eigs: vec![Complex::default(); ne],
        }
    }

    /// Samples `first..` into `rows` (at most the worker's group of them).
    fn group(&mut self, plan: &Plan, first: u64, rows: &mut [f64]) {
        let lay = self.layout;
        for (lane, row) in rows.chunks_mut(lay.width).enumerate() {
            self.lanes[lane].ready = self.prepare(plan, first + lane as u64, row, lane);
        }
        let metrics = lay.metrics..lay.metrics + lay.n_metrics;
        let mut slots: Vec<Slot> = self
            .lanes
            .iter_mut()
            .zip(rows.chunks_mut(lay.width))
            .enumerate()
            .filter(|(_, (l, _))| l.ready)
            .map(|(lane, (l, row))| Slot {
                sample: Sample {
                    key: plan.sample_key(first + lane as u64),
                    cl: &l.cl,
                    plant: &mut *l.plant,
                },
                out: &mut row[metrics.clone()],
                outcome: Outcome::Failed,
            })
            .collect();
        self.runner.run_group(&mut slots);
        let outcomes: Vec<Outcome> = slots.into_iter().map(|s| s.outcome).collect();
        let mut outcomes = outcomes.into_iter();
        for (l, row) in self.lanes.iter().zip(rows.chunks_mut(lay.width)) {
            if !l.ready {
                continue;
            }
            match outcomes.next() {
                Some(Outcome::Diverged) => row[lay.diverged] = 1.0,
                Some(Outcome::Infeasible) => row[lay.valid] = 0.0,
                _ => {}
            }
        }
    }

    /// Build, design and solve sample `index` into `row` in lane `lane`; whether its
    /// scenario is to run.
    fn prepare(&mut self, plan: &Plan, index: u64, row: &mut [f64], lane: usize) -> bool {
        let lay = self.layout;
        let (n, m) = plan.family.dims();
        let na = plan.n_aug;
        let Lane { plant, cl, .. } = &mut self.lanes[lane];
        row.iter_mut().for_each(|v| *v = f64::NAN);
        let np = plan.distributions.len();
        plan.sample_parameters(index, &mut row[..np]);
        let physical = plant.build(index, &row[..np], &mut self.a, &mut self.b);
        row[lay.valid] = physical as u8 as f64;
        row[lay.design_ok] = 0.0;
        row[lay.diverged] = 0.0;
        if !physical || !plant.operable() {
            return false;
        }
        // Embed the perturbed plant in the augmented structure (the rows of `B_aug` below
        // the plant stay zero).
        for j in 0..n {
            for i in 0..n {
                cl.a[i + j * na] = self.a[i + j * n];
            }
        }
        for j in 0..m {
            for i in 0..n {
                cl.b[i + j * na] = self.b[i + j * n];
            }
        }
        match &plan.gain {
            GainMode::Fixed(k) => cl.k.copy_from_slice(k),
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
                    a: &cl.a,
                    b: &cl.b,
                    eigenvalues,
                    desired: desired.as_deref(),
                    weights: weights.as_deref(),
                    method: *method,
                    free: *free,
                    state_names: &[],
                };
                // The sweep solves for the closed loop's spectrum below, so the design skips it.
                if self
                    .designer
                    .design_gain_into(&problem, &mut self.design)
                    .is_err()
                {
                    return false;
                }
                cl.k.copy_from_slice(&self.design.k);
                let at = lay.redesign.expect("redesign columns in redesign mode");
                row[at] = self.design.condition_number;
                row[at + 1..at + 1 + na].copy_from_slice(&self.design.residuals);
                if let Some(nominal) = &plan.feedforward {
                    // A redesign whose steady state does not exist (or, for the model law,
                    // whose rate no input reaches) is a failed design.
                    match Feedforward::new(cl, n, ErrorKind::Sweep)
                        .map(|ff| ff.with_kind(nominal.kind))
                        .and_then(|ff| ff.validate(na, cl.m, cl.p).map(|()| ff))
                    {
                        Ok(ff) => cl.feedforward = Some(ff),
                        Err(_) => return false,
                    }
                }
            }
        }
        row[lay.design_ok] = 1.0;

        // Closed-loop spectrum: of the continuous loop, or of the sampled one mapped to s.
        match &plan.sampling {
            None => {
                self.acl.copy_from_slice(&cl.a);
                for j in 0..na {
                    for i in 0..na {
                        self.acl[i + j * na] -= (0..m)
                            .map(|r| cl.b[i + r * na] * cl.k[r + j * m])
                            .sum::<f64>();
                    }
                }
            }
            Some(s) => {
                let phi = transition(&cl.a, &cl.b, &cl.k, na, m, s);
                self.acl.copy_from_slice(phi.as_slice());
            }
        }
        if self
            .eig
            .eigenvalues(&self.acl, &mut self.eigs, ErrorKind::Sweep)
            .is_err()
        {
            // A full design fails where this eigensolve of the same `A - B K` does.
            if plan.redesigns() && plan.sampling.is_none() {
                row[lay.design_ok] = 0.0;
            }
            return false;
        }
        if let Some(s) = &plan.sampling {
            self.eigs
                .iter_mut()
                .for_each(|z| *z = s_plane(*z, s.period));
        }
        row[lay.spectral_abscissa] = spectral_abscissa(&self.eigs);
        row[lay.min_damping] = min_damping(&self.eigs);
        for (k, e) in self.eigs.iter().enumerate() {
            row[lay.eigenvalues + 2 * k] = e.re;
            row[lay.eigenvalues + 2 * k + 1] = e.im;
        }

        if !plan.scenario.simulates() {
            return false;
        }
        if let SweepSaturation::Actuators = plan.saturation {
            if plant.actuators(&mut cl.saturation).is_err() {
                return false;
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mares;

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
            family: Box::new(MaresFamily::default()),
            distributions,
            seed: 7,
            n_aug: 5,
            a_aug: vec![0.0; 25],
            g: vec![],
            e: vec![],
            p: 0,
            gain: GainMode::Fixed(vec![0.0; 15]),
            scenario: Box::new(Spectrum),
            saturation: SweepSaturation::None,
            sampling: None,
            anti_windup: None,
            feedforward: None,
        }
    }

    fn sample_row(plan: &Plan, index: u64) -> Vec<f64> {
        let mut row = vec![0.0; plan.layout().width];
        Worker::new(plan, 1).group(plan, index, &mut row);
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

    /// A family written for this test: the scalar plant `x' = -p x + u`, `p` its one
    /// parameter. The engine must need nothing else to sweep it.
    #[derive(Debug)]
    struct Scalar {
        names: Vec<String>,
        inputs: Vec<String>,
    }

    impl Family for Scalar {
        fn parameter_names(&self) -> &[String] {
            &self.names
        }
        fn input_names(&self) -> &[String] {
            &self.inputs
        }
        fn dims(&self) -> (usize, usize) {
            (1, 1)
        }
        fn sampler(&self) -> Box<dyn Sampler + '_> {
            Box::new(ScalarSampler)
        }
    }

    struct ScalarSampler;

    impl Sampler for ScalarSampler {
        fn build(&mut self, _index: u64, params: &[f64], a: &mut [f64], b: &mut [f64]) -> bool {
            a[0] = -params[0];
            b[0] = 1.0;
            true
        }
    }

    fn scalar_plan(gain: GainMode, scenario: Box<dyn Scenario>) -> Plan {
        // One integrator of the tracking error: x_aug = [x, xi], xi' = r - x.
        Plan::new(Plan {
            family: Box::new(Scalar {
                names: vec!["p".into()],
                inputs: vec!["f".into()],
            }),
            distributions: vec![Distribution::Uniform {
                low: 0.5,
                high: 2.0,
            }],
            seed: 3,
            n_aug: 2,
            a_aug: vec![0.0, -1.0, 0.0, 0.0],
            g: vec![0.0, 1.0],
            e: vec![1.0, 0.0],
            p: 1,
            gain,
            scenario,
            saturation: SweepSaturation::None,
            sampling: None,
            anti_windup: None,
            feedforward: None,
        })
        .unwrap()
    }

    fn step_tracking() -> Box<dyn Scenario> {
        let step = crate::reference::Signal::new(vec![0.5], vec![0.0], vec![1.0], 0.0).unwrap();
        Box::new(Tracking::new(&[step], vec!["y".into()], 0.01, 500, 1e10).unwrap())
    }

    #[test]
    fn a_new_family_is_one_impl_and_its_spectrum_is_exact() {
        // u = -k1 x - k2 xi: closed loop [[-p - k1, -k2], [-1, 0]], trace -p - k1 and
        // determinant -k2, whatever p the sample drew.
        let (k1, k2) = (3.0, -2.0);
        let plan = scalar_plan(GainMode::Fixed(vec![k1, k2]), step_tracking());
        let lay = plan.layout();
        for i in 0..20 {
            let row = sample_row(&plan, i);
            let p = row[0];
            assert!((0.5..=2.0).contains(&p));
            let eig = |k: usize| {
                Complex::new(
                    row[lay.eigenvalues + 2 * k],
                    row[lay.eigenvalues + 2 * k + 1],
                )
            };
            let (l1, l2) = (eig(0), eig(1));
            let trace = l1.re + l2.re;
            let det = l1.re * l2.re - l1.im * l2.im;
            assert!((trace - (-p - k1)).abs() < 1e-12, "{trace}");
            assert!((det - (-k2)).abs() < 1e-12, "{det}");
            assert_eq!(row[lay.valid], 1.0);
            // The tracking metrics of the family's own input are there and finite.
            let peak = plan.columns().iter().position(|c| c == "peak_f").unwrap();
            assert!(row[peak].is_finite() && row[peak] > 0.0);
        }
    }

    #[test]
    fn tracking_rows_do_not_depend_on_groups_chunks_or_threads_and_are_simulate_s() {
        let (k1, k2) = (3.0, -2.0);
        let plan = scalar_plan(GainMode::Fixed(vec![k1, k2]), step_tracking());
        let lay = plan.layout();
        let rows = 21;
        let sweep = |start: u64, count: usize, threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut out = vec![0.0; count * lay.width];
            plan.run(start, &mut out, &pool);
            out
        };
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let whole = sweep(0, rows, 1);
        assert_eq!(bits(&sweep(0, rows, 2)), bits(&whole));
        // Other group boundaries: from sample 3 (groups 3..11, 11..19, ..), one at a time.
        assert_eq!(bits(&sweep(3, rows - 3, 2)), bits(&whole[3 * lay.width..]));
        for i in [0, 5, 20] {
            let alone = sweep(i as u64, 1, 1);
            assert_eq!(
                bits(&alone),
                bits(&whole[i * lay.width..(i + 1) * lay.width])
            );
        }
        // Each row's metrics are those of `simulate` on the sample's loop.
        let step = crate::reference::Signal::new(vec![0.5], vec![0.0], vec![1.0], 0.0).unwrap();
        let (refs, _) = crate::reference::GridReference::sample(&[step], 0.01, 500);
        for (i, row) in whole.chunks(lay.width).enumerate() {
            let cl = ClosedLoop {
                a: vec![-row[0], -1.0, 0.0, 0.0],
                b: vec![1.0, 0.0],
                k: vec![k1, k2],
                ..plan.closed_loop()
            };
            let mut acc = crate::metrics::MetricsAccumulator::default();
            let opts = crate::simulate::RunOptions {
                x0: &[0.0; 2],
                divergence_limit: 1e10,
            };
            crate::simulate::simulate(&cl, &refs, &opts, None, &mut acc).unwrap();
            let mut m = crate::metrics::Metrics::default();
            acc.finish(&mut m);
            let mut want = vec![0.0; lay.n_metrics];
            m.flatten(&mut want);
            let got = &row[lay.metrics..lay.metrics + lay.n_metrics];
            assert_eq!(bits(got), bits(&want), "sample {i}");
        }
    }

    #[test]
    fn columns_name_every_column_where_the_layout_puts_it() {
        let redesign = GainMode::Redesign {
            eigenvalues: vec![Complex::new(-1.0, 0.0), Complex::new(-2.0, 0.0)],
            desired: None,
            weights: None,
            method: Method::Cls,
            free: Free::MinNorm,
        };
        for (gain, scenario) in [
            (
                GainMode::Fixed(vec![1.0, -1.0]),
                Box::new(Spectrum) as Box<dyn Scenario>,
            ),
            (GainMode::Fixed(vec![1.0, -1.0]), step_tracking()),
            (redesign, step_tracking()),
        ] {
            let plan = scalar_plan(gain, scenario);
            let (lay, cols) = (plan.layout(), plan.columns());
            assert_eq!(cols.len(), lay.width);
            let unique: std::collections::HashSet<_> = cols.iter().collect();
            assert_eq!(unique.len(), cols.len(), "{cols:?}");
            assert_eq!(cols[lay.params], "p");
            assert_eq!(cols[lay.valid], "valid");
            assert_eq!(cols[lay.diverged], "diverged");
            assert_eq!(cols[lay.eigenvalues], "eigenvalue_re_1");
            if let Some(r) = lay.redesign {
                assert_eq!(cols[r], "condition_number");
                assert_eq!(cols[r + 2], "residual_v2");
            }
            if lay.n_metrics > 0 {
                assert_eq!(cols[lay.metrics], "overshoot_y");
                assert_eq!(cols[lay.eigenvalues - 1], "saturated_fraction_f");
            }
        }
    }

    #[test]
    fn mares_lever_arm_and_speed_are_the_named_parameters() {
        let family = MaresFamily::default();
        let names = family.parameter_names();
        let at = |n: &str| names.iter().position(|x| x == n).unwrap();
        let mut params = mares::nominal();
        params[at("l_v")] = 0.3;
        params[at("u0")] = 1.7;
        let mut sampler = family.sampler();
        let (mut a, mut b) = ([0.0; 25], [0.0; 15]);
        assert!(sampler.build(0, &params, &mut a, &mut b));
        assert_eq!(sampler.speed(), Some(1.7));
        let mut sat = Saturation::None;
        sampler.actuators(&mut sat).unwrap();
        match &sat {
            // M = l_v (F3 - F4): row 2 of the 3 x 4 allocation.
            Saturation::Allocation { alloc, .. } => {
                assert_eq!((alloc[2 + 2 * 3], alloc[2 + 3 * 3]), (0.3, -0.3))
            }
            other => panic!("{other:?}"),
        }
        // The same lever arm again keeps the saturation (no new pseudo-inverse); another one
        // replaces it.
        let pinv_at = |s: &Saturation| match s {
            Saturation::Allocation { pinv, .. } => pinv.as_ptr(),
            _ => std::ptr::null(),
        };
        let before = pinv_at(&sat);
        assert!(sampler.build(1, &params, &mut a, &mut b));
        sampler.actuators(&mut sat).unwrap();
        assert_eq!(pinv_at(&sat), before);
        params[at("l_v")] = 0.5;
        assert!(sampler.build(2, &params, &mut a, &mut b));
        sampler.actuators(&mut sat).unwrap();
        match &sat {
            Saturation::Allocation { alloc, .. } => assert_eq!(alloc[2 + 2 * 3], 0.5),
            other => panic!("{other:?}"),
        }
        params[at("m33")] = -1.0;
        assert!(!sampler.build(0, &params, &mut a, &mut b));
        assert!(family.unphysical(&params).unwrap().contains("m33"));
    }

    #[test]
    fn plans_refuse_what_their_family_or_scenario_cannot_do() {
        let entries = || {
            Box::new(
                Entries::new(
                    1,
                    vec![-1.0],
                    vec![1.0],
                    vec!["f".into()],
                    vec![Entry {
                        in_b: false,
                        row: 0,
                        col: 0,
                    }],
                    vec!["A[0,0]".into()],
                )
                .unwrap(),
            )
        };
        let plan = |family: Box<dyn Family>, scenario: Box<dyn Scenario>, saturation| Plan {
            family,
            distributions: vec![Distribution::Fixed(-1.0)],
            seed: 0,
            n_aug: 2,
            a_aug: vec![0.0, -1.0, 0.0, 0.0],
            g: vec![0.0, 1.0],
            e: vec![1.0, 0.0],
            p: 1,
            gain: GainMode::Fixed(vec![1.0, -1.0]),
            scenario,
            saturation,
            sampling: None,
            anti_windup: None,
            feedforward: None,
        };
        let err = |p: Plan| Plan::new(p).unwrap_err().message;
        assert!(
            err(plan(entries(), step_tracking(), SweepSaturation::Actuators))
                .contains("no actuator model")
        );
        assert!(err(plan(
            entries(),
            Box::new(Spectrum),
            SweepSaturation::Fixed(Saturation::None)
        ))
        .contains("only matters with a scenario"));
        assert!(Plan::new(plan(entries(), step_tracking(), SweepSaturation::None)).is_ok());
        let outside = Entries::new(
            1,
            vec![-1.0],
            vec![1.0],
            vec!["f".into()],
            vec![Entry {
                in_b: true,
                row: 0,
                col: 1,
            }],
            vec!["B[0,1]".into()],
        );
        assert!(outside.unwrap_err().message.contains("B[0,1] is outside"));
    }

    #[test]
    fn a_batch_runs_plant_i_as_sample_i_and_no_further() {
        // Two scalar plants x' = -p x + u, p = 1 and 4, under u = -x - 0 xi.
        let batch = Batch::new(1, vec![-1.0, -4.0], vec![1.0, 1.0], vec!["f".into()]).unwrap();
        let plan = Plan::new(Plan {
            family: Box::new(batch),
            distributions: vec![],
            seed: 0,
            n_aug: 1,
            a_aug: vec![0.0],
            g: vec![],
            e: vec![],
            p: 0,
            gain: GainMode::Fixed(vec![1.0]),
            scenario: Box::new(Spectrum),
            saturation: SweepSaturation::None,
            sampling: None,
            anti_windup: None,
            feedforward: None,
        })
        .unwrap();
        let lay = plan.layout();
        assert_eq!(sample_row(&plan, 0)[lay.spectral_abscissa], -2.0);
        assert_eq!(sample_row(&plan, 1)[lay.spectral_abscissa], -5.0);
        assert!(plan.check_range(0, 2).is_ok());
        assert!(plan.check_range(1, 2).is_err());
        assert!(plan.check_range(u64::MAX, 2).is_err());
        assert!(Batch::new(2, vec![0.0; 8], vec![0.0; 3], vec!["f".into()]).is_err());
    }
}
