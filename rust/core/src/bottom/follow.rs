//! The bottom-following loop: the tracking closed loop integrated with RK4 at the simulation
//! step, the altimeter pinging, the estimator fusing and the reference generator updating at
//! their own rates, with the references held between updates (sample-and-hold). A
//! feedforward ([`crate::feedforward`]) takes the generator's rate over its last update as the
//! references' rate (the ramp law's ramp part integrates these rates, so the held
//! references' staircase never enters it); the observation at `t_k` (and so a sampled controller's sample) sees the
//! references held over the previous step, before the generator's update at `t_k`.
//!
//! The plant is linear about a depth `z0` (the vehicle starts at rest at `initial_altitude`
//! above the bottom below it): absolute depth `z0 + z`, references passed as `r - z0`.
//! Along track `x' = u0 + u` (surge perturbation `u`), integrated with the trapezoidal rule on
//! the RK4 grid (`u` is smooth and small, the error is far below the sensor noise).
//!
//! On a truth model ([`follow_truth`]) the same loop reads the vehicle's own state: its depth
//! below the start (the trim's depth) plus `z0`, its absolute pitch (what the beams see), and
//! the along-track position it integrates itself (exact kinematics). References stay
//! deviations from the trim: the guidance's pitch is the attitude change from level flight
//! (a vehicle that trims nose-down, as REMUS 100 does, cannot hold an absolute 0 at speed).

use nalgebra::{DefaultAllocator, Dim};

use super::altimeter::{Altimeter, Echo};
use super::estimator::{BottomEstimator, EstimatorConfig, Verdict};
use super::guidance::{BottomView, GuidanceConfig, ReferenceGenerator};
use super::seabed::{Profile, Seabed};
use crate::error::CoreError;
use crate::random::{stream, Purpose, StreamKey};
use crate::simulate::{integrate, ClosedLoop, Integration, KernelAlloc, Step, Stepper};
use crate::truth::{Truth, TruthStepper};

/// Longest run accepted (steps of dt).
pub const MAX_STEPS: usize = 100_000_000;

/// Columns of the per-step recording (then one column per plant input).
pub const COLUMNS: [&str; 16] = [
    "t",
    "x",
    "depth",
    "pitch",
    "bottom",
    "bottom_estimate",
    "slope_estimate",
    "bottom_variance",
    "slope_variance",
    "bottom_slope_covariance",
    "altitude",
    "altitude_estimate",
    "depth_reference",
    "pitch_reference",
    "lost",
    "safety",
];

/// Columns of the echo log: one row per beam per ping. `verdict`: 0 no echo, 1 accepted,
/// 2 rejected, 3 (re)started the estimator. `hit_x`, `hit_depth`: the echo placed on the beam
/// axis, as a user of the raw ranges would plot it.
pub const ECHO_COLUMNS: [&str; 9] = [
    "t",
    "beam",
    "axis",
    "range",
    "true_range",
    "outlier",
    "verdict",
    "hit_x",
    "hit_depth",
];

/// Scalar metrics of a run (see [`FollowMetrics`] for the per-input ones that follow).
pub const METRIC_NAMES: [&str; 19] = [
    "altitude_error_rms",
    "altitude_error_max",
    "min_altitude",
    "hit_bottom",
    "strike_time",
    "pitch_error_rms",
    "pitch_error_max",
    "echoes",
    "accepted",
    "rejected",
    "restarts",
    "dropouts",
    "outliers",
    "outliers_rejected",
    "lost_time",
    "safety_time",
    "distance",
    "off_profile_time",
    "diverged",
];

/// Index of `diverged` in [`METRIC_NAMES`].
pub const DIVERGED: usize = METRIC_NAMES.len() - 1;

/// Where the tracking loop's states and references are.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Channels {
    /// Surge perturbation state, if the plant has one.
    pub surge: Option<usize>,
    pub pitch: usize,
    pub depth: usize,
    /// Indices of the pitch and depth references in `r`.
    pub pitch_reference: usize,
    pub depth_reference: usize,
}

/// A bottom-following run.
#[derive(Clone, Debug)]
pub struct Follow {
    pub profile: Profile,
    pub altimeter: Altimeter,
    pub estimator: EstimatorConfig,
    pub guidance: GuidanceConfig,
    pub channels: Channels,
    /// Forward speed `u0` of the linearisation (m/s).
    pub speed: f64,
    pub dt: f64,
    pub duration: f64,
    pub initial_altitude: f64,
    /// Key of the sensor's [`Purpose::Sensor`] stream.
    pub seed: StreamKey,
    pub divergence_limit: f64,
}

impl Follow {
    /// The MARES tracking loop (`[u, w, q, theta, z, xi_theta, xi_z]`, references
    /// `[theta, z]`) at 1 m/s with the default sensor, estimator and guidance, dt = 0.01 s.
    pub fn mares(profile: Profile, duration: f64) -> Follow {
        let guidance = GuidanceConfig::default();
        Follow {
            profile,
            altimeter: Altimeter::default(),
            estimator: EstimatorConfig::default(),
            initial_altitude: guidance.altitude,
            guidance,
            channels: Channels {
                surge: Some(0),
                pitch: 3,
                depth: 4,
                pitch_reference: 0,
                depth_reference: 1,
            },
            speed: 1.0,
            dt: 0.01,
            duration,
            seed: StreamKey::default(),
            divergence_limit: 1e6,
        }
    }

    pub fn validate(&self, cl: &ClosedLoop) -> Result<(), CoreError> {
        self.profile.validate()?;
        self.altimeter.validate()?;
        self.estimator.validate()?;
        self.guidance.validate()?;
        cl.validate()?;
        let bad = |m: String| Err(CoreError::bottom(m));
        if !(self.dt > 0.0 && self.dt.is_finite()) {
            return bad(format!("dt must be positive, got {}", self.dt));
        }
        cl.check_step(self.dt, crate::ErrorKind::Bottom)?;
        if !(self.duration > 0.0 && self.duration.is_finite()) {
            return bad(format!("duration must be positive, got {}", self.duration));
        }
        let sim_rate = 1.0 / self.dt;
        for (what, rate) in [
            ("altimeter", self.altimeter.rate),
            ("reference generator", self.guidance.rate),
        ] {
            if rate > sim_rate * (1.0 + 1e-12) {
                return bad(format!(
                    "the {what} rate ({rate} Hz) is above the simulation rate 1/dt = {sim_rate} Hz; lower it or reduce dt"
                ));
            }
        }
        if !(self.speed.is_finite() && self.speed > 0.0) {
            return bad(format!(
                "forward speed u0 must be positive, got {} m/s",
                self.speed
            ));
        }
        if self.duration < self.dt {
            return bad(format!(
                "duration ({} s) must be at least one step dt = {} s",
                self.duration, self.dt
            ));
        }
        if self.steps() > MAX_STEPS {
            return bad(format!(
                "duration / dt = {:.3e} steps is too many (limit {MAX_STEPS}); increase dt or shorten the run",
                self.duration / self.dt
            ));
        }
        let (lo, hi) = (self.altimeter.range_min, self.altimeter.range_max);
        if !(self.guidance.altitude > lo && self.guidance.altitude < hi) {
            return bad(format!(
                "the desired altitude ({} m) is outside the altimeter's range window ({lo}, {hi}) m: \
                 the bottom could never be seen there",
                self.guidance.altitude
            ));
        }
        if !(self.initial_altitude.is_finite() && self.initial_altitude > 0.0) {
            return bad(format!(
                "initial altitude must be positive, got {} m",
                self.initial_altitude
            ));
        }
        let c = self.channels;
        let states = [c.pitch, c.depth]
            .into_iter()
            .chain(c.surge)
            .all(|i| i < cl.n);
        if !states || c.pitch_reference >= cl.p || c.depth_reference >= cl.p {
            return bad(format!(
                "state/reference indices {c:?} out of range for {} states and {} references",
                cl.n, cl.p
            ));
        }
        if self.divergence_limit.is_nan() || self.divergence_limit <= 0.0 {
            return bad("divergence_limit must be positive".into());
        }
        Ok(())
    }

    /// Along-track range over which generated profiles are built: the beam's reach around
    /// `[-u0 T, 4 u0 T]`. Surge perturbations can carry a design beyond it (the paper's design
    /// speeds up on descents); the time spent outside is the `off_profile_time` metric.
    pub fn seabed_range(&self) -> (f64, f64) {
        let reach = self.altimeter.range_max + self.guidance.look_ahead + 10.0;
        let nominal = self.speed * self.duration;
        (-nominal - reach, 4.0 * nominal + reach)
    }

    /// Depth `z0` at which the run starts (the linearisation depth), above the bottom at x = 0.
    pub fn start_depth(&self, seabed: &Seabed) -> Result<f64, CoreError> {
        let z0 = seabed.depth(0.0) - self.initial_altitude;
        if z0 < 0.0 {
            return Err(CoreError::bottom(format!(
                "the seabed at x = 0 is {} m deep, less than the initial altitude {} m: the \
                 vehicle would start above the surface",
                seabed.depth(0.0),
                self.initial_altitude
            )));
        }
        Ok(z0)
    }

    pub fn steps(&self) -> usize {
        (self.duration / self.dt).round().max(1.0) as usize
    }

    /// Validate the run of `cl` and build its seabed and start depth `z0`.
    fn start(&self, cl: &ClosedLoop) -> Result<(Seabed, f64), CoreError> {
        self.validate(cl)?;
        let (lo, hi) = self.seabed_range();
        let seabed = Seabed::new(&self.profile, lo, hi)?;
        let z0 = self.start_depth(&seabed)?;
        Ok((seabed, z0))
    }
}

/// Per-run metrics: [`METRIC_NAMES`], then the peak `|u_j|` of each plant input, then the
/// fraction of samples each input was saturated.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FollowMetrics {
    pub values: Vec<f64>,
}

/// Recorded arrays (row-major): per step, per echo.
#[derive(Clone, Debug, Default)]
pub struct FollowRecording {
    pub steps: Vec<f64>,
    pub echoes: Vec<f64>,
}

/// Run `follow` on the tracking loop `cl`; the recording, if given, is filled.
pub fn follow(
    cl: &ClosedLoop,
    spec: &Follow,
    recording: Option<&mut FollowRecording>,
) -> Result<FollowMetrics, CoreError> {
    prepared(cl, spec, recording, |job, x0| {
        integrate(cl, spec.dt, x0, job)
    })
}

/// Set up a run of `cl` from rest (its seabed and start depth checked) and hand it to `go`
/// with the initial state.
fn prepared<T>(
    cl: &ClosedLoop,
    spec: &Follow,
    recording: Option<&mut FollowRecording>,
    go: impl FnOnce(Run<'_>, &[f64]) -> T,
) -> Result<T, CoreError> {
    let (seabed, z0) = spec.start(cl)?;
    let x0 = vec![0.0; cl.n];
    let job = Run {
        spec,
        seabed: &seabed,
        z0,
        recording,
    };
    Ok(go(job, &x0))
}

/// Run `follow` with the controller of `cl` flown on the nonlinear `truth` model from its
/// trim (see [`crate::truth`]): the channels name controller plant states, which the truth
/// model must have, and it must have an along-track position state. `spec.speed` then only
/// sizes the seabed; the vehicle flies at its own speed. The recording's applied inputs and
/// the input peaks are absolute (trim included).
pub fn follow_truth(
    cl: &ClosedLoop,
    truth: &Truth,
    spec: &Follow,
    recording: Option<&mut FollowRecording>,
) -> Result<FollowMetrics, CoreError> {
    // A bad truth description is this run's error, as every other bad input of it.
    truth
        .validate(cl)
        .map_err(|e| CoreError::bottom(e.message))?;
    if truth.plant.along_track().is_none() {
        return Err(CoreError::bottom(
            "the truth model has no along-track position state, so the run cannot tell which \
             part of the seabed is below it",
        ));
    }
    let c = spec.channels;
    let nb = truth.states.len();
    if [c.pitch, c.depth]
        .into_iter()
        .chain(c.surge)
        .any(|i| i >= nb)
    {
        return Err(CoreError::bottom(format!(
            "the pitch, depth and surge channels {c:?} must be among the controller's {nb} \
             plant states that map to the truth model's states (not its integrators)"
        )));
    }
    prepared(cl, spec, recording, |job, x0| {
        job.run(TruthStepper::new(cl, truth, spec.dt, x0))
    })
}

struct Run<'a> {
    spec: &'a Follow,
    seabed: &'a Seabed,
    /// Depth of the linearisation (the start).
    z0: f64,
    recording: Option<&'a mut FollowRecording>,
}

/// Counters for [`METRIC_NAMES`].
#[derive(Default)]
struct Tally {
    err2: f64,
    err_max: f64,
    min_alt: f64,
    strike: Option<f64>,
    pitch2: f64,
    pitch_max: f64,
    echoes: u64,
    accepted: u64,
    rejected: u64,
    restarts: u64,
    dropouts: u64,
    outliers: u64,
    outliers_rejected: u64,
    lost_steps: u64,
    safety_steps: u64,
    off_profile_steps: u64,
    samples: u64,
}

impl Integration for Run<'_> {
    type Output = FollowMetrics;

    fn integrate<D: Dim>(self, s: Stepper<'_, D>) -> FollowMetrics
    where
        DefaultAllocator: KernelAlloc<D>,
    {
        self.run(s)
    }
}

impl Run<'_> {
    /// The loop, written once for the linear kernel and the truth model.
    fn run<S: Step>(self, mut s: S) -> FollowMetrics {
        let Run {
            spec,
            seabed,
            z0,
            mut recording,
        } = self;
        let (m, p) = (s.inputs(), s.references());
        let c = spec.channels;
        let alt = &spec.altimeter;
        let half_width = 0.5 * alt.beam_width;
        let (h, n_steps) = (spec.dt, spec.steps());
        let mut rng = stream(spec.seed, Purpose::Sensor);
        let mut estimator = BottomEstimator::new(spec.estimator.clone());
        let mut guidance = ReferenceGenerator::new(spec.guidance.clone(), z0);
        let mut echoes = vec![Echo::default(); alt.tilts.len()];
        let (mut r, mut rate) = (vec![0.0; p], vec![0.0; p]);
        let mut x = s.along_track().unwrap_or(0.0);
        let (mut pings, mut updates) = (0u64, 0u64);
        let mut last_update = 0.0;
        let mut peak = vec![0.0f64; m];
        let mut saturated = vec![0u64; m];
        let mut tally = Tally {
            min_alt: f64::INFINITY,
            ..Tally::default()
        };
        if let Some(rec) = recording.as_deref_mut() {
            rec.steps.clear();
            rec.echoes.clear();
            rec.steps.reserve((n_steps + 1) * (COLUMNS.len() + m));
        }
        let surge = |s: &S| c.surge.map_or(0.0, |i| s.state()[i]);
        let mut diverged = false;
        for k in 0..=n_steps {
            let t = k as f64 * h;
            s.read_state();
            let depth = z0 + s.state()[c.depth];
            let pitch = s.plant_value(c.pitch);
            let bottom = seabed.depth(x);
            let altitude = bottom - depth;
            let err = altitude - spec.guidance.altitude;
            tally.err2 += err * err;
            tally.err_max = tally.err_max.max(err.abs());
            tally.min_alt = tally.min_alt.min(altitude);
            if altitude <= 0.0 && tally.strike.is_none() {
                tally.strike = Some(t);
            }
            let pitch_err = pitch - seabed.angle(x);
            tally.pitch2 += pitch_err * pitch_err;
            tally.pitch_max = tally.pitch_max.max(pitch_err.abs());
            tally.samples += 1;

            // Sensor and estimator at the ping rate (grid points at or after each ping time).
            if t * alt.rate >= pings as f64 - 1e-9 {
                pings += 1;
                alt.ping(seabed, x, depth, pitch, &mut rng, &mut echoes);
                estimator.predict(x);
                for (beam, e) in echoes.iter().enumerate() {
                    tally.echoes += 1;
                    tally.outliers += e.outlier as u64;
                    let verdict = match e.range {
                        None => {
                            tally.dropouts += 1;
                            None
                        }
                        Some(range) => Some(estimator.update(t, depth, e.axis, half_width, range)),
                    };
                    match verdict {
                        Some(Verdict::Accepted) => tally.accepted += 1,
                        Some(Verdict::Rejected) => {
                            tally.rejected += 1;
                            tally.outliers_rejected += e.outlier as u64;
                        }
                        Some(Verdict::Restarted) => tally.restarts += 1,
                        None => {}
                    }
                    if let Some(rec) = recording.as_deref_mut() {
                        let range = e.range.unwrap_or(f64::NAN);
                        rec.echoes.extend([
                            t,
                            beam as f64,
                            e.axis,
                            range,
                            e.true_range.unwrap_or(f64::NAN),
                            e.outlier as u8 as f64,
                            match verdict {
                                None => 0.0,
                                Some(Verdict::Accepted) => 1.0,
                                Some(Verdict::Rejected) => 2.0,
                                Some(Verdict::Restarted) => 3.0,
                            },
                            x + range * e.axis.sin(),
                            depth + range * e.axis.cos(),
                        ]);
                    }
                }
            }
            let lost = estimator.lost(t);
            let (bottom_est, slope_est) = estimator.bottom_at(x);
            let altitude_est = if estimator.started() {
                bottom_est - depth
            } else {
                f64::NAN
            };
            if t * spec.guidance.rate >= updates as f64 - 1e-9 {
                // Grid points fall at or after the nominal update times: the elapsed time varies.
                let period = if updates == 0 {
                    1.0 / spec.guidance.rate
                } else {
                    t - last_update
                };
                last_update = t;
                updates += 1;
                let (ahead, _) = estimator.bottom_at(x + spec.guidance.look_ahead);
                guidance.update(
                    period,
                    &BottomView {
                        depth_ahead: ahead,
                        slope: slope_est,
                        altitude: altitude_est,
                        lost,
                    },
                );
            }
            r[c.depth_reference] = guidance.depth() - z0;
            r[c.pitch_reference] = guidance.pitch();
            // The references are held between updates, so the step's own difference is no
            // rate: the feedforward takes the generator's.
            [rate[c.depth_reference], rate[c.pitch_reference]] = guidance.rates();
            // The controller (a sampled one takes its sample here) sees the references
            // generated from this instant's state, as `simulate`'s sees `r(t_k)`.
            s.observe(&r, &rate);
            for j in 0..m {
                peak[j] = peak[j].max(s.applied()[j].abs());
                saturated[j] += s.saturated()[j] as u64;
            }
            // Times count the intervals that start at this sample.
            if k < n_steps {
                tally.lost_steps += lost as u64;
                tally.safety_steps += guidance.safety() as u64;
                tally.off_profile_steps += !seabed.covers(x) as u64;
            }
            if let Some(rec) = recording.as_deref_mut() {
                let [[var_h, cov], [_, var_s]] = estimator.covariance();
                rec.steps.extend([
                    t,
                    x,
                    depth,
                    pitch,
                    bottom,
                    bottom_est,
                    slope_est,
                    var_h,
                    var_s,
                    cov,
                    altitude,
                    altitude_est,
                    guidance.depth(),
                    guidance.pitch(),
                    lost as u8 as f64,
                    guidance.safety() as u8 as f64,
                ]);
                rec.steps.extend_from_slice(s.applied());
            }
            if k == n_steps {
                break;
            }
            let u_before = surge(&s);
            if !s.step(h, [&r, &r, &r], &rate, spec.divergence_limit) {
                diverged = true;
                break;
            }
            x = match s.along_track() {
                Some(x) => x,
                None => x + h * (spec.speed + 0.5 * (u_before + surge(&s))),
            };
        }
        let n = tally.samples as f64;
        let mut values = vec![
            (tally.err2 / n).sqrt(),
            tally.err_max,
            tally.min_alt,
            tally.strike.is_some() as u8 as f64,
            tally.strike.unwrap_or(f64::NAN),
            (tally.pitch2 / n).sqrt(),
            tally.pitch_max,
            tally.echoes as f64,
            tally.accepted as f64,
            tally.rejected as f64,
            tally.restarts as f64,
            tally.dropouts as f64,
            tally.outliers as f64,
            tally.outliers_rejected as f64,
            tally.lost_steps as f64 * h,
            tally.safety_steps as f64 * h,
            x,
            tally.off_profile_steps as f64 * h,
            diverged as u8 as f64,
        ];
        values.extend(peak);
        values.extend(saturated.iter().map(|&c| c as f64 / n));
        FollowMetrics { values }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::Dynamics;
    use crate::mares::paper_closed_loop;
    use crate::simulate::Saturation;
    use crate::vehicle::{Model, Vehicle};

    fn metric(m: &FollowMetrics, name: &str) -> f64 {
        m.values[METRIC_NAMES.iter().position(|n| *n == name).unwrap()]
    }

    fn column(rec: &FollowRecording, name: &str) -> Vec<f64> {
        let w = COLUMNS.len() + 3;
        let j = COLUMNS.iter().position(|n| *n == name).unwrap();
        rec.steps.chunks(w).map(|row| row[j]).collect()
    }

    #[test]
    fn flat_bottom_altitude_converges_without_overshoot() {
        let cl = paper_closed_loop(Saturation::None);
        let mut spec = Follow::mares(Profile::Flat { depth: 20.0 }, 60.0);
        spec.initial_altitude = 4.0;
        spec.altimeter.noise_std = 0.0;
        let mut rec = FollowRecording::default();
        let m = follow(&cl, &spec, Some(&mut rec)).unwrap();
        let alt = column(&rec, "altitude");
        assert!(
            (alt.last().unwrap() - 2.0).abs() < 1e-3,
            "{}",
            alt.last().unwrap()
        );
        assert!(
            metric(&m, "min_altitude") > 2.0 - 1e-6,
            "{}",
            metric(&m, "min_altitude")
        );
        assert_eq!(metric(&m, "hit_bottom"), 0.0);
    }

    #[test]
    fn constant_slope_is_estimated_and_pitch_aligns() {
        let cl = paper_closed_loop(Saturation::None);
        let angle = 15f64.to_radians();
        let mut spec = Follow::mares(
            Profile::Slope {
                depth: 30.0,
                angle,
                start: 10.0,
            },
            60.0,
        );
        // A forward beam makes the slope directly observable.
        spec.altimeter.tilts = vec![0.0, 30f64.to_radians()];
        let mut rec = FollowRecording::default();
        let m = follow(&cl, &spec, Some(&mut rec)).unwrap();
        let slope = column(&rec, "slope_estimate");
        let pitch_ref = column(&rec, "pitch_reference");
        let var = column(&rec, "slope_variance");
        // Last 20 s: the error is unbiased and within the filter's own uncertainty.
        let tail = slope.len() - 2000;
        let errs: Vec<f64> = slope[tail..].iter().map(|s| s + angle.tan()).collect();
        let mean = errs.iter().sum::<f64>() / errs.len() as f64;
        let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
        let sd = (var[tail..].iter().sum::<f64>() / errs.len() as f64).sqrt();
        assert!(mean.abs() < 0.5 * sd, "{mean} vs {sd}");
        assert!(rms < 2.0 * sd, "{rms} vs {sd}");
        let pitch_tail = &pitch_ref[tail..];
        let pitch_mean = pitch_tail.iter().sum::<f64>() / pitch_tail.len() as f64;
        assert!((pitch_mean - angle).abs() < 0.5 * sd, "{pitch_mean}");
        // Without noise the plane model is exact: the error goes to zero.
        let mut exact = spec.clone();
        exact.altimeter.noise_std = 0.0;
        follow(&cl, &exact, Some(&mut rec)).unwrap();
        let last = column(&rec, "slope_estimate").last().copied().unwrap();
        assert!((last + angle.tan()).abs() < 1e-6, "{last}");
        assert_eq!(metric(&m, "hit_bottom"), 0.0);
    }

    #[test]
    fn outliers_are_rejected() {
        let cl = paper_closed_loop(Saturation::None);
        let mut spec = Follow::mares(Profile::Flat { depth: 20.0 }, 200.0);
        spec.altimeter.outlier = 0.05;
        spec.seed = 3.into();
        let m = follow(&cl, &spec, None).unwrap();
        let (outliers, caught) = (metric(&m, "outliers"), metric(&m, "outliers_rejected"));
        let good_rejected = metric(&m, "rejected") - caught;
        assert!(outliers > 50.0);
        assert!(caught / outliers > 0.95, "{caught} of {outliers}");
        assert!(
            good_rejected / metric(&m, "echoes") < 0.01,
            "{good_rejected}"
        );
        assert!(metric(&m, "altitude_error_max") < 0.2);
    }

    #[test]
    fn runs_are_deterministic_in_the_seed() {
        let cl = paper_closed_loop(Saturation::None);
        let mut spec = Follow::mares(
            Profile::Random {
                depth: 25.0,
                rms: 0.5,
                wavelength_min: 10.0,
                wavelength_max: 60.0,
                seed: 1.into(),
            },
            50.0,
        );
        spec.altimeter.outlier = 0.02;
        spec.altimeter.dropout = 0.05;
        let bits = |m: FollowMetrics| m.values.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        let a = bits(follow(&cl, &spec, None).unwrap());
        assert_eq!(a, bits(follow(&cl, &spec, None).unwrap()));
        spec.seed = 2.into();
        assert_ne!(a, bits(follow(&cl, &spec, None).unwrap()));
    }

    #[test]
    fn a_lost_bottom_is_reported_and_the_vehicle_climbs() {
        let cl = paper_closed_loop(Saturation::None);
        // The bottom drops 40 m, out of the altimeter's 30 m reach.
        let mut spec = Follow::mares(
            Profile::Step {
                depth: 20.0,
                height: -40.0,
                at: 10.0,
                width: 0.1,
            },
            40.0,
        );
        spec.altimeter.noise_std = 0.0;
        let mut rec = FollowRecording::default();
        let m = follow(&cl, &spec, Some(&mut rec)).unwrap();
        assert!(metric(&m, "lost_time") > 20.0);
        assert!(metric(&m, "safety_time") > 20.0);
        let depth = column(&rec, "depth");
        assert!(
            depth.last().unwrap() < &(18.0 - 5.0),
            "{}",
            depth.last().unwrap()
        );
    }

    /// The nominal MARES in trim at 1 m/s, the controller's five plant states mapped to it.
    fn on_mares<T>(states: &[usize], run: impl FnOnce(&Truth) -> T) -> T {
        let v = Vehicle::nominal(Model::Mares);
        let trim = v.trim(1.0).unwrap();
        run(&Truth {
            plant: &v,
            x_trim: &trim.state,
            u_trim: &trim.inputs,
            states,
        })
    }

    #[test]
    fn a_truth_model_in_trim_at_the_altitude_holds_it_and_flies_on() {
        let cl = paper_closed_loop(Saturation::None);
        let mut spec = Follow::mares(Profile::Flat { depth: 20.0 }, 60.0);
        spec.altimeter.noise_std = 0.0;
        let mut rec = FollowRecording::default();
        let m = on_mares(&[0, 1, 2, 3, 4], |t| {
            follow_truth(&cl, t, &spec, Some(&mut rec)).unwrap()
        });
        assert!(metric(&m, "altitude_error_max") < 1e-9);
        let x = column(&rec, "x");
        // The along-track position is the vehicle's own state: 1 m/s level flight.
        for (k, xk) in x.iter().enumerate() {
            assert!((xk - k as f64 * spec.dt).abs() < 1e-9, "{k}: {xk}");
        }
        assert_eq!(metric(&m, "distance"), *x.last().unwrap());
    }

    #[test]
    fn a_truth_run_needs_an_along_track_state_and_its_channels_mapped() {
        struct Drifting;
        impl Dynamics for Drifting {
            fn n_states(&self) -> usize {
                5
            }
            fn n_inputs(&self) -> usize {
                3
            }
            fn deriv(&self, _: &[f64], _: &[f64], dx: &mut [f64]) {
                dx.fill(0.0);
            }
        }
        let cl = paper_closed_loop(Saturation::None);
        let spec = Follow::mares(Profile::Flat { depth: 20.0 }, 1.0);
        let truth = Truth {
            plant: &Drifting,
            x_trim: &[0.0; 5],
            u_trim: &[0.0; 3],
            states: &[0, 1, 2, 3, 4],
        };
        let e = follow_truth(&cl, &truth, &spec, None).unwrap_err();
        assert!(e.message.contains("along-track"), "{}", e.message);
        // Depth (controller state 4) left unmapped: it would be read from an integrator.
        let e = on_mares(&[0, 1, 2, 3], |t| follow_truth(&cl, t, &spec, None)).unwrap_err();
        assert!(e.message.contains("channels"), "{}", e.message);
    }

    #[test]
    fn rates_above_the_simulation_rate_are_rejected() {
        let cl = paper_closed_loop(Saturation::None);
        let mut spec = Follow::mares(Profile::Flat { depth: 20.0 }, 10.0);
        spec.altimeter.rate = 200.0;
        let e = follow(&cl, &spec, None).unwrap_err();
        assert!(
            e.message.contains("above the simulation rate"),
            "{}",
            e.message
        );
    }
}
