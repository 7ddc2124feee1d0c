//! Time-domain metrics of a closed-loop run, accumulated sample by sample so that Monte Carlo
//! sweeps get them without storing trajectories.
//!
//! The transient metrics describe the reference's **final transition** (see
//! [`ReferenceShape`]: the last uninterrupted movement toward the final value, e.g. the step,
//! or the ramp from its start). Per tracked output, with `r_0` the reference just before the
//! final transition starts at `t_0`, `r_final` its final value and `delta = r_final - r_0`,
//! over `t >= t_0`:
//! * overshoot: `100 * max(0, max_t sign(delta) (y - r_final)) / |delta|` (%);
//! * undershoot: `100 * max(0, max_t -sign(delta) (y - r_0)) / |delta|` (%), motion the wrong
//!   way first;
//! * rise time: from the first crossing of 10 % to the first crossing of 90 % of the change
//!   (linear interpolation between samples);
//! * settling time: from the last change of the reference until `y` stays within 2 % of
//!   `|delta|` around `r_final` (interpolated; infinite if it has not settled by the end).
//!
//! Over the whole run: the steady-state error `r_final - y(t_end)`; the maximum `|r - y|`;
//! `r - y` where the last ramp ends (at the first grid point at or after its end; NaN without
//! a ramp).
//!
//! Metrics relative to `delta` are NaN when the reference does not change. Per input: the peak
//! `|u|` applied and the fraction of samples where the command was saturated.

use crate::reference::ReferenceShape;

/// Number of values per tracked output and per input in [`Metrics::flatten`].
pub const OUTPUT_METRICS: usize = 7;
pub const INPUT_METRICS: usize = 2;
pub const OUTPUT_METRIC_NAMES: [&str; OUTPUT_METRICS] = [
    "overshoot",
    "undershoot",
    "rise_time",
    "settling_time",
    "steady_state_error",
    "max_error",
    "ramp_end_error",
];
pub const INPUT_METRIC_NAMES: [&str; INPUT_METRICS] = ["peak", "saturated_fraction"];

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OutputMetrics {
    pub overshoot: f64,
    pub undershoot: f64,
    pub rise_time: f64,
    pub settling_time: f64,
    pub steady_state_error: f64,
    pub max_error: f64,
    pub ramp_end_error: f64,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct InputMetrics {
    pub peak: f64,
    pub saturated_fraction: f64,
}

#[derive(Clone, Debug, Default)]
pub struct Metrics {
    pub outputs: Vec<OutputMetrics>,
    pub inputs: Vec<InputMetrics>,
}

impl Metrics {
    /// `[outputs x OUTPUT_METRICS, inputs x INPUT_METRICS]` in declaration order.
    pub fn flatten(&self, out: &mut [f64]) {
        let mut k = 0;
        for o in &self.outputs {
            for v in [
                o.overshoot,
                o.undershoot,
                o.rise_time,
                o.settling_time,
                o.steady_state_error,
                o.max_error,
                o.ramp_end_error,
            ] {
                out[k] = v;
                k += 1;
            }
        }
        for i in &self.inputs {
            out[k] = i.peak;
            out[k + 1] = i.saturated_fraction;
            k += 2;
        }
    }
}

/// One tracked output's constants (from its reference's shape) and running values. The lane
/// kernel ([`crate::lanes`]) reads the constants of a reset accumulator and hands its running
/// values back here, so [`MetricsAccumulator::finish`] is the one definition of the metrics.
#[derive(Clone, Debug, Default)]
pub(crate) struct OutputState {
    pub(crate) shape: ReferenceShape,
    pub(crate) delta: f64,
    pub(crate) sign: f64,
    pub(crate) inv_delta: f64,
    pub(crate) band: f64,
    pub(crate) ramp_end: usize,
    pub(crate) max_beyond: f64,
    pub(crate) max_wrong_way: f64,
    pub(crate) t10: Option<f64>,
    pub(crate) t90: Option<f64>,
    /// Time at which `y` last entered the settling band, and whether it is outside now.
    pub(crate) settle_at: f64,
    pub(crate) outside: bool,
    pub(crate) max_error: f64,
    pub(crate) ramp_end_error: f64,
    pub(crate) last_error: f64,
    /// Previous sample `(t, progress)`, for interpolated crossings.
    pub(crate) prev: Option<(f64, f64)>,
}

impl OutputState {
    /// When the progress, `fp` at `tp` and `frac` at `t`, crossed `level` (linear
    /// interpolation).
    #[inline]
    pub(crate) fn crossing(tp: f64, fp: f64, t: f64, frac: f64, level: f64) -> f64 {
        tp + (t - tp) * (level - fp) / (frac - fp)
    }

    /// When `y` entered the settling band between the previous sample (`tp`, progress `fp`)
    /// and this one (`t`, `dev` from the final value).
    #[inline]
    pub(crate) fn band_entry(&self, tp: f64, fp: f64, t: f64, dev: f64) -> f64 {
        let shape = self.shape;
        let dev_prev = ((shape.before + fp * self.delta) - shape.last).abs();
        tp + (t - tp) * (dev_prev - self.band) / (dev_prev - dev)
    }
}

/// `max(a, b)` for a running maximum `a` that is never NaN: like `f64::max` it keeps `a` when
/// `b` is NaN, in one compare instead of `f64::max`'s NaN handling on both sides (this runs
/// several times per step of every sweep sample).
#[inline(always)]
fn larger(a: f64, b: f64) -> f64 {
    if b > a {
        b
    } else {
        a
    }
}

/// Streaming accumulator; reset it for each run.
#[derive(Clone, Debug, Default)]
pub struct MetricsAccumulator {
    outputs: Vec<OutputState>,
    peaks: Vec<f64>,
    saturated: Vec<usize>,
    samples: usize,
    h: f64,
}

impl MetricsAccumulator {
    pub fn reset(&mut self, shapes: &[ReferenceShape], n_inputs: usize, h: f64) {
        self.outputs.clear();
        for s in shapes {
            let delta = s.last - s.before;
            self.outputs.push(OutputState {
                shape: *s,
                delta,
                sign: delta.signum(),
                inv_delta: if delta == 0.0 { 0.0 } else { 1.0 / delta },
                band: 0.02 * delta.abs(),
                ramp_end: s.ramp_end.unwrap_or(usize::MAX),
                settle_at: s.settled_from as f64 * h,
                ramp_end_error: f64::NAN,
                ..Default::default()
            });
        }
        self.peaks.clear();
        self.peaks.resize(n_inputs, 0.0);
        self.saturated.clear();
        self.saturated.resize(n_inputs, 0);
        self.samples = 0;
        self.h = h;
    }

    /// Add grid sample `k`: tracked outputs `y`, references `r`, applied inputs and which of
    /// the commands were saturated.
    pub fn push(&mut self, k: usize, y: &[f64], r: &[f64], u: &[f64], saturated: &[bool]) {
        let t = k as f64 * self.h;
        for (st, (&yo, &ro)) in self.outputs.iter_mut().zip(y.iter().zip(r)) {
            let err = ro - yo;
            st.max_error = larger(st.max_error, err.abs());
            st.last_error = err;
            if st.ramp_end == k {
                st.ramp_end_error = err;
            }
            let shape = st.shape;
            if st.delta == 0.0 || k < shape.transition_from {
                continue;
            }
            st.max_beyond = larger(st.max_beyond, st.sign * (yo - shape.last));
            st.max_wrong_way = larger(st.max_wrong_way, -st.sign * (yo - shape.before));
            // Progress through the change, 0 at r_0 and 1 at r_final.
            let frac = (yo - shape.before) * st.inv_delta;
            if st.t90.is_none() {
                match st.prev {
                    None => {
                        if frac >= 0.1 {
                            st.t10 = Some(t);
                        }
                        if frac >= 0.9 {
                            st.t90 = Some(t);
                        }
                    }
                    Some((tp, fp)) => {
                        if st.t10.is_none() && fp < 0.1 && frac >= 0.1 {
                            st.t10 = Some(OutputState::crossing(tp, fp, t, frac, 0.1));
                        }
                        if fp < 0.9 && frac >= 0.9 {
                            st.t90 = Some(OutputState::crossing(tp, fp, t, frac, 0.9));
                        }
                    }
                }
            }
            if k >= shape.settled_from {
                let dev = (yo - shape.last).abs();
                let was_outside = st.outside;
                st.outside = dev > st.band;
                if was_outside && !st.outside {
                    // Entered the band between the previous sample and this one.
                    let (tp, fp) = st.prev.expect("a previous sample");
                    st.settle_at = st.band_entry(tp, fp, t, dev);
                }
            }
            st.prev = Some((t, frac));
        }
        let counts = self.peaks.iter_mut().zip(self.saturated.iter_mut());
        for ((peak, count), (&uj, &sat)) in counts.zip(u.iter().zip(saturated)) {
            *peak = larger(*peak, uj.abs());
            *count += sat as usize;
        }
        self.samples += 1;
    }

    /// The per-output state after [`reset`](Self::reset) or the pushes so far.
    pub(crate) fn outputs_mut(&mut self) -> &mut [OutputState] {
        &mut self.outputs
    }

    /// Set the running peak `|u|` and the saturated-sample count of each input and the number
    /// of samples pushed, as a run of `samples` pushes leaves them (the lane kernel's
    /// hand-back).
    pub(crate) fn set_run(&mut self, inputs: impl Iterator<Item = (f64, usize)>, samples: usize) {
        for ((p, c), (peak, count)) in self.peaks.iter_mut().zip(&mut self.saturated).zip(inputs) {
            (*p, *c) = (peak, count);
        }
        self.samples = samples;
    }

    pub fn finish(&self, out: &mut Metrics) {
        out.outputs.clear();
        for st in &self.outputs {
            let shape = st.shape;
            let rel = |v: f64| {
                if st.delta == 0.0 {
                    f64::NAN
                } else {
                    100.0 * v.max(0.0) / st.delta.abs()
                }
            };
            let (rise_time, settling_time) = if st.delta == 0.0 {
                (f64::NAN, f64::NAN)
            } else {
                let rise = match (st.t10, st.t90) {
                    (Some(a), Some(b)) => b - a,
                    _ => f64::INFINITY,
                };
                let t_change = shape.settled_from as f64 * self.h;
                let settle = if st.outside {
                    f64::INFINITY
                } else {
                    st.settle_at - t_change
                };
                (rise, settle)
            };
            out.outputs.push(OutputMetrics {
                overshoot: rel(st.max_beyond),
                undershoot: rel(st.max_wrong_way),
                rise_time,
                settling_time,
                steady_state_error: st.last_error,
                max_error: st.max_error,
                ramp_end_error: st.ramp_end_error,
            });
        }
        out.inputs.clear();
        for (j, &peak) in self.peaks.iter().enumerate() {
            let frac = if self.samples == 0 {
                0.0
            } else {
                self.saturated[j] as f64 / self.samples as f64
            };
            out.inputs.push(InputMetrics {
                peak,
                saturated_fraction: frac,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_order_step_has_textbook_rise_and_settling() {
        // y = 1 - exp(-t/tau) for a unit step at t = 0: rise tau ln 9, settling tau ln 50.
        let (tau, h, n) = (0.5, 1e-4, 100_000);
        let shape = ReferenceShape {
            before: 0.0,
            last: 1.0,
            transition_from: 0,
            settled_from: 0,
            ramp_end: None,
        };
        let mut acc = MetricsAccumulator::default();
        acc.reset(&[shape], 0, h);
        for k in 0..=n {
            let y = 1.0 - (-(k as f64 * h) / tau).exp();
            acc.push(k, &[y], &[1.0], &[], &[]);
        }
        let mut m = Metrics::default();
        acc.finish(&mut m);
        let o = m.outputs[0];
        assert!(
            (o.rise_time - tau * 9f64.ln()).abs() < 1e-6,
            "{}",
            o.rise_time
        );
        assert!(
            (o.settling_time - tau * 50f64.ln()).abs() < 1e-6,
            "{}",
            o.settling_time
        );
        assert_eq!(o.overshoot, 0.0);
        assert!(o.max_error == 1.0);
    }

    #[test]
    fn overshoot_of_a_bump() {
        let shape = ReferenceShape {
            before: 0.0,
            last: 2.0,
            transition_from: 0,
            settled_from: 0,
            ramp_end: None,
        };
        let mut acc = MetricsAccumulator::default();
        acc.reset(&[shape], 1, 0.1);
        for (k, y) in [0.0, 1.0, 2.5, 2.0, 2.0].iter().enumerate() {
            acc.push(k, &[*y], &[2.0], &[1.0], &[k == 1]);
        }
        let mut m = Metrics::default();
        acc.finish(&mut m);
        assert!((m.outputs[0].overshoot - 25.0).abs() < 1e-12);
        assert!((m.inputs[0].saturated_fraction - 0.2).abs() < 1e-12);
    }

    #[test]
    fn transients_are_those_of_the_final_transition() {
        // 0 -> 2 with a 25 % overshoot, then 2 -> 1 at k = 4 with 10 %; max error over all.
        let shape = ReferenceShape {
            before: 2.0,
            last: 1.0,
            transition_from: 4,
            settled_from: 4,
            ramp_end: None,
        };
        let mut acc = MetricsAccumulator::default();
        acc.reset(&[shape], 0, 1.0);
        let ys = [0.0, 2.5, 2.0, 2.0, 2.0, 1.5, 0.9, 1.0, 1.0];
        for (k, y) in ys.iter().enumerate() {
            let r = if k < 4 { 2.0 } else { 1.0 };
            acc.push(k, &[*y], &[r], &[], &[]);
        }
        let mut m = Metrics::default();
        acc.finish(&mut m);
        let o = m.outputs[0];
        assert!((o.overshoot - 10.0).abs() < 1e-12, "{}", o.overshoot);
        assert_eq!(o.undershoot, 0.0);
        // 10 % at 4.2 (y = 1.9), 90 % at 5 + 0.4 / 0.6 (y = 1.1).
        assert!(
            (o.rise_time - (5.0 + 0.4 / 0.6 - 4.2)).abs() < 1e-12,
            "{}",
            o.rise_time
        );
        assert_eq!(o.max_error, 2.0);
    }
}
