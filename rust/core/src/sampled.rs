//! Sampled (digital) control: the controller acts only at the instants `t_k = k Ts`, the
//! plant runs continuously in between.
//!
//! At `t_k` the controller reads the plant part of its state (deviations from the trim on a
//! truth model), optionally `d` periods old, and with its own integrators `xi_k` forms the
//! measured state `m_k = [x_p(t_{k-d}); xi_k]` (before the start the delayed measurement is
//! the initial state). It commands `tau_k = tau0 - K m_k` (`tau0` the trim input, zero on a
//! linear plant; plus `F0 r(t_k) + F1 r'` with feedforward, `r'` the rate of the grid step
//! starting at `t_k`, `r_s(t_k)` for `r(t_k)` with the ramp law, the reference model's
//! `F0 r_m(t_k) + F1 v_f(t_k) + N_u2 a(t_k)` with the model law, [`crate::feedforward`]),
//! which the saturation or allocation limits and a zero-order hold applies over
//! `[t_k, t_k + Ts)`. Its integrators advance by forward Euler of their rows of the
//! augmented `(A, B, G)`: `xi_{k+1} = xi_k + Ts (A_i m_k + B_i (u_k - tau0) + G_i r(t_k))`
//! (`r(t_k) - l(t_k)` with the model law, its lag at the sample),
//! which for the usual first-order integrator `xi' = r - y` is exactly
//! `xi_{k+1} = xi_k + Ts (r(t_k) - y_k)`, plus `Ts` times the back-calculation correction of
//! the sample's command ([`crate::antiwindup`]) when the loop has one. Conditioning instead
//! moves `xi_k` by its correction `c_k` before this update (`m_k` then holds `xi_k + c_k`).
//! The integrators stay at `xi_k` until `t_{k+1}`, so a recording shows them as the
//! controller holds them (with conditioning: before the sample's `c_k`).
//!
//! The plant (and an actuator lag, driven by the held command) is integrated by the run's
//! RK4 with `dt` dividing `Ts`; the linear and truth steppers hand their state to
//! [`SampledController`] and integrate with its held command.

use crate::antiwindup::Windup;
use crate::error::{CoreError, ErrorKind};
use crate::feedforward::RampPart;
use crate::simulate::ClosedLoop;
use crate::spectrum::Complex;
use nalgebra::DMatrix;

/// The control period and measurement delay of a sampled controller.
#[derive(Clone, Debug, PartialEq)]
pub struct Sampling {
    /// Control period `Ts`, s.
    pub period: f64,
    /// Measurement delay in whole periods.
    pub delay: usize,
    /// How many leading controller states are measured from the plant; the rest are the
    /// controller's integrators, which it updates itself.
    pub measured: usize,
}

/// Longest measurement delay, in control periods: the delay line holds this many plant
/// states per period, and the sampled spectrum is of `n + delay * measured` states.
pub const MAX_DELAY: usize = 100;

impl Sampling {
    /// Check the period, the delay ([`MAX_DELAY`]) and the split of the loop's `n` states.
    pub fn validate(&self, n: usize) -> Result<(), CoreError> {
        if self.delay > MAX_DELAY {
            return Err(CoreError::simulation(format!(
                "a measurement delay of {} periods is beyond the {MAX_DELAY} this controller \
                 model holds; a longer delay in time takes a larger Ts",
                self.delay
            )));
        }
        if !(self.period > 0.0 && self.period.is_finite()) {
            return Err(CoreError::simulation(format!(
                "the control period Ts must be positive and finite, got {}",
                self.period
            )));
        }
        if self.measured > n {
            return Err(CoreError::simulation(format!(
                "{} measured states for a controller of {n} states",
                self.measured
            )));
        }
        Ok(())
    }

    /// Grid steps of `h` per period: `h` must divide `Ts` (to 1e-9 relative); the error has
    /// the caller's `kind`.
    pub fn steps_per_period(&self, h: f64, kind: ErrorKind) -> Result<usize, CoreError> {
        let steps = (self.period / h).round();
        if steps >= 1.0 && (steps * h - self.period).abs() <= 1e-9 * self.period {
            Ok(steps as usize)
        } else {
            Err(CoreError {
                kind,
                message: format!(
                    "dt must divide Ts: dt = {h} s, Ts = {} s (Ts / dt = {}); choose dt = Ts / N",
                    self.period,
                    self.period / h
                ),
            })
        }
    }
}

/// The controller of a sampled loop: its period counter, delayed measurements, held command
/// and the integrators it will hold from the next sample on. The steppers own the state
/// vector (integrators included) and the command buffers; this owns the sampling logic.
pub(crate) struct SampledController {
    steps: usize,
    period: f64,
    /// Grid steps taken in the current period.
    phase: usize,
    /// Whether the current period's command has been computed.
    fresh: bool,
    /// Ring of the last `delay + 1` measured plant states (`measured` values each).
    history: Vec<f64>,
    slots: usize,
    /// Samples taken, which selects the ring slots.
    samples: usize,
    /// `m_k`: the delayed plant measurement and the integrators.
    meas: Vec<f64>,
    /// `xi_{k+1}`, taking effect at the end of the period.
    next: Vec<f64>,
    /// The trim input `tau0`.
    u0: Vec<f64>,
    windup: Option<Windup>,
    /// The integrators' rates at the sample (scratch).
    rates: Vec<f64>,
}

impl SampledController {
    /// For `cl` (with `sampling` set and checked against `h`), starting at the controller
    /// state `x0` (its plant part fills the delay line), around the trim input `u0`.
    pub(crate) fn new(cl: &ClosedLoop, s: &Sampling, h: f64, x0: &[f64], u0: &[f64]) -> Self {
        let nb = s.measured;
        SampledController {
            // Checked by the run's setup ([`ClosedLoop::check_step`]).
            steps: s.steps_per_period(h, ErrorKind::Simulation).unwrap_or(1),
            period: s.period,
            phase: 0,
            fresh: false,
            history: x0[..nb].repeat(s.delay + 1),
            slots: s.delay + 1,
            samples: 0,
            meas: vec![0.0; cl.n],
            next: vec![0.0; cl.n - nb],
            u0: u0.to_vec(),
            windup: Windup::of(cl),
            rates: vec![0.0; cl.n - nb],
        }
    }

    /// Take the sample of the current period if it is due and not taken: the controller's
    /// state `x` (plant part, then integrators), with the feedforward of the reference `r`
    /// and rate `rate` at the sample if the loop has one (through `ramp`, the law's
    /// reference), gives the command `u_cmd` and, through the saturation, the applied
    /// `u_sat`. Outside a sample instant the buffers keep the held command.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn sample(
        &mut self,
        cl: &ClosedLoop,
        x: &[f64],
        ramp: &mut RampPart,
        r: &[f64],
        rate: &[f64],
        u_cmd: &mut [f64],
        u_sat: &mut [f64],
        saturated: &mut [bool],
        scratch: &mut [f64],
    ) {
        if self.phase != 0 || self.fresh {
            return;
        }
        let (nb, slots) = (cl.n - self.next.len(), self.slots);
        let (plant, xi) = x[..cl.n].split_at(nb);
        let now = self.samples % slots;
        self.history[now * nb..(now + 1) * nb].copy_from_slice(plant);
        // The oldest slot is `delay` samples back (the initial state until it is written).
        let old = (self.samples + 1) % slots;
        self.meas[..nb].copy_from_slice(&self.history[old * nb..(old + 1) * nb]);
        self.meas[nb..].copy_from_slice(xi);
        self.samples += 1;
        for (r, u) in u_cmd.iter_mut().enumerate() {
            *u = self.u0[r]
                - (0..cl.n)
                    .map(|j| cl.k[r + j * cl.m] * self.meas[j])
                    .sum::<f64>();
        }
        if let Some(ff) = &cl.feedforward {
            ramp.add(ff, r, 0.0, rate, u_cmd);
        }
        cl.saturation.apply(u_cmd, u_sat, saturated, scratch);
        self.fresh = true;
    }

    /// Account for one grid step whose reference at its start is `r0`; at the first step of
    /// a period this computes `xi_{k+1}` from the sample, its command `u_cmd` and the
    /// applied `u_sat`, the integrators' reference `r0 - lag` (`lag`: the model law's at the
    /// sample, [`RampPart::lag`]; empty for the other laws). Returns the integrators to hold
    /// from now on when the step ends the period.
    pub(crate) fn tick(
        &mut self,
        cl: &ClosedLoop,
        r0: &[f64],
        lag: &[f64],
        u_cmd: &[f64],
        u_sat: &[f64],
    ) -> Option<&[f64]> {
        let n = cl.n;
        let nb = n - self.next.len();
        if self.phase == 0 {
            // The rates start at back-calculation's correction, zero without one;
            // conditioning instead moves the sample's integrators, which the update then
            // continues from.
            self.rates.fill(0.0);
            match &self.windup {
                Some(w) if w.jump => w.add(u_cmd, u_sat, &mut self.meas[nb..]),
                Some(w) => w.add(u_cmd, u_sat, &mut self.rates),
                None => {}
            }
            for ((slot, i), &v0) in self.next.iter_mut().zip(nb..n).zip(&self.rates) {
                let mut v = v0;
                for j in 0..n {
                    v += cl.a[i + j * n] * self.meas[j];
                }
                for r in 0..cl.m {
                    v += cl.b[i + r * n] * (u_sat[r] - self.u0[r]);
                }
                for c in 0..cl.p {
                    v += cl.g[i + c * n] * r0[c];
                }
                for (c, &l) in lag.iter().enumerate() {
                    v -= cl.g[i + c * n] * l;
                }
                *slot = self.meas[i] + self.period * v;
            }
        }
        self.phase += 1;
        if self.phase < self.steps {
            return None;
        }
        self.phase = 0;
        self.fresh = false;
        Some(&self.next)
    }
}

/// The one-period transition `w_{k+1} = Phi w_k` of a sampled loop (`n` states, of which
/// `s.measured` are the plant's, `m` inputs, column-major `A`, `B`, `K`) with its command
/// unclipped and no reference, at the sample instants, as [`SampledController`] runs it:
/// `w_k = [x_p(t_k); xi_k; x_p(t_{k-1}); ..; x_p(t_{k-d})]`, so `Phi` is
/// `(n + d measured)` square. The plant rows hold `u_k` and the integrators over the period
/// (exactly, by the matrix exponential of `[[A_p, A_pi, B_p], [0, 0, 0], [0, 0, 0]] Ts`); the
/// integrators advance by forward Euler. Its eigenvalues `z` are the loop's poles; `ln(z) / Ts`
/// maps them to the `s`-plane ([`s_plane`]), so the loop is stable iff every `|z| < 1`.
pub fn transition(
    a: &[f64],
    b: &[f64],
    k: &[f64],
    n: usize,
    m: usize,
    s: &Sampling,
) -> DMatrix<f64> {
    let (nb, d, ts) = (s.measured, s.delay, s.period);
    // Plant rows only: the integrators are held between samples.
    let aug = DMatrix::from_fn(n + m, n + m, |i, j| match (i < nb, j < n) {
        (true, true) => a[i + j * n] * ts,
        (true, false) => b[i + (j - n) * n] * ts,
        _ => 0.0,
    })
    .exp();
    // Entries of the measured vector m_k = [x_p(t_{k-d}); xi_k] within w_k.
    let plant_at = |lag: usize, i: usize| if lag == 0 { i } else { n + (lag - 1) * nb + i };
    let meas = |j: usize| if j < nb { plant_at(d, j) } else { j };
    let dim = n + d * nb;
    let mut phi = DMatrix::<f64>::zeros(dim, dim);
    // u_k = -K m_k, as a row over w_k for each input.
    let mut u = DMatrix::<f64>::zeros(m, dim);
    for r in 0..m {
        for j in 0..n {
            u[(r, meas(j))] -= k[r + j * m];
        }
    }
    for i in 0..nb {
        for j in 0..n {
            phi[(i, j)] += aug[(i, j)];
        }
        for r in 0..m {
            for c in 0..dim {
                phi[(i, c)] += aug[(i, n + r)] * u[(r, c)];
            }
        }
    }
    for i in nb..n {
        phi[(i, i)] += 1.0;
        for j in 0..n {
            phi[(i, meas(j))] += ts * a[i + j * n];
        }
        for r in 0..m {
            for c in 0..dim {
                phi[(i, c)] += ts * b[i + r * n] * u[(r, c)];
            }
        }
    }
    // The delay line shifts by one period.
    for lag in 1..=d {
        for i in 0..nb {
            phi[(plant_at(lag, i), plant_at(lag - 1, i))] = 1.0;
        }
    }
    phi
}

/// Poles of a sampled loop this close to `z = 0` are deadbeat (`s = -inf`): a delay line's
/// zero poles come out of the eigensolver as rounding noise of about `1e-15`.
pub const DEADBEAT_POLE: f64 = 1e-9;

/// A `z`-plane pole of a loop sampled every `period` seconds as the `s`-plane eigenvalue
/// `ln(z) / Ts` (principal branch: `|Im| <= pi / Ts`); a pole within [`DEADBEAT_POLE`] of
/// `z = 0` maps to `-inf`.
pub fn s_plane(z: Complex, period: f64) -> Complex {
    if z.abs() <= DEADBEAT_POLE {
        return Complex::new(f64::NEG_INFINITY, 0.0);
    }
    Complex::new(z.abs().ln() / period, z.im.atan2(z.re) / period)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn every(period: f64) -> Sampling {
        Sampling {
            period,
            delay: 0,
            measured: 2,
        }
    }

    #[test]
    fn the_step_must_divide_the_period() {
        assert_eq!(every(0.1).steps_per_period(0.01, ErrorKind::Sweep), Ok(10));
        assert_eq!(every(0.01).steps_per_period(0.01, ErrorKind::Sweep), Ok(1));
        let e = every(0.105)
            .steps_per_period(0.01, ErrorKind::Bottom)
            .unwrap_err();
        assert_eq!(e.kind, ErrorKind::Bottom);
        assert!(
            e.message.contains("dt = 0.01 s, Ts = 0.105 s"),
            "{}",
            e.message
        );
        // A step longer than the period cannot divide it.
        assert!(every(0.005)
            .steps_per_period(0.01, ErrorKind::Sweep)
            .is_err());
    }

    #[test]
    fn the_transition_of_a_scalar_loop_is_its_zoh_discretisation() {
        // x' = a x + b u, u = -k x(t_{k-d}): phi = e^{aT}, gamma = (e^{aT} - 1) b / a.
        let (a, b, k, ts): (f64, f64, f64, f64) = (-0.7, 2.0, 0.4, 0.3);
        let (phi, gamma) = ((a * ts).exp(), ((a * ts).exp() - 1.0) * b / a);
        let s = |delay| Sampling {
            period: ts,
            delay,
            measured: 1,
        };
        let t0 = transition(&[a], &[b], &[k], 1, 1, &s(0));
        assert!((t0[(0, 0)] - (phi - gamma * k)).abs() < 1e-14, "{t0}");
        // With one period of delay the state is [x_k, x_{k-1}].
        let t1 = transition(&[a], &[b], &[k], 1, 1, &s(1));
        let want = [[phi, -gamma * k], [1.0, 0.0]];
        for (i, row) in want.iter().enumerate() {
            for (j, w) in row.iter().enumerate() {
                assert!((t1[(i, j)] - w).abs() < 1e-14, "{t1}");
            }
        }
        // An integrator xi' = -x (reference 0) advances by forward Euler of the measurement.
        let a2 = [a, -1.0, 0.0, 0.0];
        let t2 = transition(&a2, &[b, 0.0], &[k, 0.5], 2, 1, &s(0));
        assert!((t2[(0, 1)] - (-gamma * 0.5)).abs() < 1e-14);
        assert!(
            (t2[(1, 0)] - (-ts)).abs() < 1e-15 && t2[(1, 1)] == 1.0,
            "{t2}"
        );
        let z = s_plane(Complex::new(0.5, 0.0), ts);
        assert!((z.re - 0.5f64.ln() / ts).abs() < 1e-15 && z.im == 0.0);
    }

    #[test]
    fn bad_periods_and_splits_are_errors() {
        for period in [0.0, -0.1, f64::NAN, f64::INFINITY] {
            assert!(every(period).validate(3).is_err());
        }
        assert!(every(0.1).validate(1).is_err());
        assert!(every(0.1).validate(2).is_ok());
    }
}
