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
//! Three laws ([`FeedforwardKind`]) share these gains. The full law commands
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
//! The model law ([`FeedforwardKind::Model`]) follows a reference model instead of the ramp
//! part: each reference's in-step rate `v` passes through a first-order lag,
//! `tau v_f' = v - v_f` (at rest at the start), and the model reference is
//! `r_m = r(0) + int_0^t v_f dt`. With `B_p N_u2 = N_x1` (the rate's steady state reached
//! through the inputs directly; MARES: heave velocity and pitch rate), the model's state
//! `x_m = N_x0 r_m + N_x1 v_f` is exactly a plant trajectory under
//! `u_m = N_u0 r_m + N_u1 v_f + N_u2 a`, `a = v_f'`, and the command
//! `u = -K m + F0 r_m + F1 v_f + N_u2 a` feeds back the deviation from it. The integrators
//! integrate `r - l - y` with the model's lag `l = r_s - r_m`: steps go to them as with the
//! ramp law, ramps as the model's. On the nominal plant the output is then the model's,
//! a ramp whose corners are rounded with time constant `tau`, which never overshoots; the
//! price is the lag `tau |v|` behind a ramp and a command pulse of about `N_u2 |dv| / tau`
//! when the rate jumps. `v` is constant inside a step, so `v_f`, `l` and `a` are evaluated
//! in closed form at every stage (`e^(-s / tau)`); a continuous loop then no longer
//! collapses to one product per step and flies the four-stage step (a sampled one still
//! collapses: its command, model included, is held between samples).
//!
//! Every stepper that evaluates a command (the four-stage linear step, the truth model, a
//! sampled controller at its samples) adds it through [`RampPart::add`]; the collapsed
//! continuous step folds the full and ramp laws into its reference columns, and the lanes,
//! which fly those two laws only, take [`RampPart::at`] and [`Feedforward::add`] directly.

use nalgebra::DMatrix;

use crate::error::{CoreError, ErrorKind};
use crate::simulate::ClosedLoop;

/// Which reference the feedforward's `F0` acts on.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum FeedforwardKind {
    /// `F0 r`: the reference itself, steps included.
    #[default]
    Full,
    /// `F0 r_s`: the reference's ramp part, `r(0)` plus the integral of its in-step rates.
    Ramp,
    /// `F0 r_m + F1 v_f + N_u2 a`: the reference model of the ramp part, its rate lagged
    /// with time constant `tau` (s, finite and `> 0`), the integrators on it.
    Model {
        /// The reference model's time constant, s.
        tau: f64,
    },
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
    /// `N_u2`, the least-squares solution of `B_p N_u2 = N_x1`: the model law's command per
    /// unit reference acceleration, `m x p`.
    pub nu2: Vec<f64>,
    /// The first tracked output whose `N_x1` column is not in the range of `B_p` (the model
    /// law is then not exact, and is refused), if any.
    pub rate_unreachable: Option<usize>,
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
        let b_p = DMatrix::from_fn(nb, m, |i, r| cl.b[i + r * n]);
        let b_scale = b_p.amax().max(f64::MIN_POSITIVE);
        let nu2 = b_p
            .clone()
            .pseudo_inverse(1e-12 * b_scale)
            .map_err(|_| err("feedforward: the input matrix has no SVD".into()))?
            * &nx1;
        let res = &b_p * &nu2 - &nx1;
        let rate_unreachable = (0..p).find(|&c| {
            res.column(c).amax() > 1e-8 * (nx1.column(c).amax() + b_scale * nu2.column(c).amax())
        });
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
            nu2: flat(nu2),
            rate_unreachable,
        })
    }

    /// The same gains under the law `kind`; checked where the loop is validated.
    pub fn with_kind(self, kind: FeedforwardKind) -> Self {
        Feedforward { kind, ..self }
    }

    /// Check the shapes against a loop of `n` states, `m` inputs and `p` references.
    pub fn validate(&self, n: usize, m: usize, p: usize) -> Result<(), CoreError> {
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
        if let FeedforwardKind::Model { tau } = self.kind {
            if !(tau > 0.0 && tau.is_finite()) {
                return Err(CoreError::simulation(format!(
                    "the reference model's time constant tau must be finite and > 0 (s), got \
                     {tau}"
                )));
            }
            if self.nu2.len() != m * p || self.nu2.iter().any(|v| !v.is_finite()) {
                return Err(CoreError::simulation(format!(
                    "the model law's acceleration gain N_u2 must be {m} x {p} and finite"
                )));
            }
            if let Some(c) = self.rate_unreachable {
                return Err(CoreError::simulation(format!(
                    "feedforward: the model law needs the steady state of tracked output {c} \
                     for a unit rate (its column of N_x1) to be reachable through the inputs \
                     (B_p N_u2 = N_x1), and it is not: the reference model's state would not \
                     be a plant trajectory; use the 'full' or 'ramp' law"
                )));
            }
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

    /// The model law's `u += N_u2 a`.
    #[inline]
    fn add_acceleration(&self, a: &[f64], u: &mut [f64]) {
        let m = u.len();
        for (c, &ac) in a.iter().enumerate() {
            for (j, uj) in u.iter_mut().enumerate() {
                *uj += self.nu2[j + c * m] * ac;
            }
        }
    }
}

/// The reference a loop's `F0` acts on over a run: the reference itself for the full law (no
/// state), its ramp part `r_s` for the ramp law, the model reference `r_m = r_s - l` for the
/// model law. `r_s` is linear inside a step, `r_s(t_k + s) = r_s(t_k) + s r'`, `r'` the
/// step's rate, so the collapsed form stays exact for the ramp law.
#[derive(Clone, Debug)]
pub(crate) struct RampPart {
    /// `r_s` at the current step's start (empty for the full law or without feedforward).
    start: Vec<f64>,
    /// The reference `F0` acts on inside the step, where a stage evaluates it.
    stage: Vec<f64>,
    started: bool,
    /// The model law's reference model.
    model: Option<Model>,
}

/// The model law's state per reference, `v_f` and the lag `l = r_s - r_m` at the step's
/// start, and its values at the last stage evaluated.
#[derive(Clone, Debug)]
struct Model {
    tau: f64,
    rate: Vec<f64>,
    lag: Vec<f64>,
    stage_rate: Vec<f64>,
    stage_acceleration: Vec<f64>,
    stage_lag: Vec<f64>,
}

impl Model {
    /// `v_f`, `a` and `l` at `s` into a step of constant rate `v`:
    /// `v_f = v + (v_f0 - v) e`, `a = (v - v_f0) e / tau`, `l = l0 + (v - v_f0) tau (1 - e)`
    /// with `e = exp(-s / tau)`.
    fn at(&mut self, s: f64, v: &[f64]) {
        let (e, rest) = decay(s, self.tau);
        for c in 0..v.len() {
            let d = v[c] - self.rate[c];
            self.stage_rate[c] = v[c] - d * e;
            self.stage_acceleration[c] = d * e / self.tau;
            self.stage_lag[c] = self.lag[c] + d * self.tau * rest;
        }
    }
}

/// `(e, 1 - e)` with `e = exp(-s / tau)`, the second by `exp_m1`: `1 - e` formed by
/// subtraction loses every digit once `s / tau` is below the rounding of 1 (a slow model
/// would then never lag).
#[inline]
fn decay(s: f64, tau: f64) -> (f64, f64) {
    let x = -s / tau;
    (x.exp(), -x.exp_m1())
}

impl RampPart {
    /// The ramp part (or reference model) of `cl`'s feedforward, if its law needs one.
    pub(crate) fn of(cl: &ClosedLoop) -> Self {
        let kind = cl.feedforward.as_ref().map(|ff| ff.kind);
        let p = match kind {
            Some(FeedforwardKind::Ramp | FeedforwardKind::Model { .. }) => cl.p,
            _ => 0,
        };
        let zeros = || vec![0.0; p];
        RampPart {
            start: zeros(),
            stage: zeros(),
            started: false,
            model: match kind {
                Some(FeedforwardKind::Model { tau }) => Some(Model {
                    tau,
                    rate: zeros(),
                    lag: zeros(),
                    stage_rate: zeros(),
                    stage_acceleration: zeros(),
                    stage_lag: zeros(),
                }),
                _ => None,
            },
        }
    }

    /// Whether `F0` acts on the ramp part (the ramp law; the model law's reference also
    /// starts from it).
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

    /// The reference `F0` acts on `s` into the step whose reference there is `r` and whose
    /// rate is `rate`.
    #[inline]
    pub(crate) fn at<'a>(&'a mut self, r: &'a [f64], s: f64, rate: &[f64]) -> &'a [f64] {
        if !self.is_ramp() {
            return r;
        }
        if let Some(model) = self.model.as_mut() {
            model.at(s, rate);
        }
        let lag = self.model.as_ref().map(|m| &m.stage_lag[..]);
        for (c, (st, &s0)) in self.stage.iter_mut().zip(&self.start).enumerate() {
            *st = s0 + s * rate[c];
            if let Some(l) = lag {
                *st -= l[c];
            }
        }
        &self.stage
    }

    /// `u += ` the feedforward's command `s` into the step (reference `r`, rate `rate`):
    /// `F0 r + F1 r'` with `F0` on the law's reference, the model law's `F1 v_f + N_u2 a`.
    #[inline]
    pub(crate) fn add(&mut self, ff: &Feedforward, r: &[f64], s: f64, rate: &[f64], u: &mut [f64]) {
        if self.model.is_none() {
            ff.add(self.at(r, s, rate), rate, u);
            return;
        }
        self.at(r, s, rate);
        let model = self.model.as_ref().expect("checked above");
        ff.add(&self.stage, &model.stage_rate, u);
        ff.add_acceleration(&model.stage_acceleration, u);
    }

    /// The model law's lag `l` behind the ramp part at the last stage evaluated (by
    /// [`Self::at`] or [`Self::add`]), which the integrators' reference `r - l` subtracts;
    /// empty for the other laws.
    #[inline]
    pub(crate) fn lag(&self) -> &[f64] {
        self.model.as_ref().map_or(&[], |m| &m.stage_lag)
    }

    /// Subtract `G_i l` (the model's lag, [`Self::lag`]) from the integrator rates
    /// `rates`, rows `measured..n` of the loop's `G` (`n x p`, column-major).
    #[inline]
    pub(crate) fn correct_integrators(
        &self,
        g: &[f64],
        n: usize,
        measured: usize,
        rates: &mut [f64],
    ) {
        let lag = self.lag();
        for (c, &l) in lag.iter().enumerate() {
            for (i, v) in rates.iter_mut().enumerate() {
                *v -= g[measured + i + c * n] * l;
            }
        }
    }

    /// Close a step of length `h` at rate `rate`.
    #[inline]
    pub(crate) fn end_step(&mut self, h: f64, rate: &[f64]) {
        for (s, &v) in self.start.iter_mut().zip(rate) {
            *s += h * v;
        }
        if let Some(model) = self.model.as_mut() {
            // As `Model::at(h)`, leaving the stage values (a sampled controller's update
            // still reads the lag of its sample).
            let (e, rest) = decay(h, model.tau);
            for c in 0..rate.len() {
                let d = rate[c] - model.rate[c];
                model.rate[c] = rate[c] - d * e;
                model.lag[c] += d * model.tau * rest;
            }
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
    fn the_model_law_needs_the_rate_reachable_through_the_inputs() {
        // The double integrator: the unit rate's steady state (x1 = 1) is the input's direct
        // effect, N_u2 = 1.
        let mut cl = tracking_loop();
        let ff = Feedforward::new(&cl, 2, ErrorKind::Simulation).unwrap();
        assert_eq!(ff.rate_unreachable, None);
        assert!((ff.nu2[0] - 1.0).abs() < 1e-12, "{:?}", ff.nu2);
        let model = |tau| ff.clone().with_kind(FeedforwardKind::Model { tau });
        assert!(model(0.1).validate(3, 1, 1).is_ok());
        for tau in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = model(tau).validate(3, 1, 1).unwrap_err();
            assert!(
                e.message.contains("tau must be finite and > 0"),
                "{}",
                e.message
            );
        }
        // x0' = -x0 + u, x1' = x0 - x1 (xi' = -x0): on a unit ramp of x0, x1 lags it by 1,
        // N_x1 = [0, -1], and the force reaches x0 only.
        cl.b = vec![1.0, 0.0, 0.0];
        cl.a = vec![-1.0, 1.0, -1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0];
        let ff = Feedforward::new(&cl, 2, ErrorKind::Simulation).unwrap();
        assert_eq!(ff.rate_unreachable, Some(0));
        assert!(
            ff.clone().validate(3, 1, 1).is_ok(),
            "the other laws do not need it"
        );
        let e = ff
            .with_kind(FeedforwardKind::Model { tau: 0.1 })
            .validate(3, 1, 1)
            .unwrap_err();
        assert!(e.message.contains("tracked output 0"), "{}", e.message);
    }

    #[test]
    fn the_reference_model_is_advanced_in_closed_form() {
        // A rate jump to v = 2 from rest: at every stage the command is
        // F0 r_m + F1 v_f + N_u2 a of the closed form (e = exp(-t / tau), v_f = v (1 - e),
        // a = v e / tau, l = v tau (1 - e), r_m = r0 + v t - l), and a closed step continues
        // from the values a stage at its end sees.
        let mut cl = tracking_loop();
        let tau = 0.25;
        cl.feedforward = Some(
            Feedforward::new(&cl, 2, ErrorKind::Simulation)
                .unwrap()
                .with_kind(FeedforwardKind::Model { tau }),
        );
        let ff = cl.feedforward.clone().unwrap();
        let mut part = RampPart::of(&cl);
        let (h, v, r0) = (0.1, [2.0], [0.5]);
        part.begin(&r0);
        let mut t = 0.0;
        for _ in 0..7 {
            for s in [0.0, 0.5 * h, h] {
                let mut u = [0.0];
                part.add(&ff, &r0, s, &v, &mut u);
                let e = (-(t + s) / tau).exp();
                let (v_f, a) = (v[0] * (1.0 - e), v[0] * e / tau);
                let lag = v[0] * tau * (1.0 - e);
                let r_m = r0[0] + v[0] * (t + s) - lag;
                let want = ff.f0[0] * r_m + ff.f1[0] * v_f + ff.nu2[0] * a;
                assert!((u[0] - want).abs() < 1e-12, "{} != {want}", u[0]);
                assert!((part.lag()[0] - lag).abs() < 1e-12);
            }
            part.end_step(h, &v);
            t += h;
        }
        // The lag settles at tau v, the model's rate at v.
        assert!((part.lag()[0] - v[0] * tau * (1.0 - (-t / tau).exp())).abs() < 1e-12);
        // A model far slower than the run lags by all of the ramp (1 - e by subtraction
        // would be 0 here, and the lag with it).
        cl.feedforward = Some(ff.with_kind(FeedforwardKind::Model { tau: 1e17 }));
        let mut slow = RampPart::of(&cl);
        slow.begin(&r0);
        slow.end_step(h, &v);
        let mut u = [0.0];
        slow.add(cl.feedforward.as_ref().unwrap(), &r0, 0.0, &v, &mut u);
        assert!(
            (slow.lag()[0] - v[0] * h).abs() < 1e-15,
            "{}",
            slow.lag()[0]
        );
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
