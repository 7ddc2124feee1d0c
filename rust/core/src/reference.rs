//! Reference signals: piecewise-linear functions with jumps, sampled the way RK4 needs them.
//!
//! A [`Signal`] is given by breakpoints `t_i` with left and right limits; between breakpoints
//! it is linear, before the first constant, after the last it continues with `tail_slope`.
//! Steps, ramps, piecewise-linear profiles and signals sampled on the time grid (linear
//! between samples) are all of this form, and sums of them too ([`Signal::sum`]).
//!
//! For RK4 each step `[t_k, t_k + h]` sees the signal *on that interval*: the right limit at
//! `t_k`, the true value at the midpoint, the left limit at `t_k + h`. A jump on a grid point
//! then acts from that point on and RK4 keeps its fourth order. Breakpoints that fall between
//! grid points are **snapped** to the nearest grid point (reported, so callers can warn);
//! breakpoints that snap onto the same point merge (left limit of the first, right of the
//! last).

use crate::error::CoreError;

#[derive(Clone, Debug, PartialEq)]
pub struct Signal {
    times: Vec<f64>,
    left: Vec<f64>,
    right: Vec<f64>,
    tail_slope: f64,
}

impl Signal {
    /// Validated constructor: at least one breakpoint, strictly increasing finite times,
    /// finite values.
    pub fn new(
        times: Vec<f64>,
        left: Vec<f64>,
        right: Vec<f64>,
        tail_slope: f64,
    ) -> Result<Self, CoreError> {
        let bad = |m: &str| Err(CoreError::simulation(format!("reference signal: {m}")));
        if times.is_empty() {
            return bad("needs at least one breakpoint");
        }
        if left.len() != times.len() || right.len() != times.len() {
            return bad("times, left and right values must have the same length");
        }
        if times
            .iter()
            .chain(&left)
            .chain(&right)
            .any(|v| !v.is_finite())
            || !tail_slope.is_finite()
        {
            return bad("times and values must be finite (no NaN or Inf)");
        }
        if times.windows(2).any(|w| w[1] <= w[0]) {
            return bad("breakpoint times must be strictly increasing");
        }
        Ok(Self {
            times,
            left,
            right,
            tail_slope,
        })
    }

    pub fn constant(value: f64) -> Self {
        Self {
            times: vec![0.0],
            left: vec![value],
            right: vec![value],
            tail_slope: 0.0,
        }
    }

    /// The sum of several signals (breakpoints merged).
    pub fn sum(parts: &[Signal]) -> Signal {
        let mut times: Vec<f64> = parts.iter().flat_map(|s| s.times.iter().copied()).collect();
        times.sort_by(f64::total_cmp);
        times.dedup();
        let left = times
            .iter()
            .map(|&t| parts.iter().map(|s| s.value(t, Side::Left)).sum())
            .collect();
        let right = times
            .iter()
            .map(|&t| parts.iter().map(|s| s.value(t, Side::Right)).sum())
            .collect();
        let tail_slope = parts.iter().map(|s| s.tail_slope).sum();
        Signal {
            times,
            left,
            right,
            tail_slope,
        }
    }

    /// Value at `t`; at a breakpoint, its left or right limit.
    pub fn value(&self, t: f64, side: Side) -> f64 {
        let i = self.times.partition_point(|&b| b < t);
        if i < self.times.len() && self.times[i] == t {
            return match side {
                Side::Left => self.left[i],
                Side::Right => self.right[i],
            };
        }
        self.segment_value(i, t)
    }

    /// Value at `t` inside segment `seg` (= number of breakpoints before `t`).
    fn segment_value(&self, seg: usize, t: f64) -> f64 {
        let last = self.times.len() - 1;
        if seg == 0 {
            self.left[0]
        } else if seg > last {
            self.right[last] + self.tail_slope * (t - self.times[last])
        } else {
            let (t0, t1) = (self.times[seg - 1], self.times[seg]);
            let (v0, v1) = (self.right[seg - 1], self.left[seg]);
            v0 + (v1 - v0) * (t - t0) / (t1 - t0)
        }
    }

    /// The signal with breakpoints moved to the nearest multiple of `h`, and whether any moved.
    pub fn snapped(&self, h: f64) -> (Signal, bool) {
        let mut out = Signal {
            times: vec![],
            left: vec![],
            right: vec![],
            tail_slope: self.tail_slope,
        };
        let mut moved = false;
        for i in 0..self.times.len() {
            let t = self.times[i];
            let ts = (t / h).round() * h;
            if (ts - t).abs() > 1e-9 * h {
                moved = true;
            }
            if out.times.last() == Some(&ts) {
                *out.right.last_mut().expect("non-empty") = self.right[i];
            } else {
                out.times.push(ts);
                out.left.push(self.left[i]);
                out.right.push(self.right[i]);
            }
        }
        (out, moved)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Left,
    Right,
}

/// Per tracked output, what the metrics need to know about its reference in advance.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReferenceShape {
    pub initial: f64,
    pub last: f64,
    /// First grid index from which the reference stays at its final value.
    pub settled_from: usize,
    /// Grid index where the last ramp segment ends, if the reference has a ramp.
    pub ramp_end: Option<usize>,
}

/// References sampled for `n_steps` RK4 steps of size `h` from `t = 0`; row-major, `p` per row.
#[derive(Clone, Debug, Default)]
pub struct GridReference {
    pub p: usize,
    pub n_steps: usize,
    pub h: f64,
    /// Right limits at `t_k`, `k = 0..=n_steps` (also the recorded reference).
    pub start: Vec<f64>,
    /// Values at `t_k + h/2`, `k < n_steps`.
    pub mid: Vec<f64>,
    /// Left limits at `t_{k+1}`, `k < n_steps`.
    pub end: Vec<f64>,
    pub shapes: Vec<ReferenceShape>,
}

impl GridReference {
    /// Sample signals (snapped to the grid); returns whether any breakpoint had to move.
    pub fn sample(signals: &[Signal], h: f64, n_steps: usize) -> (Self, bool) {
        let p = signals.len();
        let mut g = GridReference {
            p,
            n_steps,
            h,
            start: vec![0.0; (n_steps + 1) * p],
            mid: vec![0.0; n_steps * p],
            end: vec![0.0; n_steps * p],
            shapes: Vec::with_capacity(p),
        };
        let mut any_moved = false;
        for (o, signal) in signals.iter().enumerate() {
            let (s, moved) = signal.snapped(h);
            any_moved |= moved;
            let index: Vec<i64> = s.times.iter().map(|t| (t / h).round() as i64).collect();
            let mut seg = 0;
            for k in 0..=n_steps {
                while seg < index.len() && index[seg] <= k as i64 {
                    seg += 1;
                }
                let tk = k as f64 * h;
                // At t_k itself the breakpoint on k (if any) is counted: its right limit.
                g.start[k * p + o] = if seg > 0 && index[seg - 1] == k as i64 {
                    s.right[seg - 1]
                } else {
                    s.segment_value(seg, tk)
                };
                if k < n_steps {
                    g.mid[k * p + o] = s.segment_value(seg, tk + 0.5 * h);
                    let t1 = (k + 1) as f64 * h;
                    g.end[k * p + o] = if seg < index.len() && index[seg] == (k + 1) as i64 {
                        s.left[seg]
                    } else {
                        s.segment_value(seg, t1)
                    };
                }
            }
            let at = |k: usize| g.start[k * p + o];
            let last = at(n_steps);
            let settled_from = (0..=n_steps)
                .rev()
                .find(|&k| at(k) != last)
                .map_or(0, |k| k + 1);
            let ramp_end = (0..n_steps)
                .rev()
                .find(|&k| g.end[k * p + o] != g.start[k * p + o])
                .map(|k| k + 1);
            // The value *before* the run: a step at t = 0 is a change, not the initial value.
            let initial = if index.first() == Some(&0) {
                s.left[0]
            } else {
                at(0)
            };
            g.shapes.push(ReferenceShape {
                initial,
                last,
                settled_from,
                ramp_end,
            });
        }
        (g, any_moved)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(t: f64, a: f64) -> Signal {
        Signal::new(vec![t], vec![0.0], vec![a], 0.0).unwrap()
    }

    #[test]
    fn step_on_grid_acts_from_its_point() {
        let (g, moved) = GridReference::sample(&[step(1.0, 1.0)], 0.5, 4);
        assert!(!moved);
        // k = 0, 1 before; the step sits on k = 2.
        assert_eq!(g.start, vec![0.0, 0.0, 1.0, 1.0, 1.0]);
        assert_eq!(g.mid, vec![0.0, 0.0, 1.0, 1.0]);
        assert_eq!(g.end, vec![0.0, 0.0, 1.0, 1.0]);
        assert_eq!(g.shapes[0].settled_from, 2);
        assert_eq!(g.shapes[0].ramp_end, None);
    }

    #[test]
    fn step_at_zero_counts_as_a_change() {
        let (g, _) = GridReference::sample(&[step(0.0, 1.0)], 0.5, 2);
        assert_eq!(g.shapes[0].initial, 0.0);
        assert_eq!(g.shapes[0].last, 1.0);
        assert_eq!(g.start[0], 1.0);
    }

    #[test]
    fn ramp_samples_and_end() {
        // Ramp of slope -1 from t = 1 to t = 2, then hold.
        let r = Signal::new(vec![1.0, 2.0], vec![0.0, -1.0], vec![0.0, -1.0], 0.0).unwrap();
        let (g, _) = GridReference::sample(&[r], 0.5, 6);
        assert_eq!(g.start, vec![0.0, 0.0, 0.0, -0.5, -1.0, -1.0, -1.0]);
        assert_eq!(g.mid[2], -0.25);
        assert_eq!(g.end[3], -1.0);
        assert_eq!(g.shapes[0].ramp_end, Some(4));
        assert_eq!(g.shapes[0].settled_from, 4);
    }

    #[test]
    fn off_grid_breakpoint_is_snapped_and_reported() {
        let (g, moved) = GridReference::sample(&[step(0.74, 2.0)], 0.5, 2);
        assert!(moved);
        assert_eq!(g.start, vec![0.0, 2.0, 2.0]);
    }

    #[test]
    fn sum_merges_and_tail_slope_extends() {
        let ramp = Signal::new(vec![1.0], vec![0.0], vec![0.0], 2.0).unwrap();
        let s = Signal::sum(&[step(0.5, 1.0), ramp]);
        assert_eq!(s.value(0.5, Side::Left), 0.0);
        assert_eq!(s.value(0.5, Side::Right), 1.0);
        assert_eq!(s.value(2.0, Side::Right), 3.0);
    }

    #[test]
    fn invalid_signals_are_rejected() {
        assert!(Signal::new(vec![1.0, 1.0], vec![0.0; 2], vec![0.0; 2], 0.0).is_err());
        assert!(Signal::new(vec![f64::NAN], vec![0.0], vec![0.0], 0.0).is_err());
        assert!(Signal::new(vec![], vec![], vec![], 0.0).is_err());
    }
}
