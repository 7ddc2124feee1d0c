//! Sampled loops in lanes: the controller of [`crate::sampled`] lane-wise.
//!
//! Between samples a linear sampled loop's step is the collapsed one of the group (the open
//! loop under the held command, [`crate::simulate`]), a truth loop's the four-stage step of
//! its group (module `truth`), so only the sample instants are written here: the delay line
//! of the measured plant states, the command `tau0 - K m_k` (summed as the standard library
//! sums `f64`s, from `-0.0`) with the feedforward, the limits, the
//! anti-windup (conditioning's jump or back-calculation's rate, only where the limits
//! changed a command, as [`Windup::add`](crate::antiwindup::Windup) skips a zero
//! difference), and the forward-Euler update of the integrators, each in
//! `SampledController`'s order. A linear loop's trim input `tau0` is zero, a truth loop's
//! each lane's own ([`SampledLanes::set_trim`]).

use super::add_feedforward;
use super::saturated::{back_calculate, Kind, Limits};
use super::vector::{Mask, V};
use crate::antiwindup::Windup;
use crate::sampled::Sampling;
use crate::simulate::ClosedLoop;

/// The anti-windup of a sampled group: every lane's map, `ni x m` column-major, and whether
/// it moves the sample's integrators (conditioning) or adds to their rates.
#[derive(Clone, Debug)]
struct Correction {
    map: Vec<V>,
    jump: bool,
}

/// The feedforward at a sample: every lane's `F0`, `F1`, and the shared reference `F0` acts
/// on and rate.
pub(super) struct SampleFeedforward<'a> {
    pub(super) f0: &'a [V],
    pub(super) f1: &'a [V],
    pub(super) r: &'a [f64],
    pub(super) rate: &'a [f64],
}

/// A sampled group's controller: every lane's integrator rows and limits, and the run's
/// delay line, sample and update.
#[derive(Clone, Debug)]
pub(super) struct SampledLanes {
    sampling: Sampling,
    /// Grid steps per period.
    steps: usize,
    limits: Option<Limits>,
    correction: Option<Correction>,
    /// The integrator rows of `A` (`ni x n`), `B` (`ni x m`) and `G` (`ni x p`),
    /// column-major.
    a: Vec<V>,
    b: Vec<V>,
    g: Vec<V>,
    /// The trim input `tau0` (`m`).
    u0: Vec<V>,
    /// The ring of the last `delay + 1` measured plant states.
    history: Vec<V>,
    samples: usize,
    /// Grid steps taken in the current period.
    phase: usize,
    /// `m_k` and `xi_{k+1}`.
    meas: Vec<V>,
    next: Vec<V>,
    rates: Vec<V>,
    /// The sample's command and the applied (held) input, with which commands were
    /// changed.
    cmd: Vec<V>,
    pub(super) applied: Vec<V>,
    pub(super) flags: Vec<Mask>,
    f: Vec<V>,
}

impl SampledLanes {
    /// Buffers for loops like `cl` (`n` states, `m` inputs, `p` references) sampled by `s`
    /// every `steps` grid steps, with limits of `limits`' kind.
    pub(super) fn new(
        cl: &ClosedLoop,
        s: Sampling,
        limits: Option<Kind>,
        steps: usize,
    ) -> SampledLanes {
        let (n, m, p, nb) = (cl.n, cl.m, cl.p, s.measured);
        let ni = n - nb;
        let zero = V::splat(0.0);
        let limits = limits.map(|kind| Limits::new(kind, m));
        let q = limits.as_ref().map_or(0, Limits::actuators);
        SampledLanes {
            steps,
            limits,
            correction: cl.anti_windup.as_ref().map(|_| Correction {
                map: vec![zero; ni * m],
                jump: false,
            }),
            a: vec![zero; ni * n],
            b: vec![zero; ni * m],
            g: vec![zero; ni * p],
            u0: vec![zero; m],
            history: vec![zero; (s.delay + 1) * nb],
            samples: 0,
            phase: 0,
            meas: vec![zero; n],
            next: vec![zero; ni],
            rates: vec![zero; ni],
            cmd: vec![zero; m],
            applied: vec![zero; m],
            flags: vec![Mask::splat(false); m],
            f: vec![zero; q],
            sampling: s,
        }
    }

    /// Put `cl`'s integrator rows, limits and anti-windup map in lane `l`.
    pub(super) fn load(&mut self, l: usize, cl: &ClosedLoop) {
        let (n, nb) = (cl.n, self.sampling.measured);
        for i in nb..n {
            let row = i - nb;
            let ni = n - nb;
            for j in 0..n {
                self.a[row + j * ni].0[l] = cl.a[i + j * n];
            }
            for r in 0..cl.m {
                self.b[row + r * ni].0[l] = cl.b[i + r * n];
            }
            for c in 0..cl.p {
                self.g[row + c * ni].0[l] = cl.g[i + c * n];
            }
        }
        if let Some(limits) = self.limits.as_mut() {
            limits.load(l, &cl.saturation);
        }
        if let (Some(c), Some(w)) = (self.correction.as_mut(), Windup::of(cl)) {
            c.jump = w.jump;
            for (t, v) in c.map.iter_mut().zip(w.map()) {
                t.0[l] = *v;
            }
        }
    }

    /// Lane `l`'s trim input `tau0` (zero until set).
    pub(super) fn set_trim(&mut self, l: usize, u0: &[f64]) {
        for (t, v) in self.u0.iter_mut().zip(u0) {
            t.0[l] = *v;
        }
    }

    /// Every value of lane `from` into lane `to` (padding a short group).
    pub(super) fn copy_lane(&mut self, from: usize, to: usize) {
        for v in [&mut self.a, &mut self.b, &mut self.g, &mut self.u0]
            .into_iter()
            .chain(self.correction.as_mut().map(|c| &mut c.map))
        {
            for x in v.iter_mut() {
                x.0[to] = x.0[from];
            }
        }
        if let Some(limits) = self.limits.as_mut() {
            limits.copy_lane(from, to);
        }
    }

    /// Start a run from `x0` (every lane's): the delay line holds its plant part.
    pub(super) fn start(&mut self, x0: &[f64]) {
        let nb = self.sampling.measured;
        for (slot, v) in self.history.iter_mut().zip(x0[..nb].iter().cycle()) {
            *slot = V::splat(*v);
        }
        self.samples = 0;
        self.phase = 0;
    }

    /// How many leading controller states are the plant's (the integrators follow).
    pub(super) fn measured(&self) -> usize {
        self.sampling.measured
    }

    /// Whether this grid step starts a period (its sample is due).
    #[inline(always)]
    pub(super) fn due(&self) -> bool {
        self.phase == 0
    }

    /// The sample at the controller's state `z` (plant part, then integrators; `K` `m x n`
    /// row-major): the delayed measurement, the command with the feedforward (`F0`, `F1` per
    /// lane, the reference it acts on and the rate shared) and the applied input.
    #[inline(always)]
    pub(super) fn sample(&mut self, k: &[V], z: &[V], ff: Option<SampleFeedforward>) {
        let (n, nb) = (z.len(), self.sampling.measured);
        let slots = self.sampling.delay + 1;
        let now = self.samples % slots;
        self.history[now * nb..(now + 1) * nb].copy_from_slice(&z[..nb]);
        let old = (self.samples + 1) % slots;
        self.meas[..nb].copy_from_slice(&self.history[old * nb..(old + 1) * nb]);
        self.meas[nb..].copy_from_slice(&z[nb..n]);
        self.samples += 1;
        for ((u, row), &u0) in self.cmd.iter_mut().zip(k.chunks_exact(n)).zip(&self.u0) {
            let mut sum = V::splat(-0.0);
            for (&kj, &mj) in row.iter().zip(&self.meas) {
                sum = sum + kj * mj;
            }
            *u = u0 - sum;
        }
        if let Some(ff) = ff {
            add_feedforward(ff.f0, ff.f1, ff.r, ff.rate, &mut self.cmd);
        }
        match &self.limits {
            Some(limits) => {
                limits.apply(&self.cmd, &mut self.f, &mut self.applied, &mut self.flags)
            }
            None => {
                self.applied.copy_from_slice(&self.cmd);
                self.flags.fill(Mask::splat(false));
            }
        }
    }

    /// Account for one grid step whose reference at its start is `r0`: at the first step of
    /// a period, `xi_{k+1}` from the sample; at the last, the integrators `xi` become it.
    #[inline(always)]
    pub(super) fn tick(&mut self, r0: &[f64], xi: &mut [V]) {
        let (n, nb) = (self.meas.len(), self.sampling.measured);
        let ni = n - nb;
        if self.phase == 0 {
            self.rates.fill(V::splat(0.0));
            if let Some(c) = &self.correction {
                let target = if c.jump {
                    &mut self.meas[nb..]
                } else {
                    &mut self.rates[..]
                };
                back_calculate(&c.map, &self.cmd, &self.applied, target);
            }
            let period = self.sampling.period;
            for i in 0..ni {
                let mut v = self.rates[i];
                for j in 0..n {
                    v = v + self.a[i + j * ni] * self.meas[j];
                }
                for (r, (&u, &u0)) in self.applied.iter().zip(&self.u0).enumerate() {
                    v = v + self.b[i + r * ni] * (u - u0);
                }
                for (c, &rc) in r0.iter().enumerate() {
                    v = v + self.g[i + c * ni] * rc;
                }
                self.next[i] = self.meas[nb + i] + v * period;
            }
        }
        self.phase += 1;
        if self.phase == self.steps {
            self.phase = 0;
            xi.copy_from_slice(&self.next);
        }
    }
}
