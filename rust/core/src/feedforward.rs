//! Two-degree-of-freedom ramp feedforward: the steady state and input of the plant for a
//! reference and its rate, so that ramps are tracked without steady error while the feedback
//! keeps its eigenstructure.
//!
//! With the plant part `(A_p, B_p, C_p)` of the loop (its first `measured` states, `C_p` the
//! tracked outputs `E` on them), a ramp reference `r(t) = r + t v` is held by
//! `x_ff = N_x0 r + N_x1 v`, `u_ff = N_u0 r + N_u1 v` with
//!
//! `[A_p B_p; C_p 0] [N_x0; N_u0] = [0; I]` and `[A_p B_p; C_p 0] [N_x1; N_u1] = [N_x0; 0]`
//!
//! (then `A_p x_ff + B_p u_ff = x_ff'` and `C_p x_ff = r + t v`). The controller feeds back
//! the deviation from it, `u = u_ff - K_x (x - x_ff) - K_xi xi = -K m + F0 r + F1 r'` with
//! `F0 = N_u0 + K_x N_x0` and `F1 = N_u1 + K_x N_x1`: the error `x - x_ff` and the
//! integrators then obey the closed loop `A - B K` unforced on a ramp, so they decay with its
//! eigenvalues and the integrators see no error.
//!
//! With more inputs than outputs (MARES: surge force, heave force and pitch moment for pitch
//! and depth) the steady state is not unique; the minimum-norm solution is taken (for MARES
//! it leaves the decoupled surge channel at rest). The steady state must exist for every
//! output: an output whose unit reference (or unit ramp) has no steady state is an error that
//! names it.
//!
//! Two laws ([`FeedforwardKind`]) share these gains. The full law commands
//! `u = -K m + F0 r + F1 r'`: a reference step goes straight to the command through `F0`,
//! and a loop that tracks a ramp in a channel without steady error overshoots a step in it
//! (paper design: the 1 m depth step 24.6 %, none without feedforward). The ramp law commands
//! `u = -K m + F0 r_s + F1 r'` with `r_s`, the reference's ramp part, the integral of the
//! in-step rates from the reference's initial value, `r_s(t) = r(0) + int_0^t r' dt`: jumps
//! after the start never enter it, so steps are left to the integrators and fly as without
//! feedforward, while a ramp is held as by the full law once its start's jump in rate has
//! passed (`F0 r_s` then differs from `F0 r` by the constant `F0` times the steps so far,
//! which the integrators absorb).
//!
//! Every stepper (linear four-stage and collapsed, truth model, sampled controller) adds the
//! same [`Feedforward::add`] with the reference [`RampPart::at`] gives it.

use nalgebra::DMatrix;

use crate::error::{CoreError, ErrorKind};
use crate::simulate::ClosedLoop;

/// Which reference the feedforward's `F0` acts on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FeedforwardKind {
    /// `F0 r`: the reference itself, steps included.
    #[default]
    Full,
    /// `F0 r_s`: the reference's ramp part, `r(0)` plus the integral of its in-step rates.
    Ramp,
}

/// The feedforward of a loop: the steady-state maps and the command gains, column-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Feedforward {
    /// The law: `F0` on the reference or on its ramp part.
    pub kind: FeedforwardKind,
    /// Plant states (the leading `measured` of the loop's `n`).
    pub measured: usize,
    /// `N_x0`, the steady state per unit reference: `measured x p`.
    pub nx0: Vec<f64>,
    /// `N_x1`, the steady state per unit reference rate: `measured x p`.
    pub nx1: Vec<f64>,
    /// `N_u0`, the steady input per unit reference: `m x p`.
    pub nu0: Vec<f64>,
    /// `N_u1`, the steady input per unit reference rate: `m x p`.
    pub nu1: Vec<f64>,
    /// `F0 = N_u0 + K_x N_x0`, the command per unit reference: `m x p`.
    pub f0: Vec<f64>,
    /// `F1 = N_u1 + K_x N_x1`, the command per unit reference rate: `m x p`.
    pub f1: Vec<f64>,
}

impl Feedforward {
    /// The full-law feedforward of `cl` (its `A`, `B`, `E`, `K`) whose first `measured`
    /// states are the plant's ([`Self::with_kind`] for the ramp law); errors have the
    /// caller's `kind`.
    pub fn new(cl: &ClosedLoop, measured: usize, kind: ErrorKind) -> Result<Self, CoreError> {
        let (n, m, p, nb) = (cl.n, cl.m, cl.p, measured);
        let err = |message: String| CoreError { kind, message };
        if nb > n || nb == 0 {
            return Err(err(format!(
                "feedforward: {nb} plant states for a loop of {n} states"
            )));
        }
        if [&cl.a, &cl.b, &cl.e, &cl.k]
            .iter()
            .any(|v| v.iter().any(|x| !x.is_finite()))
        {
            return Err(CoreError::non_finite(
                kind,
                "the feedforward's model or gain",
            ));
        }
        if let Some((i, j)) = (0..p)
            .flat_map(|i| (nb..n).map(move |j| (i, j)))
            .find(|&(i, j)| cl.e[i + j * p] != 0.0)
        {
            return Err(err(format!(
                "feedforward: tracked output {i} involves controller state {j}, an integrator \
                 (the plant has {nb} states); the outputs must be plant states"
            )));
        }
        // [A_p B_p; C_p 0], (nb + p) x (nb + m).
        let (rows, cols) = (nb + p, nb + m);
        let sys = DMatrix::from_fn(rows, cols, |i, j| match (i < nb, j < nb) {
            (true, true) => cl.a[i + j * n],
            (true, false) => cl.b[i + (j - nb) * n],
            (false, true) => cl.e[(i - nb) + j * p],
            (false, false) => 0.0,
        });
        let scale = sys.amax().max(f64::MIN_POSITIVE);
        let pinv = sys
            .clone()
            .pseudo_inverse(1e-12 * scale)
            .map_err(|_| err("feedforward: the steady-state system has no SVD".into()))?;
        let step_rhs = DMatrix::from_fn(rows, p, |i, c| if i == nb + c { 1.0 } else { 0.0 });
        let step = &pinv * &step_rhs;
        let ramp_rhs = DMatrix::from_fn(rows, p, |i, c| if i < nb { step[(i, c)] } else { 0.0 });
        let ramp = &pinv * &ramp_rhs;
        // A reference whose steady state does not exist leaves a residual.
        for (sol, rhs, what) in [
            (&step, &step_rhs, "a constant value"),
            (&ramp, &ramp_rhs, "a constant rate (ramp)"),
        ] {
            let res = &sys * sol - rhs;
            if let Some(c) =
                (0..p).find(|&c| res.column(c).amax() > 1e-8 * (1.0 + scale * sol.column(c).amax()))
            {
                return Err(err(format!(
                    "feedforward: tracked output {c} cannot be held at {what}: no steady state \
                     of the plant (A_p x + B_p u = x', C_p x = r) makes it follow its reference \
                     while the other outputs stay at theirs ([A_p B_p; C_p 0] is singular in \
                     that output; an output needs an input that moves it in steady state)"
                )));
            }
        }
        let block = |s: &DMatrix<f64>, r0: usize, nr: usize| s.rows(r0, nr).into_owned();
        let (nx0, nu0) = (block(&step, 0, nb), block(&step, nb, m));
        let (nx1, nu1) = (block(&ramp, 0, nb), block(&ramp, nb, m));
        let k_x = DMatrix::from_fn(m, nb, |r, j| cl.k[r + j * m]);
        let f0 = &nu0 + &k_x * &nx0;
        let f1 = &nu1 + &k_x * &nx1;
        let flat = |v: DMatrix<f64>| v.as_slice().to_vec();
        Ok(Feedforward {
            kind: FeedforwardKind::Full,
            measured: nb,
            nx0: flat(nx0),
            nx1: flat(nx1),
            nu0: flat(nu0),
            nu1: flat(nu1),
            f0: flat(f0),
            f1: flat(f1),
        })
    }

    /// The same gains under the law `kind`.
    pub fn with_kind(self, kind: FeedforwardKind) -> Self {
        Feedforward { kind, ..self }
    }

    /// Check the shapes against a loop of `n` states, `m` inputs and `p` references.
    pub(crate) fn validate(&self, n: usize, m: usize, p: usize) -> Result<(), CoreError> {
        if self.measured > n {
            return Err(CoreError::simulation(format!(
                "the feedforward holds {} plant states but the loop has {n} states",
                self.measured
            )));
        }
        if self.f0.len() != m * p || self.f1.len() != m * p {
            return Err(CoreError::simulation(format!(
                "the feedforward gains must be {m} x {p} (inputs x references)"
            )));
        }
        if self.f0.iter().chain(&self.f1).any(|v| !v.is_finite()) {
            return Err(CoreError::non_finite(
                ErrorKind::Simulation,
                "the feedforward gains",
            ));
        }
        Ok(())
    }

    /// `u += F0 r + F1 rate`, `r` the reference `F0` acts on ([`RampPart::at`]).
    #[inline]
    pub(crate) fn add(&self, r: &[f64], rate: &[f64], u: &mut [f64]) {
        let m = u.len();
        for (c, (&rc, &vc)) in r.iter().zip(rate).enumerate() {
            for (j, uj) in u.iter_mut().enumerate() {
                *uj += self.f0[j + c * m] * rc + self.f1[j + c * m] * vc;
            }
        }
    }
}

/// The reference a loop's `F0` acts on over a run: the reference itself for the full law (no
/// state), its ramp part `r_s` for the ramp law. `r_s` is linear inside a step,
/// `r_s(t_k + tau) = r_s(t_k) + tau r'`, `r'` the step's rate, so the collapsed form stays
/// exact.
#[derive(Clone, Debug)]
pub(crate) struct RampPart {
    /// `r_s` at the current step's start (empty for the full law or without feedforward).
    start: Vec<f64>,
    /// `r_s` inside the step, where a stage evaluates it.
    stage: Vec<f64>,
    started: bool,
}

impl RampPart {
    /// The ramp part of `cl`'s feedforward, if it has the ramp law.
    pub(crate) fn of(cl: &ClosedLoop) -> Self {
        let ramp = cl
            .feedforward
            .as_ref()
            .is_some_and(|ff| ff.kind == FeedforwardKind::Ramp);
        let p = if ramp { cl.p } else { 0 };
        RampPart {
            start: vec![0.0; p],
            stage: vec![0.0; p],
            started: false,
        }
    }

    /// Whether `F0` acts on the ramp part.
    #[inline]
    pub(crate) fn is_ramp(&self) -> bool {
        !self.start.is_empty()
    }

    /// `r_s` at the current step's start, beginning at `r` (the first reference seen).
    #[inline]
    pub(crate) fn begin(&mut self, r: &[f64]) -> &[f64] {
        if !self.started && self.is_ramp() {
            self.start.copy_from_slice(r);
            self.started = true;
        }
        &self.start
    }

    /// The reference `F0` acts on `tau` into the step whose reference there is `r` and
    /// whose rate is `rate`.
    #[inline]
    pub(crate) fn at<'a>(&'a mut self, r: &'a [f64], tau: f64, rate: &[f64]) -> &'a [f64] {
        if !self.is_ramp() {
            return r;
        }
        for ((s, &s0), &v) in self.stage.iter_mut().zip(&self.start).zip(rate) {
            *s = s0 + tau * v;
        }
        &self.stage
    }

    /// Close a step of length `h` at rate `rate`.
    #[inline]
    pub(crate) fn end_step(&mut self, h: f64, rate: &[f64]) {
        for (s, &v) in self.start.iter_mut().zip(rate) {
            *s += h * v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::Saturation;

    /// The double integrator with an integrator on x0 (states [x0, x1, xi]).
    fn tracking_loop() -> ClosedLoop {
        ClosedLoop {
            n: 3,
            m: 1,
            p: 1,
            a: vec![0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            b: vec![0.0, 1.0, 0.0],
            g: vec![0.0, 0.0, 1.0],
            e: vec![1.0, 0.0, 0.0],
            k: vec![11.0, 6.0, -6.0],
            saturation: Saturation::None,
            lag: None,
            sampling: None,
            anti_windup: None,
            feedforward: None,
        }
    }

    #[test]
    fn the_steady_state_holds_a_ramp() {
        let cl = tracking_loop();
        let ff = Feedforward::new(&cl, 2, ErrorKind::Simulation).unwrap();
        // x0 = r + t v needs x1 = v and no force: N_x0 = [1, 0], N_x1 = [0, 1], N_u = 0.
        let close = |got: &[f64], want: &[f64]| {
            assert!(
                got.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12),
                "{got:?} != {want:?}"
            )
        };
        close(&ff.nx0, &[1.0, 0.0]);
        close(&ff.nx1, &[0.0, 1.0]);
        close(&[ff.nu0[0], ff.nu1[0]], &[0.0, 0.0]);
        close(&[ff.f0[0], ff.f1[0]], &[11.0, 6.0]);
        let mut u = [0.5];
        ff.add(&[2.0], &[3.0], &mut u);
        assert!((u[0] - (0.5 + 22.0 + 18.0)).abs() < 1e-12);
    }

    #[test]
    fn an_output_that_cannot_be_held_is_named() {
        // The input drives only x1; x1 is tracked and is a pure integrator of... nothing:
        // x0' = -x0 + u, x1' = 0 (uncontrolled). Track [x0, x1] with two inputs, the second
        // reaching nothing.
        let cl = ClosedLoop {
            n: 2,
            m: 2,
            p: 2,
            a: vec![-1.0, 0.0, 0.0, 0.0],
            b: vec![1.0, 0.0, 0.0, 0.0],
            g: vec![0.0; 4],
            e: vec![1.0, 0.0, 0.0, 1.0],
            k: vec![0.0; 4],
            saturation: Saturation::None,
            lag: None,
            sampling: None,
            anti_windup: None,
            feedforward: None,
        };
        // x1 can sit at any constant but never follow a ramp: x1' = 0.
        let e = Feedforward::new(&cl, 2, ErrorKind::Sweep).unwrap_err();
        assert_eq!(e.kind, ErrorKind::Sweep);
        assert!(
            e.message
                .contains("output 1 cannot be held at a constant rate"),
            "{}",
            e.message
        );
        // Fewer inputs than outputs: the second output has no steady state of its own.
        let mut one = cl.clone();
        one.m = 1;
        one.b = vec![1.0, 1.0];
        one.k = vec![0.0; 2];
        one.a = vec![-1.0, 0.0, 0.0, -1.0];
        let e = Feedforward::new(&one, 2, ErrorKind::Simulation).unwrap_err();
        assert!(
            e.message
                .contains("output 0 cannot be held at a constant value"),
            "{}",
            e.message
        );
    }

    #[test]
    fn outputs_on_integrators_are_rejected() {
        let mut cl = tracking_loop();
        cl.e = vec![0.0, 0.0, 1.0];
        let e = Feedforward::new(&cl, 2, ErrorKind::Simulation).unwrap_err();
        assert!(e.message.contains("integrator"), "{}", e.message);
    }
}
