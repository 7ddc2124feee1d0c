//! Plant families: what a sample's parameter vector means.
//!
//! A [`Family`] names its parameters and inputs and hands each worker thread a [`Sampler`],
//! which builds one sample's plant at a time into the worker's buffers and answers for that
//! sample what only the family knows: its actuator limits, its forward speed, and how a
//! closed loop around it is integrated. The engine ([`super::Plan`]) knows nothing else about
//! plants, so a new family is one more implementation of these two traits.

use std::fmt;

use crate::bottom::{follow, follow_truth, Follow, FollowMetrics};
use crate::error::CoreError;
use crate::mares;
use crate::metrics::MetricsAccumulator;
use crate::reference::GridReference;
use crate::simulate::{simulate, ClosedLoop, RunOptions, RunSummary, Saturation};
use crate::truth::{simulate_truth, Truth};
use crate::vehicle::{self, Trim, Vehicle, N_LINEAR_STATES};

/// A family of plants indexed by a parameter vector (one sample's draws).
pub trait Family: Send + Sync + fmt::Debug {
    /// Names of the parameters, in the order of the plan's distributions (the first columns
    /// of the table).
    fn parameter_names(&self) -> &[String];
    /// Names of the plant's inputs (the per-input metric columns).
    fn input_names(&self) -> &[String];
    /// States `n` (before integrator augmentation) and inputs `m` of every plant.
    fn dims(&self) -> (usize, usize);
    /// Whether [`Sampler::actuators`] gives each sample its own actuator limits.
    fn has_actuators(&self) -> bool {
        false
    }
    /// How many plants the family holds, if it is a finite batch (sample `i` is plant `i`).
    fn n_plants(&self) -> Option<u64> {
        None
    }
    /// A builder for one worker thread.
    fn sampler(&self) -> Box<dyn Sampler + '_>;
}

/// One worker thread's plant builder. It keeps the sample it built last; every other method
/// answers for that sample.
pub trait Sampler {
    /// Build sample `index` from its parameters: its plant (for a nonlinear family, the
    /// linearisation about the sample's trim) into `a` (`n x n`) and `b` (`n x m`),
    /// column-major. `false` if the parameters are not physical.
    fn build(&mut self, index: u64, params: &[f64], a: &mut [f64], b: &mut [f64]) -> bool;

    /// Set `sat` to the sample's actuator saturation; only called when
    /// [`Family::has_actuators`]. `sat` holds what the thread's previous sample ran with, so
    /// an implementation can keep it (and its pseudo-inverse) when the actuators did not
    /// change, without allocating.
    fn actuators(&mut self, _sat: &mut Saturation) -> Result<(), CoreError> {
        Err(CoreError::sweep("this plant family has no actuator model"))
    }

    /// The sample's forward speed (m/s), if the family has it as a parameter; bottom
    /// following then flies at it.
    fn speed(&self) -> Option<f64> {
        None
    }

    /// Whether the physical sample just built can be operated: a nonlinear family's vehicle
    /// must trim. A sample that cannot counts as a failure of every criterion (it is
    /// physical), not as a sample left out.
    fn operable(&self) -> bool {
        true
    }

    /// Whether [`Sampler::track`] is the default, the linear loop of `cl` alone: a scenario
    /// may then fly the sample together with other samples' loops ([`crate::lanes`]), from
    /// `cl` alone. A family that overrides `track` returns `false`.
    fn tracks_linear(&self) -> bool {
        true
    }

    /// The truth model a nonlinear family's [`Sampler::track`] flies `cl` on
    /// ([`simulate_truth`] of it, whose result `track` must be), if it has one and the sample
    /// flies: a scenario may then fly the sample together with other samples' truth loops
    /// ([`crate::lanes::TruthLanes`]).
    fn truth(&self) -> Option<Truth<'_>> {
        None
    }

    /// A tracking run of `cl` (the sample's augmented loop with its gain and saturation).
    /// The default integrates the linear loop; a nonlinear family overrides it to integrate
    /// its own dynamics under the controller of `cl`.
    fn track(
        &mut self,
        cl: &ClosedLoop,
        refs: &GridReference,
        opts: &RunOptions,
        acc: &mut MetricsAccumulator,
    ) -> Result<RunSummary, CoreError> {
        simulate(cl, refs, opts, None, acc)
    }

    /// A bottom-following run of `cl`; the same contract as [`Sampler::track`].
    fn follow(&mut self, cl: &ClosedLoop, spec: &Follow) -> Result<FollowMetrics, CoreError> {
        follow(cl, spec, None)
    }
}

fn strings(names: &[&str]) -> Vec<String> {
    names.iter().map(|s| s.to_string()).collect()
}

/// The MARES diving model in its 11 physical parameters ([`mares::PARAMETER_NAMES`]), with
/// its four thrusters at the sample's lever arm `l_v` and bottom following at the sample's
/// `u0`.
#[derive(Clone, Debug)]
pub struct MaresFamily {
    names: Vec<String>,
    inputs: Vec<String>,
    positive: Vec<usize>,
    u0: usize,
    l_v: usize,
}

impl Default for MaresFamily {
    fn default() -> Self {
        let names = strings(&mares::PARAMETER_NAMES);
        let at = |name: &str| {
            names
                .iter()
                .position(|n| n == name)
                .expect("a MARES parameter name")
        };
        MaresFamily {
            positive: mares::POSITIVE_PARAMETERS.iter().map(|n| at(n)).collect(),
            u0: at("u0"),
            l_v: at("l_v"),
            inputs: strings(&mares::INPUT_NAMES),
            names,
        }
    }
}

impl MaresFamily {
    /// Why `params` are not a physical MARES (a mass, inertia or lever arm not positive, or
    /// a value not finite), or `None` if they are.
    pub fn unphysical(&self, params: &[f64]) -> Option<String> {
        // A NaN draw must not pass as physical.
        let not_positive = |v: f64| v.is_nan() || v <= 0.0;
        if let Some(&i) = self.positive.iter().find(|&&i| not_positive(params[i])) {
            return Some(format!(
                "MaresParameters.{} must be positive, got {}",
                self.names[i], params[i]
            ));
        }
        if params.iter().any(|v| !v.is_finite()) {
            return Some("MaresParameters must be finite".into());
        }
        None
    }
}

impl Family for MaresFamily {
    fn parameter_names(&self) -> &[String] {
        &self.names
    }

    fn input_names(&self) -> &[String] {
        &self.inputs
    }

    fn dims(&self) -> (usize, usize) {
        (mares::N_STATES, mares::N_INPUTS)
    }

    fn has_actuators(&self) -> bool {
        true
    }

    fn sampler(&self) -> Box<dyn Sampler + '_> {
        Box::new(MaresSampler {
            family: self,
            params: [0.0; 11],
        })
    }
}

struct MaresSampler<'a> {
    family: &'a MaresFamily,
    params: [f64; 11],
}

impl Sampler for MaresSampler<'_> {
    fn build(&mut self, _index: u64, params: &[f64], a: &mut [f64], b: &mut [f64]) -> bool {
        self.params.copy_from_slice(params);
        mares::diving_model(&self.params, a, b);
        self.family.unphysical(params).is_none()
    }

    /// `|F_i| <= THRUSTER_LIMIT` behind the allocation with the sample's lever arm; kept as
    /// it is when the lever arm is the previous sample's (e.g. not uncertain).
    fn actuators(&mut self, sat: &mut Saturation) -> Result<(), CoreError> {
        let mut p = [0.0; mares::N_INPUTS * mares::N_THRUSTERS];
        mares::allocation(self.params[self.family.l_v], &mut p);
        if matches!(sat, Saturation::Allocation { alloc, .. } if alloc[..] == p[..]) {
            return Ok(());
        }
        let limit = mares::THRUSTER_LIMIT;
        *sat = Saturation::allocation(
            mares::N_INPUTS,
            p.to_vec(),
            vec![-limit; mares::N_THRUSTERS],
            vec![limit; mares::N_THRUSTERS],
        )?;
        Ok(())
    }

    fn speed(&self) -> Option<f64> {
        Some(self.params[self.family.u0])
    }
}

/// Which matrix entry a parameter replaces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Entry {
    /// `B` if true, else `A`.
    pub in_b: bool,
    /// Row and column of the entry in its matrix.
    pub row: usize,
    pub col: usize,
}

/// A linear plant whose parameters are entries of its `A` and `B`; the others stay nominal.
#[derive(Clone, Debug)]
pub struct Entries {
    n: usize,
    m: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    entries: Vec<Entry>,
    names: Vec<String>,
    inputs: Vec<String>,
}

impl Entries {
    /// The nominal plant `a` (`n x n`), `b` (`n x m`, column-major, `m = inputs.len()`) and
    /// one named entry per parameter.
    pub fn new(
        n: usize,
        a: Vec<f64>,
        b: Vec<f64>,
        inputs: Vec<String>,
        entries: Vec<Entry>,
        names: Vec<String>,
    ) -> Result<Self, CoreError> {
        let m = inputs.len();
        if a.len() != n * n || b.len() != n * m {
            return Err(CoreError::sweep(format!(
                "the plant needs A {n} x {n} and B {n} x {m} ({m} input names), got {} and {} \
                 entries",
                a.len(),
                b.len()
            )));
        }
        if let Some(e) = entries
            .iter()
            .find(|e| e.row >= n || e.col >= if e.in_b { m } else { n })
        {
            return Err(CoreError::sweep(format!(
                "the uncertain entry {}[{},{}] is outside the matrix (A {n} x {n}, B {n} x {m})",
                if e.in_b { "B" } else { "A" },
                e.row,
                e.col
            )));
        }
        if names.len() != entries.len() {
            return Err(CoreError::sweep(format!(
                "{} parameter names for {} uncertain entries",
                names.len(),
                entries.len()
            )));
        }
        Ok(Entries {
            n,
            m,
            a,
            b,
            entries,
            names,
            inputs,
        })
    }
}

impl Family for Entries {
    fn parameter_names(&self) -> &[String] {
        &self.names
    }

    fn input_names(&self) -> &[String] {
        &self.inputs
    }

    fn dims(&self) -> (usize, usize) {
        (self.n, self.m)
    }

    fn sampler(&self) -> Box<dyn Sampler + '_> {
        Box::new(EntriesSampler(self))
    }
}

struct EntriesSampler<'a>(&'a Entries);

impl Sampler for EntriesSampler<'_> {
    fn build(&mut self, _index: u64, params: &[f64], a: &mut [f64], b: &mut [f64]) -> bool {
        let f = self.0;
        a.copy_from_slice(&f.a);
        b.copy_from_slice(&f.b);
        for (e, &v) in f.entries.iter().zip(params) {
            let m = if e.in_b { &mut *b } else { &mut *a };
            m[e.row + e.col * f.n] = v;
        }
        params.iter().all(|v| v.is_finite())
    }
}

/// Linear plants given one by one (no parameters): sample `i` is plant `i`, a family a user
/// generated outside the library.
#[derive(Clone, Debug)]
pub struct Batch {
    n: usize,
    m: usize,
    count: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    inputs: Vec<String>,
}

impl Batch {
    /// `a` holds the plants' `n x n` state matrices one after another, `b` as many `n x m`
    /// input matrices (`m = inputs.len()`), each column-major.
    pub fn new(n: usize, a: Vec<f64>, b: Vec<f64>, inputs: Vec<String>) -> Result<Self, CoreError> {
        let m = inputs.len();
        let count = if n == 0 { 0 } else { a.len() / (n * n) };
        if count == 0 || a.len() != count * n * n || b.len() != count * n * m {
            return Err(CoreError::sweep(format!(
                "a batch needs N >= 1 state matrices of {n} x {n} and as many input matrices of \
                 {n} x {m}; got {} and {} values",
                a.len(),
                b.len()
            )));
        }
        Ok(Batch {
            n,
            m,
            count,
            a,
            b,
            inputs,
        })
    }
}

impl Family for Batch {
    fn parameter_names(&self) -> &[String] {
        &[]
    }

    fn input_names(&self) -> &[String] {
        &self.inputs
    }

    fn dims(&self) -> (usize, usize) {
        (self.n, self.m)
    }

    fn n_plants(&self) -> Option<u64> {
        Some(self.count as u64)
    }

    fn sampler(&self) -> Box<dyn Sampler + '_> {
        Box::new(BatchSampler(self))
    }
}

struct BatchSampler<'a>(&'a Batch);

impl Sampler for BatchSampler<'_> {
    fn build(&mut self, index: u64, _params: &[f64], a: &mut [f64], b: &mut [f64]) -> bool {
        let f = self.0;
        let Some(k) = usize::try_from(index).ok().filter(|&k| k < f.count) else {
            return false;
        };
        let (na, nb) = (f.n * f.n, f.n * f.m);
        a.copy_from_slice(&f.a[k * na..(k + 1) * na]);
        b.copy_from_slice(&f.b[k * nb..(k + 1) * nb]);
        a.iter().chain(b.iter()).all(|v| v.is_finite())
    }
}

/// The nonlinear vehicle as truth model: its whole parameter vector
/// ([`vehicle::Model::parameter_names`]) is the sample's, the vehicle is trimmed at the
/// family's speed `u0`, its linearisation there is the sample's plant (for the spectrum and a
/// redesign), and tracking and bottom-following runs fly the controller on the nonlinear
/// dynamics ([`simulate_truth`], [`follow_truth`]). The controller's operating point (the
/// `x_trim`, `u_trim` it takes deviations from, and the state runs start at) is the family's
/// fixed one when given, the nominal controller on every vehicle, else each sample's own trim.
/// A vehicle that does not trim (within its actuator limits) is physical but not operable.
/// Its own actuators are [`Vehicle::saturation`].
#[derive(Clone, Debug)]
pub struct VehicleFamily {
    model: vehicle::Model,
    u0: f64,
    operating_point: Option<Trim>,
    names: Vec<String>,
    inputs: Vec<String>,
}

impl VehicleFamily {
    /// The family of `model`'s vehicles trimmed at `u0` (m/s, positive and finite), flown
    /// about `operating_point` (finite, of the model's sizes) or about each one's own trim.
    pub fn new(
        model: vehicle::Model,
        u0: f64,
        operating_point: Option<Trim>,
    ) -> Result<Self, CoreError> {
        if !(u0.is_finite() && u0 > 0.0) {
            return Err(CoreError::sweep(format!(
                "the trim speed u0 must be positive and finite, got {u0}"
            )));
        }
        let inputs = strings(model.input_names());
        if let Some(t) = &operating_point {
            if t.inputs.len() != inputs.len()
                || t.state.iter().chain(&t.inputs).any(|v| !v.is_finite())
            {
                return Err(CoreError::sweep(format!(
                    "the operating point needs {} finite states and {} finite inputs",
                    t.state.len(),
                    inputs.len()
                )));
            }
        }
        Ok(VehicleFamily {
            model,
            u0,
            operating_point,
            names: strings(&model.parameter_names()),
            inputs,
        })
    }
}

impl Family for VehicleFamily {
    fn parameter_names(&self) -> &[String] {
        &self.names
    }

    fn input_names(&self) -> &[String] {
        &self.inputs
    }

    fn dims(&self) -> (usize, usize) {
        (N_LINEAR_STATES, self.inputs.len())
    }

    fn has_actuators(&self) -> bool {
        true
    }

    fn sampler(&self) -> Box<dyn Sampler + '_> {
        Box::new(VehicleSampler {
            family: self,
            vehicle: None,
            trim: None,
        })
    }
}

struct VehicleSampler<'a> {
    family: &'a VehicleFamily,
    vehicle: Option<Vehicle>,
    trim: Option<Trim>,
}

/// The controller's plant states `u, w, q, theta, z` are the vehicle's first five.
const LINEAR_STATES: [usize; N_LINEAR_STATES] = [0, 1, 2, 3, 4];

impl VehicleSampler<'_> {
    /// The sample's vehicle about the controller's operating point.
    fn truth_of<'v>(&'v self, v: &'v Vehicle, own: &'v Trim) -> Truth<'v> {
        let trim = self.family.operating_point.as_ref().unwrap_or(own);
        Truth {
            plant: v,
            x_trim: &trim.state,
            u_trim: &trim.inputs,
            states: &LINEAR_STATES,
        }
    }

    fn flying(&self) -> Result<(&Vehicle, &Trim), CoreError> {
        match (&self.vehicle, &self.trim) {
            (Some(v), Some(t)) => Ok((v, t)),
            _ => Err(CoreError::sweep("the sample's vehicle does not trim")),
        }
    }
}

impl Sampler for VehicleSampler<'_> {
    fn build(&mut self, _index: u64, params: &[f64], a: &mut [f64], b: &mut [f64]) -> bool {
        self.trim = None;
        self.vehicle = Vehicle::new(self.family.model, params).ok();
        let Some(v) = &self.vehicle else {
            return false;
        };
        self.trim = v.trim(self.family.u0).ok();
        if let Some(trim) = &self.trim {
            let (la, lb) = v.linearize(trim);
            a.copy_from_slice(&la);
            b.copy_from_slice(&lb);
        }
        true
    }

    fn operable(&self) -> bool {
        self.trim.is_some()
    }

    fn actuators(&mut self, sat: &mut Saturation) -> Result<(), CoreError> {
        *sat = self.flying()?.0.saturation();
        Ok(())
    }

    fn speed(&self) -> Option<f64> {
        Some(self.family.u0)
    }

    fn tracks_linear(&self) -> bool {
        false
    }

    fn truth(&self) -> Option<Truth<'_>> {
        let (v, trim) = self.flying().ok()?;
        Some(self.truth_of(v, trim))
    }

    fn track(
        &mut self,
        cl: &ClosedLoop,
        refs: &GridReference,
        opts: &RunOptions,
        acc: &mut MetricsAccumulator,
    ) -> Result<RunSummary, CoreError> {
        let (v, trim) = self.flying()?;
        simulate_truth(cl, &self.truth_of(v, trim), refs, opts, None, acc)
    }

    fn follow(&mut self, cl: &ClosedLoop, spec: &Follow) -> Result<FollowMetrics, CoreError> {
        let (v, trim) = self.flying()?;
        follow_truth(cl, &self.truth_of(v, trim), spec, None)
    }
}
