//! Scenarios: what each sample runs after its spectrum, and the metric columns it fills.
//!
//! A [`Scenario`] names its metric columns and checks itself once against the plan's
//! nominal loop; each worker thread gets a [`Runner`] holding its buffers. A runner flies the
//! sample through the family's [`Sampler`] (`track` or `follow`), so the same scenario runs on
//! a linear plant and on a nonlinear truth model.

use std::fmt;

use super::family::Sampler;
use crate::bottom::follow::{DIVERGED, METRIC_NAMES as FOLLOW_METRICS};
use crate::bottom::{Follow, Seabed};
use crate::error::CoreError;
use crate::lanes::{Lanes, TruthLanes, LANES};
use crate::metrics::{Metrics, MetricsAccumulator, INPUT_METRIC_NAMES, OUTPUT_METRIC_NAMES};
use crate::random::StreamKey;
use crate::reference::{GridReference, Signal};
use crate::simulate::{ClosedLoop, RunOptions, RunSummary};
use crate::truth::Truth;

/// What each sample runs after its closed-loop spectrum.
pub trait Scenario: Send + Sync + fmt::Debug {
    /// Names of the metric columns, given the plant's input names.
    fn metric_names(&self, inputs: &[String]) -> Vec<String>;
    /// Whether samples are simulated (actuator limits only matter then).
    fn simulates(&self) -> bool {
        true
    }
    /// Check the scenario once against the plan's nominal augmented loop (zero gain).
    fn validate(&self, probe: &ClosedLoop) -> Result<(), CoreError>;
    /// Buffers for one worker thread whose loops have `n_aug` states.
    fn runner(&self, n_aug: usize) -> Box<dyn Runner + '_>;
    /// How many consecutive samples a worker prepares before it hands them to
    /// [`Runner::run_group`] together.
    fn group(&self) -> usize {
        1
    }
    /// Whether sampling the references on the grid moved a jump between grid points onto
    /// one (`simulate` reports the same, and the bindings warn of it).
    fn snapped(&self) -> bool {
        false
    }
}

/// One sample, built and designed, ready to run.
pub struct Sample<'a> {
    /// Key of the sample's random streams.
    pub key: StreamKey,
    /// The augmented closed loop: the sample's plant, gain and saturation.
    pub cl: &'a ClosedLoop,
    /// The family's builder holding the sample, which flies the loop.
    pub plant: &'a mut dyn Sampler,
}

impl Sample<'_> {
    /// The same sample, borrowed for one run.
    pub fn reborrow(&mut self) -> Sample<'_> {
        Sample {
            key: self.key,
            cl: self.cl,
            plant: &mut *self.plant,
        }
    }
}

/// A sample of a group with where its metrics go and, once run, how its run ended.
pub struct Slot<'a> {
    pub sample: Sample<'a>,
    /// The sample's metric columns.
    pub out: &'a mut [f64],
    pub outcome: Outcome,
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Metrics written.
    Done,
    /// Stopped at the divergence limit; metrics stay NaN.
    Diverged,
    /// The run could not be evaluated; metrics stay NaN.
    Failed,
    /// The sample cannot fly the scenario (e.g. its forward speed is not positive): it is
    /// not a plant the statistics can use.
    Infeasible,
}

/// One worker thread's scenario state.
pub trait Runner {
    /// Run `sample`, writing its metrics to `out` (one value per metric name).
    fn run(&mut self, sample: Sample<'_>, out: &mut [f64]) -> Outcome;

    /// Run a group of samples (each built by its own [`Sampler`]), setting each slot's
    /// metrics and outcome. The default runs them one by one; a runner may fly them
    /// together as long as each sample's result is the one [`Runner::run`] gives it.
    fn run_group(&mut self, group: &mut [Slot<'_>]) {
        for slot in group {
            slot.outcome = self.run(slot.sample.reborrow(), slot.out);
        }
    }
}

/// The closed-loop spectrum only; no metric columns.
#[derive(Clone, Copy, Debug, Default)]
pub struct Spectrum;

impl Scenario for Spectrum {
    fn metric_names(&self, _inputs: &[String]) -> Vec<String> {
        Vec::new()
    }

    fn simulates(&self) -> bool {
        false
    }

    fn validate(&self, _probe: &ClosedLoop) -> Result<(), CoreError> {
        Ok(())
    }

    fn runner(&self, _n_aug: usize) -> Box<dyn Runner + '_> {
        Box::new(Spectrum)
    }
}

impl Runner for Spectrum {
    fn run(&mut self, _sample: Sample<'_>, _out: &mut [f64]) -> Outcome {
        Outcome::Done
    }
}

/// Largest reference grid a tracking scenario builds, bytes.
const MAX_GRID_BYTES: u128 = 8 << 30;

/// A reference-tracking run from the linearisation point ([`crate::metrics`] metrics per
/// tracked output, then per input).
#[derive(Clone, Debug)]
pub struct Tracking {
    refs: GridReference,
    outputs: Vec<String>,
    divergence_limit: f64,
    snapped: bool,
}

impl Tracking {
    /// The references of the tracked `outputs` (one signal each) sampled on `n_steps` steps
    /// of `dt`; a run whose `max |x|` exceeds `divergence_limit` stops as diverged.
    pub fn new(
        signals: &[Signal],
        outputs: Vec<String>,
        dt: f64,
        n_steps: usize,
        divergence_limit: f64,
    ) -> Result<Self, CoreError> {
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(CoreError::sweep(format!(
                "dt must be positive and finite, got {dt}"
            )));
        }
        // `start`, `mid`, `end` and `rate` of `GridReference`.
        let bytes = (n_steps as u128 + 1) * 4 * signals.len() as u128 * 8;
        if n_steps == 0 || bytes > MAX_GRID_BYTES {
            return Err(CoreError::sweep(format!(
                "a scenario grid of {n_steps} steps is empty or too large (its references \
                 would need {:.1} GiB); shorten the scenario or increase dt",
                bytes as f64 / (1u64 << 30) as f64
            )));
        }
        if signals.len() != outputs.len() {
            return Err(CoreError::sweep(format!(
                "{} reference signals for {} output names",
                signals.len(),
                outputs.len()
            )));
        }
        if divergence_limit.is_nan() || divergence_limit <= 0.0 {
            return Err(CoreError::sweep("divergence_limit must be positive"));
        }
        let (refs, snapped) = GridReference::sample(signals, dt, n_steps);
        Ok(Tracking {
            refs,
            outputs,
            divergence_limit,
            snapped,
        })
    }
}

impl Scenario for Tracking {
    fn snapped(&self) -> bool {
        self.snapped
    }

    fn metric_names(&self, inputs: &[String]) -> Vec<String> {
        let per = |names: &[String], metrics: &[&str]| -> Vec<String> {
            names
                .iter()
                .flat_map(|n| metrics.iter().map(move |m| format!("{m}_{n}")))
                .collect()
        };
        let mut names = per(&self.outputs, &OUTPUT_METRIC_NAMES);
        names.extend(per(inputs, &INPUT_METRIC_NAMES));
        names
    }

    fn validate(&self, probe: &ClosedLoop) -> Result<(), CoreError> {
        if self.refs.p != probe.p {
            return Err(CoreError::sweep(format!(
                "the scenario has references for {} outputs, the design tracks {}",
                self.refs.p, probe.p
            )));
        }
        probe.check_step(self.refs.h, crate::ErrorKind::Sweep)
    }

    fn runner(&self, n_aug: usize) -> Box<dyn Runner + '_> {
        Box::new(TrackingRunner {
            scenario: self,
            acc: MetricsAccumulator::default(),
            metrics: Metrics::default(),
            x0: vec![0.0; n_aug],
            lanes: Lanes::new(),
            accs: Vec::new(),
            results: Vec::new(),
            linear: Vec::new(),
            truth_lanes: TruthLanes::new(),
            truth: Vec::new(),
        })
    }

    /// A lane kernel's worth: linear samples, and samples on a truth model, fly together
    /// ([`crate::lanes`]).
    fn group(&self) -> usize {
        LANES
    }
}

struct TrackingRunner<'a> {
    scenario: &'a Tracking,
    acc: MetricsAccumulator,
    metrics: Metrics,
    x0: Vec<f64>,
    /// A group's lane runs: buffers, one accumulator and result per linear sample, and
    /// which slots those are.
    lanes: Lanes,
    accs: Vec<MetricsAccumulator>,
    results: Vec<Result<RunSummary, CoreError>>,
    linear: Vec<usize>,
    /// Truth-model runs' buffers, and which slots those are.
    truth_lanes: TruthLanes,
    truth: Vec<usize>,
}

/// The outcome of a run that left `result` and its metrics in `acc`; the metrics of a
/// finished run are written to `out`.
fn conclude(
    result: &Result<RunSummary, CoreError>,
    acc: &MetricsAccumulator,
    metrics: &mut Metrics,
    out: &mut [f64],
) -> Outcome {
    match result {
        Ok(summary) if !summary.diverged => {
            acc.finish(metrics);
            metrics.flatten(out);
            Outcome::Done
        }
        Ok(_) => Outcome::Diverged,
        Err(_) => Outcome::Failed,
    }
}

impl Runner for TrackingRunner<'_> {
    fn run(&mut self, sample: Sample<'_>, out: &mut [f64]) -> Outcome {
        let opts = RunOptions {
            x0: &self.x0,
            divergence_limit: self.scenario.divergence_limit,
        };
        let result = sample
            .plant
            .track(sample.cl, &self.scenario.refs, &opts, &mut self.acc);
        conclude(&result, &self.acc, &mut self.metrics, out)
    }

    /// The samples of linear families fly through [`Lanes`], which gives each the run
    /// [`Sampler::track`]'s default gives it, those with a truth model through
    /// [`TruthLanes`], which gives each its [`simulate_truth`] run; the others one by one.
    ///
    /// [`simulate_truth`]: crate::truth::simulate_truth
    fn run_group(&mut self, group: &mut [Slot<'_>]) {
        self.linear.clear();
        self.truth.clear();
        for (i, slot) in group.iter_mut().enumerate() {
            if slot.sample.plant.tracks_linear() {
                self.linear.push(i);
            } else if slot.sample.plant.truth().is_some() {
                self.truth.push(i);
            } else {
                slot.outcome = self.run(slot.sample.reborrow(), slot.out);
            }
        }
        self.run_truths(group);
        let loops: Vec<&ClosedLoop> = self.linear.iter().map(|&i| group[i].sample.cl).collect();
        self.accs
            .resize_with(loops.len(), MetricsAccumulator::default);
        let opts = RunOptions {
            x0: &self.x0,
            divergence_limit: self.scenario.divergence_limit,
        };
        let accs = &mut self.accs[..loops.len()];
        self.lanes
            .simulate(&loops, &self.scenario.refs, &opts, accs, &mut self.results);
        for (k, &i) in self.linear.iter().enumerate() {
            let slot = &mut group[i];
            slot.outcome = conclude(&self.results[k], &self.accs[k], &mut self.metrics, slot.out);
        }
    }
}

impl TrackingRunner<'_> {
    /// Fly the group's samples `self.truth` on their truth models through [`TruthLanes`].
    fn run_truths(&mut self, group: &mut [Slot<'_>]) {
        if self.truth.is_empty() {
            return;
        }
        let (slots, loops): (Vec<usize>, Vec<(&ClosedLoop, Truth)>) = self
            .truth
            .iter()
            .filter_map(|&i| Some((i, (group[i].sample.cl, group[i].sample.plant.truth()?))))
            .unzip();
        self.accs
            .resize_with(loops.len(), MetricsAccumulator::default);
        let opts = RunOptions {
            x0: &self.x0,
            divergence_limit: self.scenario.divergence_limit,
        };
        let accs = &mut self.accs[..loops.len()];
        self.truth_lanes
            .simulate(&loops, &self.scenario.refs, &opts, accs, &mut self.results);
        for (k, &i) in slots.iter().enumerate() {
            let slot = &mut group[i];
            slot.outcome = conclude(&self.results[k], &self.accs[k], &mut self.metrics, slot.out);
        }
    }
}

/// A bottom-following run ([`crate::bottom::follow()`] metrics but `diverged`, which is the
/// table's own flag). Sample `i` flies with the sensor stream `(seed, i)` and, with
/// `vary_terrain`, random terrain from the terrain stream `(seed, i)` ([`crate::random`]),
/// at the sample's own forward speed if its family has one ([`Sampler::speed`]).
#[derive(Clone, Debug)]
pub struct Following {
    /// The run; its seed and, for a family with a speed, its speed are each sample's.
    pub spec: Follow,
    /// Whether each sample draws its own terrain (a random profile's seed is then ignored).
    pub vary_terrain: bool,
}

impl Scenario for Following {
    fn metric_names(&self, inputs: &[String]) -> Vec<String> {
        let mut names: Vec<String> = FOLLOW_METRICS
            .iter()
            .enumerate()
            .filter(|&(k, _)| k != DIVERGED)
            .map(|(_, n)| n.to_string())
            .collect();
        for metric in ["peak", "saturated_fraction"] {
            names.extend(inputs.iter().map(|i| format!("{metric}_{i}")));
        }
        names
    }

    fn validate(&self, probe: &ClosedLoop) -> Result<(), CoreError> {
        // Building the seabed once catches profiles too fine for the run's length.
        let (lo, hi) = self.spec.seabed_range();
        self.spec
            .validate(probe)
            .and_then(|_| Seabed::new(&self.spec.profile, lo, hi))
            .and_then(|seabed| self.spec.start_depth(&seabed))
            .map(|_| ())
            .map_err(|e| CoreError::sweep(e.message))
    }

    fn runner(&self, _n_aug: usize) -> Box<dyn Runner + '_> {
        Box::new(FollowingRunner {
            scenario: self,
            run: self.spec.clone(),
        })
    }
}

struct FollowingRunner<'a> {
    scenario: &'a Following,
    /// The run this thread flies, cloned once: each sample sets only its own seed, speed
    /// and, with `vary_terrain`, terrain.
    run: Follow,
}

impl Runner for FollowingRunner<'_> {
    fn run(&mut self, sample: Sample<'_>, out: &mut [f64]) -> Outcome {
        let (spec, run) = (&self.scenario.spec, &mut self.run);
        run.seed = sample.key;
        if self.scenario.vary_terrain {
            run.profile = spec.profile.with_seed(sample.key);
        }
        run.speed = sample.plant.speed().unwrap_or(spec.speed);
        match sample.plant.follow(sample.cl, run) {
            Ok(result) if result.values[DIVERGED] != 0.0 => Outcome::Diverged,
            Ok(result) => {
                let (head, tail) = result.values.split_at(DIVERGED);
                out[..DIVERGED].copy_from_slice(head);
                out[DIVERGED..].copy_from_slice(&tail[1..]);
                Outcome::Done
            }
            // E.g. a sample whose u0 <= 0, or whose faster u0 needs a seabed beyond the
            // point limit.
            Err(_) => Outcome::Infeasible,
        }
    }
}
