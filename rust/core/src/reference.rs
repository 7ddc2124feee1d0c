//! Reference signals: piecewise-linear functions with jumps, sampled the way RK4 needs them.
//!
//! A [`Signal`] is given by breakpoints `t_i` with left and right limits; between breakpoints
//! it is linear, before the first constant, after the last it continues with `tail_slope`.
//! Steps, ramps, piecewise-linear profiles and signals sampled on any time base (linear
//! between samples) are all of this form, and sums of them too ([`Signal::sum`]).
//!
//! For RK4 each step `[t_k, t_k + h]` sees the signal *on that interval*: the right limit at
//! `t_k`, the value at the midpoint, the left limit at `t_k + h`. Kinks (breakpoints without a
//! jump) anywhere are evaluated exactly at these stage times, so a signal sampled finer than
//! the grid is followed as it is. A jump on a grid point acts from that point on and RK4 keeps
//! its fourth order; a jump between grid points inside the run is **snapped** to the nearest
//! grid point (reported, so callers can warn), jumps snapped onto the same point add up.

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
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Left,
    Right,
}

/// Relative size (of the reference's largest magnitude: 256 units in the last place) below
/// which two of its values count as equal when [`ReferenceShape`] looks for its changes.
pub const SHAPE_RTOL: f64 = 256.0 * f64::EPSILON;

/// Per tracked output, what the metrics need to know about its reference in advance.
///
/// The **final transition** is the last uninterrupted movement of the reference toward its
/// final value: going back from where the reference settles, the jumps and ramps that move it
/// one way, up to a pause (a whole grid step at a constant value), a reversal or `t = 0`.
/// For a step it is the step; for a ramp followed by a hold, the ramp from its start.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReferenceShape {
    /// Value just before the final transition (its left limit there; before `t = 0`, the
    /// left limit at 0).
    pub before: f64,
    /// Final value, at the last grid point.
    pub last: f64,
    /// Grid index at which the final transition starts.
    pub transition_from: usize,
    /// First grid index from which the reference stays at its final value (its last change).
    pub settled_from: usize,
    /// First grid index at or after the end of the last step in which the reference moves
    /// (the end of its last ramp), if it ever moves inside a step.
    pub ramp_end: Option<usize>,
}

impl ReferenceShape {
    /// The shape of one sampled reference: `initial` is the left limit at 0, `start`, `mid`
    /// and `end` give the step samples of [`GridReference`] by grid index.
    fn of(
        n_steps: usize,
        initial: f64,
        start: impl Fn(usize) -> f64,
        mid: impl Fn(usize) -> f64,
        end: impl Fn(usize) -> f64,
    ) -> Self {
        let last = start(n_steps);
        // Differences within SHAPE_RTOL of the reference's size are rounding, not movement:
        // a held value computed with a few ulp of noise is held, while a step of 1e-6 on an
        // offset of 1000, or a ramp of 1e-4/s there on a fine grid, still moves.
        let size = (0..n_steps)
            .flat_map(|k| [start(k), mid(k), end(k)])
            .fold(initial.abs().max(last.abs()), |m, v| m.max(v.abs()));
        let tol = SHAPE_RTOL * size;
        let differ = |a: f64, b: f64| (a - b).abs() > tol;
        let sign = |d: f64| if d.abs() > tol { d.signum() } else { 0.0 };
        let moves = |k: usize| differ(start(k), mid(k)) || differ(mid(k), end(k));
        let ramp_end = (0..n_steps).rev().find(|&k| moves(k)).map(|k| k + 1);
        let settled_from = (0..n_steps)
            .rev()
            .find(|&k| differ(start(k), last) || differ(mid(k), last) || differ(end(k), last))
            .map_or(0, |k| k + 1);
        // Back from the last change over the jumps (at t_k) and steps (t_{k-1}..t_k) that move
        // the reference in the direction `dir` of the last change.
        let mut k = settled_from;
        let mut dir = 0.0;
        let before = loop {
            let left = if k == 0 { initial } else { end(k - 1) };
            let jump = sign(start(k) - left);
            if jump * dir < 0.0 {
                break start(k);
            }
            if jump != 0.0 {
                dir = jump;
            }
            if k == 0 {
                break left;
            }
            let (d1, d2) = (
                sign(mid(k - 1) - start(k - 1)),
                sign(end(k - 1) - mid(k - 1)),
            );
            let pause = d1 == 0.0 && d2 == 0.0;
            if pause || d1 * d2 < 0.0 || d1 * dir < 0.0 || d2 * dir < 0.0 {
                break left;
            }
            if dir == 0.0 {
                dir = if d1 != 0.0 { d1 } else { d2 };
            }
            k -= 1;
        };
        ReferenceShape {
            // No change beyond rounding: none at all (the metrics relative to it are NaN).
            before: if differ(before, last) { before } else { last },
            last,
            transition_from: k,
            settled_from,
            ramp_end,
        }
    }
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
    /// The references' rate over step `k`, `(end - start) / h` (they are linear inside a
    /// step), `k = 0..=n_steps`: the last sample keeps the last step's (zero without steps).
    /// Private: it is derived from the others, which only [`GridReference::sample`] fills.
    rate: Vec<f64>,
    pub shapes: Vec<ReferenceShape>,
}

impl GridReference {
    /// Sample signals at RK4's stage times; returns whether any jump had to move onto the grid.
    pub fn sample(signals: &[Signal], h: f64, n_steps: usize) -> (Self, bool) {
        let p = signals.len();
        let mut g = GridReference {
            p,
            n_steps,
            h,
            start: vec![0.0; (n_steps + 1) * p],
            mid: vec![0.0; n_steps * p],
            end: vec![0.0; n_steps * p],
            rate: vec![0.0; (n_steps + 1) * p],
            shapes: Vec::with_capacity(p),
        };
        let mut any_moved = false;
        for (o, signal) in signals.iter().enumerate() {
            let mut walk = GridWalk::new(signal, h, n_steps);
            any_moved |= walk.moved_any();
            let initial = walk.at(0.0, Side::Left);
            for k in 0..=n_steps {
                let q = k as f64;
                g.start[k * p + o] = walk.at(q, Side::Right);
                if k < n_steps {
                    g.mid[k * p + o] = walk.at(q + 0.5, Side::Right);
                    g.end[k * p + o] = walk.at(q + 1.0, Side::Left);
                }
            }
            let shape = ReferenceShape::of(
                n_steps,
                initial,
                |k| g.start[k * p + o],
                |k| g.mid[k * p + o],
                |k| g.end[k * p + o],
            );
            g.shapes.push(shape);
        }
        for (i, v) in g.rate[..n_steps * p].iter_mut().enumerate() {
            *v = (g.end[i] - g.start[i]) / h;
        }
        if n_steps > 0 {
            g.rate
                .copy_within((n_steps - 1) * p..n_steps * p, n_steps * p);
        }
        (g, any_moved)
    }

    /// The references' rate over step `k` ([`GridReference::rate`]).
    #[inline]
    pub fn rate_at(&self, k: usize) -> &[f64] {
        &self.rate[k * self.p..(k + 1) * self.p]
    }
}

/// How many of the sorted `positions` lie before position `q` (at `q` itself: counted from
/// the right, not from the left). `i` only moves forward: the grid walk never goes back.
fn advance(i: &mut usize, positions: &[f64], q: f64, side: Side) -> usize {
    while *i < positions.len() && (positions[*i] < q || (side == Side::Right && positions[*i] == q))
    {
        *i += 1;
    }
    *i
}

/// A signal evaluated in one pass at increasing grid positions `q` (time `q h`): O(samples +
/// breakpoints), as sweeps sample every scenario.
///
/// Kinks are evaluated where they are, which is exact for RK4's stage times. A jump between
/// grid points inside the run is moved to the nearest grid point (the jump's size is added
/// from there instead of from its own time), so that it acts on whole steps.
struct GridWalk<'a> {
    signal: &'a Signal,
    h: f64,
    /// Breakpoint positions in steps; exact integers for those within 1e-9 of a grid point,
    /// so that rounding in `k h` cannot put a jump on the wrong side of its grid point.
    pos: Vec<f64>,
    /// Moved jumps: their own positions, the grid points they act from, and the cumulative
    /// sums of their sizes (`moved_sum[i]` for the first `i`).
    moved_at: Vec<f64>,
    moved_to: Vec<f64>,
    moved_sum: Vec<f64>,
    cursor: [usize; 3],
}

impl<'a> GridWalk<'a> {
    fn new(signal: &'a Signal, h: f64, n_steps: usize) -> Self {
        let pos: Vec<f64> = signal
            .times
            .iter()
            .map(|t| {
                let q = t / h;
                if (q - q.round()).abs() <= 1e-9 {
                    q.round()
                } else {
                    q
                }
            })
            .collect();
        let (mut moved_at, mut moved_to, mut moved_sum) = (vec![], vec![], vec![0.0]);
        for (i, &q) in pos.iter().enumerate() {
            let jump = signal.right[i] - signal.left[i];
            // Jumps before 0 or after the last grid point never act on a step.
            if jump != 0.0 && q != q.round() && q > 0.0 && q < n_steps as f64 {
                moved_at.push(q);
                moved_to.push(q.round());
                moved_sum.push(moved_sum[moved_sum.len() - 1] + jump);
            }
        }
        Self {
            signal,
            h,
            pos,
            moved_at,
            moved_to,
            moved_sum,
            cursor: [0; 3],
        }
    }

    fn moved_any(&self) -> bool {
        !self.moved_at.is_empty()
    }

    /// Value at position `q` (not below any earlier query's), limit from `side` at a jump.
    fn at(&mut self, q: f64, side: Side) -> f64 {
        let [bp, from, to] = &mut self.cursor;
        let s = self.signal;
        let i = advance(bp, &self.pos, q, side);
        let value = match side {
            Side::Right if i > 0 && self.pos[i - 1] == q => s.right[i - 1],
            Side::Left if i < self.pos.len() && self.pos[i] == q => s.left[i],
            _ => s.segment_value(i, q * self.h),
        };
        // Equal counts give exactly 0: signals without moved jumps are sampled unchanged.
        let acting = advance(to, &self.moved_to, q, side);
        let passed = advance(from, &self.moved_at, q, side);
        value + (self.moved_sum[acting] - self.moved_sum[passed])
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
        assert_eq!(g.shapes[0].before, 0.0);
        assert_eq!(g.shapes[0].last, 1.0);
        assert_eq!(g.shapes[0].transition_from, 0);
        assert_eq!(g.start[0], 1.0);
    }

    #[test]
    fn initial_value_is_the_left_limit_at_zero_after_earlier_breakpoints() {
        let s = Signal::sum(&[step(-1.0, 1.0), step(0.0, 1.0)]);
        let (g, moved) = GridReference::sample(&[s], 0.5, 2);
        assert!(!moved);
        assert_eq!(g.start[0], 2.0);
        assert_eq!((g.shapes[0].before, g.shapes[0].last), (1.0, 2.0));
        assert_eq!(g.shapes[0].transition_from, 0);
    }

    fn shape(times: &[f64], left: &[f64], right: &[f64], h: f64, n: usize) -> ReferenceShape {
        let s = Signal::new(times.to_vec(), left.to_vec(), right.to_vec(), 0.0).unwrap();
        GridReference::sample(&[s], h, n).0.shapes[0]
    }

    #[test]
    fn final_transition_starts_after_the_last_pause_or_reversal() {
        // 0 -> 2 at 1, -> 1 at 2: the step down.
        let s = shape(&[1.0, 2.0], &[0.0, 2.0], &[2.0, 1.0], 0.5, 8);
        assert_eq!(
            (s.before, s.last, s.transition_from, s.settled_from),
            (2.0, 1.0, 4, 4)
        );
        // A pause, then a ramp from 2 to 3 and a hold: the ramp from its start.
        let s = shape(
            &[0.5, 2.0, 3.0],
            &[0.0, 0.0, -1.0],
            &[0.0, 0.0, -1.0],
            0.5,
            8,
        );
        assert_eq!((s.before, s.transition_from, s.settled_from), (0.0, 4, 6));
        assert_eq!(s.ramp_end, Some(6));
        // A step and, without a pause, a ramp on the same way: both.
        let s = shape(&[1.0, 2.0], &[0.0, 2.0], &[1.0, 2.0], 0.5, 8);
        assert_eq!((s.before, s.transition_from, s.settled_from), (0.0, 2, 4));
        // Up a ramp, then a jump back down: the jump alone.
        let s = shape(&[0.0, 1.0], &[0.0, 1.0], &[0.0, 0.5], 0.5, 4);
        assert_eq!((s.before, s.last, s.transition_from), (1.0, 0.5, 2));
        // No change at all.
        let s = shape(&[-1.0, 1.0], &[3.0, 3.0], &[3.0, 3.0], 0.5, 4);
        assert_eq!((s.before, s.last), (3.0, 3.0));
        // A ramp, then a hold that carries a few ulp of arithmetic noise: held, as without it.
        let times = [0.0, 1.0, 2.0, 2.5, 3.0, 3.5, 4.0];
        let clean = [0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0];
        let noisy = [0.0, 0.0, 1.0, 1.0 + 4e-16, 1.0 - 9e-16, 1.0 + 2e-15, 1.0];
        let want = shape(&times, &clean, &clean, 0.5, 8);
        assert_eq!(
            (want.before, want.transition_from, want.settled_from),
            (0.0, 2, 4)
        );
        let got = shape(&times, &noisy, &noisy, 0.5, 8);
        assert_eq!(
            (
                got.before,
                got.transition_from,
                got.settled_from,
                got.ramp_end
            ),
            (
                want.before,
                want.transition_from,
                want.settled_from,
                want.ramp_end
            )
        );
        // A constant that carries the noise: no change (before = last, so delta = 0).
        let flat = [1.0, 1.0, 1.0 + 4e-16, 1.0 - 9e-16, 1.0, 1.0 + 2e-15, 1.0];
        let got = shape(&times, &flat, &flat, 0.5, 8);
        assert_eq!(got.before, got.last);
        // A ramp of 1e-6 on an offset of 1000 moves (a tolerance of 1e-9 of the size hid it).
        let big = [1000.0, 1000.0 + 1e-6];
        let got = shape(&[1.0, 2.0], &big, &big, 0.5, 8);
        assert_eq!(
            (got.before, got.transition_from, got.settled_from),
            (1000.0, 2, 4)
        );
    }

    #[test]
    fn kinks_between_grid_points_are_evaluated_at_the_stage_times() {
        // A signal sampled every 1 ms on a 10 ms grid: nothing moves, every stage is exact.
        let (h, n) = (0.01, 50);
        let times: Vec<f64> = (0..=600).map(|i| i as f64 * 1e-3).collect();
        let values: Vec<f64> = times.iter().map(|t| (7.0 * t).sin()).collect();
        let s = Signal::new(times, values.clone(), values, 0.0).unwrap();
        let (g, moved) = GridReference::sample(std::slice::from_ref(&s), h, n);
        assert!(!moved);
        for k in 0..n {
            let t = k as f64 * h;
            assert!((g.start[k] - s.value(t, Side::Right)).abs() < 1e-15);
            assert!((g.mid[k] - s.value(t + 0.5 * h, Side::Right)).abs() < 1e-15);
            assert!((g.end[k] - s.value(t + h, Side::Left)).abs() < 1e-15);
        }
        assert_eq!(g.shapes[0].ramp_end, Some(n));
    }

    #[test]
    fn only_jumps_inside_the_run_are_snapped() {
        // The kink at 0.2 (ramp start) stays, the jump of +2 at 0.7 acts from 0.5; the ones
        // before 0 and after the last grid point 1.0 are left alone.
        let s = Signal::new(
            vec![-0.3, 0.2, 0.7, 1.2],
            vec![0.0, 1.0, 1.5, 3.5],
            vec![1.0, 1.0, 3.5, 9.0],
            0.0,
        )
        .unwrap();
        let (g, moved) = GridReference::sample(std::slice::from_ref(&s), 0.5, 2);
        assert!(moved);
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-15);
        assert!(close(&g.start, &[1.0, 3.3, 3.5]), "{:?}", g.start);
        assert!(close(&g.mid, &[1.05, 3.5]), "{:?}", g.mid);
        assert!(close(&g.end, &[1.3, 3.5]), "{:?}", g.end);
        // The rate over each step, the last sample keeping the last step's.
        assert!(close(&g.rate, &[0.6, 0.4, 0.4]), "{:?}", g.rate);
        assert_eq!(
            GridReference::sample(std::slice::from_ref(&s), 0.5, 0)
                .0
                .rate,
            [0.0]
        );
        // Bit for bit the runners' former per-step `(end - start) / h`, kept at the end.
        for n in [0, 1, 2, 7, 1000] {
            let g = GridReference::sample(std::slice::from_ref(&s), 0.001, n).0;
            let mut rate = 0.0;
            for k in 0..=n {
                if k < n {
                    rate = (g.end[k] - g.start[k]) / g.h;
                }
                assert_eq!(
                    g.rate_at(k)[0].to_bits(),
                    rate.to_bits(),
                    "{n} steps, k = {k}"
                );
            }
        }
        let outside = Signal::new(vec![-0.3, 1.2], vec![0.0; 2], vec![1.0; 2], 0.0).unwrap();
        assert!(!GridReference::sample(&[outside], 0.5, 2).1);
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
    fn off_grid_jump_is_snapped_and_reported() {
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
