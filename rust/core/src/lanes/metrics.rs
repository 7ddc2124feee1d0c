//! [`MetricsAccumulator::push`] lane-wise: the running maxima as compares and blends, the
//! settling band as a lane mask, and the rare events (the first sample of the transition,
//! 10 % and 90 % crossings, entering the band) handled lane by lane when a mask says one
//! happened, with the scalar accumulator's own formulas. Each lane's running values go back
//! into its [`MetricsAccumulator`] ([`LaneMetrics::hand_back`]), whose `finish` then gives
//! the metrics exactly as for a run pushed sample by sample.

use super::vector::{Mask, V};
use super::LANES;
use crate::metrics::{MetricsAccumulator, OutputState};

/// One tracked output's running values, per lane.
#[derive(Clone, Debug)]
struct Output {
    /// The output's constants and initial running values (a reset accumulator's).
    init: OutputState,
    max_error: V,
    last_error: V,
    ramp_end_error: V,
    max_beyond: V,
    max_wrong_way: V,
    t10: V,
    t90: V,
    has_t10: Mask,
    has_t90: Mask,
    settle_at: V,
    outside: Mask,
    /// The previous sample's time (the same in every lane) and progress, once there is one.
    tp: Option<f64>,
    fp: V,
}

// The lane by lane work of the rare events, out of line: inlined, LLVM computes every
// lane's flags for it ahead of the test that skips it, in general-purpose registers, at
// every step. The masks are computed again inside from the output's flags, not built for
// the call: a mask built to be passed became a masked store, which stalls the next load of it
// on AMD.
impl Output {
    /// The lanes still searching (no 90 % time yet) that crossed 10 % and 90 % between the
    /// previous sample (progress `self.fp`) and this one (`frac`).
    #[inline(always)]
    fn crossed(&self, frac: &V) -> (Mask, Mask) {
        let searching = self.has_t90.not();
        let c10 = searching
            .and_not(self.has_t10)
            .and(self.fp.lt(V::splat(0.1)))
            .and(frac.ge(V::splat(0.1)));
        let c90 = searching
            .and(self.fp.lt(V::splat(0.9)))
            .and(frac.ge(V::splat(0.9)));
        (c10, c90)
    }

    /// The first sample: the lanes still searching at or beyond 10 % and 90 % already.
    #[cold]
    #[inline(never)]
    fn first_crossings(&mut self, t: f64, frac: &V) {
        let searching = self.has_t90.not();
        let (at10, at90) = (frac.ge(V::splat(0.1)), frac.ge(V::splat(0.9)));
        for l in 0..LANES {
            if searching.get(l) && at10.get(l) {
                self.t10.0[l] = t;
                self.has_t10.set(l, true);
            }
            if searching.get(l) && at90.get(l) {
                self.t90.0[l] = t;
                self.has_t90.set(l, true);
            }
        }
    }

    /// The times of the crossings ([`Self::crossed`]) between the previous sample (`tp`) and
    /// this one (`t`, progress `frac`).
    #[cold]
    #[inline(never)]
    fn crossings(&mut self, tp: f64, t: f64, frac: &V) {
        let (c10, c90) = self.crossed(frac);
        for l in 0..LANES {
            let (fp, f) = (self.fp.0[l], frac.0[l]);
            if c10.get(l) {
                self.t10.0[l] = OutputState::crossing(tp, fp, t, f, 0.1);
                self.has_t10.set(l, true);
            }
            if c90.get(l) {
                self.t90.0[l] = OutputState::crossing(tp, fp, t, f, 0.9);
                self.has_t90.set(l, true);
            }
        }
    }

    /// The times at which the lanes `was_outside` the settling band and now inside entered
    /// it, between the previous sample (`tp`) and this one (`t`, `dev` from the final value).
    #[cold]
    #[inline(never)]
    fn band_entries(&mut self, was_outside: &Mask, tp: f64, t: f64, dev: &V) {
        let entered = was_outside.and_not(self.outside);
        for l in (0..LANES).filter(|&l| entered.get(l)) {
            self.settle_at.0[l] = self.init.band_entry(tp, self.fp.0[l], t, dev.0[l]);
        }
    }
}

/// The metrics of a group's lanes over one run.
#[derive(Clone, Debug, Default)]
pub(crate) struct LaneMetrics {
    outputs: Vec<Output>,
    peaks: Vec<V>,
    /// Per input, the samples whose command was saturated (a count, exact in `f64`).
    saturated: Vec<V>,
    h: f64,
}

impl LaneMetrics {
    /// Start every lane where `acc`, reset for the run, starts.
    pub(crate) fn start(&mut self, acc: &mut MetricsAccumulator, inputs: usize, h: f64) {
        self.outputs.clear();
        for st in acc.outputs_mut().iter() {
            self.outputs.push(Output {
                init: st.clone(),
                max_error: V::splat(st.max_error),
                last_error: V::splat(st.last_error),
                ramp_end_error: V::splat(st.ramp_end_error),
                max_beyond: V::splat(st.max_beyond),
                max_wrong_way: V::splat(st.max_wrong_way),
                t10: V::splat(0.0),
                t90: V::splat(0.0),
                has_t10: Mask::splat(false),
                has_t90: Mask::splat(false),
                settle_at: V::splat(st.settle_at),
                outside: Mask::splat(st.outside),
                tp: None,
                fp: V::splat(0.0),
            });
        }
        self.peaks.clear();
        self.peaks.resize(inputs, V::splat(0.0));
        self.saturated.clear();
        self.saturated.resize(inputs, V::splat(0.0));
        self.h = h;
    }

    /// Add grid sample `k`: tracked outputs `y`, references `r` (shared), applied inputs `u`
    /// and, with limits, which commands were saturated.
    #[inline(always)]
    pub(crate) fn push(
        &mut self,
        k: usize,
        y: &[V],
        r: &[f64],
        u: &[V],
        saturated: Option<&[Mask]>,
    ) {
        let t = k as f64 * self.h;
        for (o, (&yo, &ro)) in self.outputs.iter_mut().zip(y.iter().zip(r)) {
            let err = V::splat(ro) - yo;
            o.max_error = o.max_error.larger(err.abs());
            o.last_error = err;
            let st = &o.init;
            if st.ramp_end == k {
                o.ramp_end_error = err;
            }
            let shape = st.shape;
            if st.delta == 0.0 || k < shape.transition_from {
                continue;
            }
            o.max_beyond = o
                .max_beyond
                .larger(V::splat(st.sign) * (yo - V::splat(shape.last)));
            o.max_wrong_way = o
                .max_wrong_way
                .larger(V::splat(-st.sign) * (yo - V::splat(shape.before)));
            let frac = (yo - V::splat(shape.before)) * V::splat(st.inv_delta);
            let searching = o.has_t90.not();
            if searching.any() {
                match o.tp {
                    None => o.first_crossings(t, &frac),
                    Some(tp) => {
                        let (c10, c90) = o.crossed(&frac);
                        if c10.or(c90).any() {
                            o.crossings(tp, t, &frac);
                        }
                    }
                }
            }
            if k >= shape.settled_from {
                let dev = (yo - V::splat(shape.last)).abs();
                let was_outside = o.outside;
                o.outside = dev.gt(V::splat(o.init.band));
                let entered = was_outside.and_not(o.outside);
                // A lane can only have been outside after a previous sample.
                if let (true, Some(tp)) = (entered.any(), o.tp) {
                    o.band_entries(&was_outside, tp, t, &dev);
                }
            }
            o.tp = Some(t);
            o.fp = frac;
        }
        for (peak, &uj) in self.peaks.iter_mut().zip(u) {
            *peak = peak.larger(uj.abs());
        }
        if let Some(flags) = saturated {
            for (count, &sat) in self.saturated.iter_mut().zip(flags) {
                *count = *count + V::select(sat, V::splat(1.0), V::splat(0.0));
            }
        }
    }

    /// Write lane `lane`'s running values after `samples` pushes into `acc` (the accumulator
    /// the run was started from).
    pub(crate) fn hand_back(&self, lane: usize, samples: usize, acc: &mut MetricsAccumulator) {
        for (st, o) in acc.outputs_mut().iter_mut().zip(&self.outputs) {
            st.max_error = o.max_error.0[lane];
            st.last_error = o.last_error.0[lane];
            st.ramp_end_error = o.ramp_end_error.0[lane];
            st.max_beyond = o.max_beyond.0[lane];
            st.max_wrong_way = o.max_wrong_way.0[lane];
            st.t10 = o.has_t10.get(lane).then_some(o.t10.0[lane]);
            st.t90 = o.has_t90.get(lane).then_some(o.t90.0[lane]);
            st.settle_at = o.settle_at.0[lane];
            st.outside = o.outside.get(lane);
            st.prev = o.tp.map(|tp| (tp, o.fp.0[lane]));
        }
        let inputs = self.peaks.iter().zip(&self.saturated);
        acc.set_run(
            inputs.map(|(p, c)| (p.0[lane], c.0[lane] as usize)),
            samples,
        );
    }
}
