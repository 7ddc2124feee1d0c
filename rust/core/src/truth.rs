//! The closed loop on a nonlinear truth model: a controller designed on a linearisation
//! ([`ClosedLoop`]: its `K`, integrator rows, saturation and lag) flown on the plant it was
//! linearised from ([`Dynamics`]), by the same fixed-step classic RK4 (four-stage form; a
//! nonlinear loop does not collapse) over the same grid, metrics and divergence handling as
//! [`crate::simulate::simulate`].
//!
//! The controller sees deviations from the trim: its first `states.len()` states are truth
//! states minus their trim values, the rest are its integrators, and it commands
//! `u = u_trim - K x_dev` (plus `F0 r + F1 r'` with feedforward, `F0` on the ramp part with
//! its ramp law, [`crate::feedforward`]). Saturation and lag act on that absolute command, as the actuators
//! do, and the integrator rows of `(A, B, G)` are driven by the deviations `x_dev` and
//! `u - u_trim`. Recordings hold the truth state (absolute) followed by the integrators;
//! applied and commanded inputs, and the input metrics, are absolute too.

use crate::antiwindup::Windup;
use crate::dynamics::Dynamics;
use crate::error::CoreError;
use crate::feedforward::RampPart;
use crate::metrics::MetricsAccumulator;
use crate::reference::GridReference;
use crate::sampled::SampledController;
use crate::simulate::{
    rk4_stages, same_bits, ClosedLoop, GridRun, Recording, RunOptions, RunSummary, Step,
};

/// A truth model and the operating point the controller was designed at.
#[derive(Clone, Copy)]
pub struct Truth<'a> {
    /// The nonlinear plant.
    pub plant: &'a dyn Dynamics,
    /// Trim state (the plant's `n_states` values).
    pub x_trim: &'a [f64],
    /// Trim input `tau0` (the plant's `n_inputs` values, the loop's `m`).
    pub u_trim: &'a [f64],
    /// For each plant state of the controller (the first `states.len()` of its `n`), the
    /// index of the truth state it is the deviation of.
    pub states: &'a [usize],
}

impl Truth<'_> {
    pub(crate) fn validate(&self, cl: &ClosedLoop) -> Result<(), CoreError> {
        let (nt, mt) = (self.plant.n_states(), self.plant.n_inputs());
        if self.x_trim.len() != nt || self.u_trim.len() != mt {
            return Err(CoreError::simulation(format!(
                "the trim needs {nt} states and {mt} inputs of the truth model"
            )));
        }
        if mt != cl.m {
            return Err(CoreError::simulation(format!(
                "the truth model has {mt} inputs but the controller commands {}",
                cl.m
            )));
        }
        if self
            .x_trim
            .iter()
            .chain(self.u_trim)
            .any(|v| !v.is_finite())
        {
            return Err(CoreError::non_finite(
                crate::ErrorKind::Simulation,
                "the trim",
            ));
        }
        if self.states.len() > cl.n {
            return Err(CoreError::simulation(format!(
                "{} controller plant states but the controller has {} states",
                self.states.len(),
                cl.n
            )));
        }
        if let Some(s) = cl
            .sampling
            .as_ref()
            .filter(|s| s.measured != self.states.len())
        {
            return Err(CoreError::simulation(format!(
                "the sampled controller measures {} states but {} map to the truth model",
                s.measured,
                self.states.len()
            )));
        }
        if let Some(aw) = cl
            .anti_windup
            .as_ref()
            .filter(|aw| aw.measured != self.states.len())
        {
            return Err(CoreError::simulation(format!(
                "the anti-windup splits {} plant states but {} map to the truth model",
                aw.measured,
                self.states.len()
            )));
        }
        if let Some(ff) = cl
            .feedforward
            .as_ref()
            .filter(|ff| ff.measured != self.states.len())
        {
            return Err(CoreError::simulation(format!(
                "the feedforward holds {} plant states but {} map to the truth model",
                ff.measured,
                self.states.len()
            )));
        }
        for (i, &s) in self.states.iter().enumerate() {
            if s >= nt || self.states[..i].contains(&s) {
                return Err(CoreError::simulation(format!(
                    "controller state {i} maps to truth state {s}: indices must be distinct \
                     and below {nt}"
                )));
            }
        }
        Ok(())
    }
}

/// Simulate the controller of `cl` on `truth` over the grid of `refs`. `opts.x0` is the
/// controller's initial state (deviations and integrators, `cl.n` values); truth states the
/// controller does not see start at their trim. `rec.x` holds `truth.plant.n_states()` plus
/// the integrator states per sample. The divergence limit applies to the controller's state
/// (an along-track position grows without bound in a healthy run); every state must stay
/// finite.
pub fn simulate_truth(
    cl: &ClosedLoop,
    truth: &Truth,
    refs: &GridReference,
    opts: &RunOptions,
    rec: Option<Recording>,
    metrics: &mut MetricsAccumulator,
) -> Result<RunSummary, CoreError> {
    truth.validate(cl)?;
    let recorded = truth.plant.n_states() + cl.n - truth.states.len();
    let job = GridRun::new(cl, refs, opts, rec, recorded, metrics)?;
    Ok(job.run(TruthStepper::new(cl, truth, refs.h, opts.x0)))
}

/// `K` row by row (`m x n`, from `cl`'s column-major `K`).
pub(crate) fn gain_rows(cl: &ClosedLoop) -> impl Iterator<Item = f64> + '_ {
    let (n, m) = (cl.n, cl.m);
    (0..m).flat_map(move |r| (0..n).map(move |j| cl.k[r + j * m]))
}

/// Each integrator row's `[A | B | G]` entries (rows `nb..n`, `n + m + p` each), row after
/// row.
pub(crate) fn integrator_rows(cl: &ClosedLoop, nb: usize) -> impl Iterator<Item = f64> + '_ {
    let (n, m) = (cl.n, cl.m);
    (nb..n).flat_map(move |i| {
        let a = (0..n).map(move |j| cl.a[i + j * n]);
        let b = (0..m).map(move |r| cl.b[i + r * n]);
        let g = (0..cl.p).map(move |c| cl.g[i + c * n]);
        a.chain(b).chain(g)
    })
}

/// The integrated vector is `[truth state; integrators; lag states]`.
pub(crate) struct TruthStepper<'a> {
    cl: &'a ClosedLoop,
    truth: &'a Truth<'a>,
    /// Number of truth and controller-plant states.
    nt: usize,
    nb: usize,
    z: Vec<f64>,
    z_next: Vec<f64>,
    stage: Vec<f64>,
    acc: Vec<f64>,
    /// The controller's state at the last evaluation.
    xc: Vec<f64>,
    u_cmd: Vec<f64>,
    u_sat: Vec<f64>,
    saturated: Vec<bool>,
    y: Vec<f64>,
    r: Vec<f64>,
    /// The reference rate `r'` of the current step (feedforward).
    rate: Vec<f64>,
    /// The reference the feedforward's `F0` acts on.
    ramp: RampPart,
    scratch: Vec<f64>,
    /// The sampled controller, whose command `u_cmd`, `u_sat` hold between samples.
    sampled: Option<SampledController>,
    /// Continuous anti-windup (a sampled controller applies its own).
    windup: Option<Windup>,
    /// `K` row by row, and each integrator row's `[A | B | G]` entries: the stage's products
    /// run over contiguous rows (the same products, summed in the same order).
    k_rows: Vec<f64>,
    integrator_rows: Vec<f64>,
    /// Whether `observe` left the command (`u_cmd`, `u_sat`, `saturated`), the controller's
    /// state `xc` and the feedforward's stage values at `z`, `r` and `rate`, untouched since:
    /// a step's first stage is at that state and reference and reuses them.
    fresh: bool,
}

impl<'a> TruthStepper<'a> {
    /// Start at the controller state `x0` (deviations and integrators); `truth` must be
    /// validated against `cl`, a sampled loop's period against the step `h`.
    pub(crate) fn new(cl: &'a ClosedLoop, truth: &'a Truth<'a>, h: f64, x0: &[f64]) -> Self {
        let (nt, nb, n, m) = (truth.plant.n_states(), truth.states.len(), cl.n, cl.m);
        let dim = nt + n - nb + if cl.lag.is_some() { m } else { 0 };
        let mut z = vec![0.0; dim];
        z[..nt].copy_from_slice(truth.x_trim);
        for (i, &s) in truth.states.iter().enumerate() {
            z[s] += x0[i];
        }
        z[nt..nt + cl.n - nb].copy_from_slice(&x0[nb..]);
        let mut s = TruthStepper {
            cl,
            truth,
            nt,
            nb,
            z_next: z.clone(),
            stage: z.clone(),
            acc: z.clone(),
            z,
            xc: vec![0.0; cl.n],
            u_cmd: vec![0.0; m],
            u_sat: vec![0.0; m],
            saturated: vec![false; m],
            y: vec![0.0; cl.p],
            r: vec![0.0; cl.p],
            rate: vec![0.0; cl.p],
            ramp: RampPart::of(cl),
            scratch: vec![0.0; cl.saturation.actuators()],
            sampled: cl
                .sampling
                .as_ref()
                .map(|smp| SampledController::new(cl, smp, h, x0, truth.u_trim)),
            windup: cl.sampling.is_none().then(|| Windup::of(cl)).flatten(),
            k_rows: gain_rows(cl).collect(),
            integrator_rows: integrator_rows(cl, nb).collect(),
            fresh: false,
        };
        if cl.lag.is_some() {
            // Lag states start at the applied input, as in the linear loop.
            s.stage.copy_from_slice(&s.z);
            s.command(0.0);
            let lag = s.lag_start();
            s.z[lag..].copy_from_slice(&s.u_sat);
        }
        s
    }

    /// The controller's state at `stage`.
    fn measure(&mut self) {
        let t = self.truth;
        for (x, &s) in self.xc.iter_mut().zip(t.states) {
            *x = self.stage[s] - t.x_trim[s];
        }
        let lag = self.lag_start();
        self.xc[self.nb..].copy_from_slice(&self.stage[self.nt..lag]);
    }

    /// The controller's state and its saturated command at `stage`, `tau` into the step, and
    /// the reference `r`.
    fn command(&mut self, tau: f64) {
        let (cl, t) = (self.cl, self.truth);
        self.measure();
        let n = cl.n;
        for (r, (u, &trim)) in self.u_cmd.iter_mut().zip(t.u_trim).enumerate() {
            let row = &self.k_rows[r * n..(r + 1) * n];
            *u = trim - row.iter().zip(&self.xc).map(|(k, x)| k * x).sum::<f64>();
        }
        if let Some(ff) = &cl.feedforward {
            self.ramp.add(ff, &self.r, tau, &self.rate, &mut self.u_cmd);
        }
        cl.saturation.apply(
            &self.u_cmd,
            &mut self.u_sat,
            &mut self.saturated,
            &mut self.scratch,
        );
    }

    /// Where the integrators end and the lag states (if any) begin.
    fn lag_start(&self) -> usize {
        self.nt + self.cl.n - self.nb
    }

    /// A sampled controller's sample at `stage` and the reference `r`, if it is due.
    fn sample(&mut self) {
        if let Some(c) = self.sampled.as_mut() {
            c.sample(
                self.cl,
                &self.xc,
                &mut self.ramp,
                &self.r,
                &self.rate,
                &mut self.u_cmd,
                &mut self.u_sat,
                &mut self.saturated,
                &mut self.scratch,
            );
        }
    }

    /// `acc = f(stage, r)` at `tau` into the step, with the command already at `stage` if
    /// `commanded`; a sampled controller's command is held and its integrators frozen.
    fn deriv(&mut self, tau: f64, commanded: bool) {
        let sampled = self.sampled.is_some();
        if !sampled && !commanded {
            self.command(tau);
        }
        let (cl, t, nt, nb, lag) = (self.cl, self.truth, self.nt, self.nb, self.lag_start());
        // The plant is driven by the lag states when there are, else by the saturated command.
        let u = match cl.lag {
            Some(_) => &self.stage[lag..],
            None => &self.u_sat[..],
        };
        t.plant.deriv(&self.stage[..nt], u, &mut self.acc[..nt]);
        let n = cl.n;
        if sampled {
            self.acc[nt..lag].fill(0.0);
        } else {
            let width = n + cl.m + cl.p;
            for (i, out) in self.acc[nt..lag].iter_mut().enumerate() {
                let row = &self.integrator_rows[i * width..(i + 1) * width];
                let (ra, rest) = row.split_at(n);
                let (rb, rg) = rest.split_at(cl.m);
                let mut v = 0.0;
                for (a, x) in ra.iter().zip(&self.xc) {
                    v += a * x;
                }
                for ((b, ui), trim) in rb.iter().zip(u).zip(t.u_trim) {
                    v += b * (ui - trim);
                }
                for (g, rc) in rg.iter().zip(&self.r) {
                    v += g * rc;
                }
                *out = v;
            }
        }
        if !sampled {
            self.ramp
                .correct_integrators(&cl.g, n, nb, &mut self.acc[nt..lag]);
        }
        if let Some(w) = &self.windup {
            w.add(&self.u_cmd, &self.u_sat, &mut self.acc[nt..lag]);
        }
        if let Some(tau) = &cl.lag {
            for j in 0..cl.m {
                self.acc[lag + j] = (self.u_sat[j] - self.stage[lag + j]) / tau[j];
            }
        }
    }
}

impl Step for TruthStepper<'_> {
    fn observe(&mut self, r: &[f64], rate: &[f64]) {
        self.r.copy_from_slice(r);
        self.rate.copy_from_slice(rate);
        self.ramp.begin(r);
        self.stage.copy_from_slice(&self.z);
        if self.sampled.is_some() {
            self.measure();
            self.sample();
        } else {
            self.command(0.0);
        }
        self.fresh = self.sampled.is_none();
        let (cl, n) = (self.cl, self.cl.n);
        for i in 0..cl.p {
            self.y[i] = (0..n).map(|j| cl.e[i + j * cl.p] * self.xc[j]).sum();
        }
    }

    fn read_state(&mut self) {
        self.fresh = false;
        self.stage.copy_from_slice(&self.z);
        self.measure();
    }

    fn state(&self) -> &[f64] {
        &self.xc
    }

    fn recorded(&self) -> &[f64] {
        &self.z[..self.lag_start()]
    }

    fn applied(&self) -> &[f64] {
        match self.cl.lag {
            Some(_) => &self.z[self.lag_start()..],
            None => &self.u_sat,
        }
    }

    fn commanded(&self) -> &[f64] {
        &self.u_cmd
    }

    fn saturated(&self) -> &[bool] {
        &self.saturated
    }

    fn outputs(&self) -> &[f64] {
        &self.y
    }

    fn inputs(&self) -> usize {
        self.cl.m
    }

    fn references(&self) -> usize {
        self.cl.p
    }

    fn step(&mut self, h: f64, refs: [&[f64]; 3], rate: &[f64], limit: f64) -> bool {
        let [r0, rh, r1] = refs;
        // The first stage is at `z` and `r0`: unless the references changed since `observe`,
        // its command is the one observed (computed again, it is the same to the bit).
        let observed = std::mem::take(&mut self.fresh)
            && same_bits(&self.r, r0)
            && same_bits(&self.rate, rate);
        self.rate.copy_from_slice(rate);
        self.ramp.begin(r0);
        if self.sampled.is_some() {
            self.r.copy_from_slice(r0);
            self.stage.copy_from_slice(&self.z);
            self.measure();
            self.sample();
        }
        self.z_next.fill(0.0);
        for (s, (c, b, rs)) in rk4_stages(r0, rh, r1).into_iter().enumerate() {
            if s > 0 {
                let ch = c * h;
                for ((st, z), a) in self.stage.iter_mut().zip(&self.z).zip(&self.acc) {
                    *st = z + ch * a;
                }
            } else {
                self.stage.copy_from_slice(&self.z);
            }
            self.r.copy_from_slice(rs);
            self.deriv(c * h, s == 0 && observed);
            for (zn, a) in self.z_next.iter_mut().zip(&self.acc) {
                *zn += b * a;
            }
        }
        for (zn, z) in self.z_next.iter_mut().zip(&self.z) {
            *zn = z + h / 6.0 * *zn;
        }
        std::mem::swap(&mut self.z, &mut self.z_next);
        self.ramp.end_step(h, rate);
        if let Some(c) = self.sampled.as_mut() {
            if let Some(xi) = c.tick(self.cl, r0, self.ramp.lag(), &self.u_cmd, &self.u_sat) {
                let start = self.nt;
                self.z[start..start + xi.len()].copy_from_slice(xi);
            }
        }
        let t = self.truth;
        let mut ok = self.z.iter().all(|v| v.is_finite());
        for &s in t.states {
            ok &= (self.z[s] - t.x_trim[s]).abs() <= limit;
        }
        for v in &self.z[self.nt..self.lag_start()] {
            ok &= v.abs() <= limit;
        }
        ok
    }

    fn plant_value(&self, i: usize) -> f64 {
        self.z[self.truth.states[i]]
    }

    fn along_track(&self) -> Option<f64> {
        self.truth.plant.along_track().map(|i| self.z[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::antiwindup::{AntiWindup, Law};
    use crate::feedforward::{Feedforward, FeedforwardKind};
    use crate::metrics::Metrics;
    use crate::reference::Signal;
    use crate::sampled::Sampling;
    use crate::simulate::{check_observed_reuse, simulate, Saturation};
    use crate::ErrorKind;

    /// A linear plant `x' = A (x - x_trim) + B (u - u_trim)` as a truth model: the truth loop
    /// around it is the linear loop shifted by the trim.
    struct Lti {
        n: usize,
        m: usize,
        a: Vec<f64>,
        b: Vec<f64>,
        x_trim: Vec<f64>,
        u_trim: Vec<f64>,
    }

    impl Dynamics for Lti {
        fn n_states(&self) -> usize {
            self.n
        }
        fn n_inputs(&self) -> usize {
            self.m
        }
        fn deriv(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
            for i in 0..self.n {
                dx[i] = (0..self.n)
                    .map(|j| self.a[i + j * self.n] * (x[j] - self.x_trim[j]))
                    .sum::<f64>()
                    + (0..self.m)
                        .map(|r| self.b[i + r * self.n] * (u[r] - self.u_trim[r]))
                        .sum::<f64>();
            }
        }
    }

    /// Double integrator with an integrator on x0 (states [x0, x1, xi]), poles -1, -2, -3.
    fn tracking_loop(saturation: Saturation, lag: Option<Vec<f64>>) -> ClosedLoop {
        ClosedLoop {
            n: 3,
            m: 1,
            p: 1,
            a: vec![0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            b: vec![0.0, 1.0, 0.0],
            g: vec![0.0, 0.0, 1.0],
            e: vec![1.0, 0.0, 0.0],
            k: vec![11.0, 6.0, -6.0],
            saturation,
            lag,
            sampling: None,
            anti_windup: None,
            feedforward: None,
        }
    }

    /// The plant of [`tracking_loop`] as a truth model, trimmed at `x = [3, -0.5, 7]` (its
    /// third state unused) and `u = 2`.
    fn trimmed_plant() -> Lti {
        Lti {
            n: 3,
            m: 1,
            a: vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            b: vec![0.0, 1.0, 0.0],
            x_trim: vec![3.0, -0.5, 7.0],
            u_trim: vec![2.0],
        }
    }

    /// `plant` seen by a controller of its first two states.
    fn truth_of(plant: &Lti) -> Truth<'_> {
        Truth {
            plant,
            x_trim: &plant.x_trim,
            u_trim: &plant.u_trim,
            states: &[0, 1],
        }
    }

    fn run(
        cl: &ClosedLoop,
        truth: Option<&Truth>,
        width: usize,
        x0: &[f64],
    ) -> (Vec<f64>, Vec<f64>, Metrics) {
        let step = Signal::new(vec![1.0], vec![0.0], vec![1.0], 0.0).unwrap();
        let n_steps = 1500;
        let (refs, _) = GridReference::sample(&[step], 0.01, n_steps);
        let rows = n_steps + 1;
        let (mut x, mut u, mut uc) = (
            vec![0.0; rows * width],
            vec![0.0; rows * cl.m],
            vec![0.0; rows * cl.m],
        );
        let rec = Recording {
            x: &mut x,
            u: &mut u,
            u_commanded: &mut uc,
        };
        let mut acc = MetricsAccumulator::default();
        let opts = RunOptions {
            x0,
            divergence_limit: 1e10,
        };
        let s = match truth {
            Some(t) => simulate_truth(cl, t, &refs, &opts, Some(rec), &mut acc),
            None => simulate(cl, &refs, &opts, Some(rec), &mut acc),
        }
        .unwrap();
        assert_eq!(s.samples, rows);
        let mut m = Metrics::default();
        acc.finish(&mut m);
        (x, u, m)
    }

    /// The truth loop around an LTI plant with a trim equals the linear loop plus the trim
    /// (`truth_saturation`: the truth loop's, on the absolute command; default the same).
    fn check_equals_linear(
        saturation: Saturation,
        lag: Option<Vec<f64>>,
        sampling: Option<Sampling>,
        anti_windup: Option<AntiWindup>,
        truth_saturation: Option<Saturation>,
    ) -> Metrics {
        let cl = ClosedLoop {
            sampling,
            anti_windup,
            ..tracking_loop(saturation, lag)
        };
        let tcl = ClosedLoop {
            saturation: truth_saturation.unwrap_or_else(|| cl.saturation.clone()),
            ..cl.clone()
        };
        // Truth states [x0, x1, unused]; the controller's plant states are x0, x1.
        let plant = trimmed_plant();
        let truth = truth_of(&plant);
        let (x_trim, u_trim) = (&plant.x_trim, &plant.u_trim);
        let x0 = [0.2, -0.1, 0.05];
        let (xl, ul, ml) = run(&cl, None, 3, &x0);
        let (xt, ut, mt) = run(&tcl, Some(&truth), 4, &x0);
        let mut diff = 0.0f64;
        for k in 0..xl.len() / 3 {
            diff = diff.max((xt[4 * k] - x_trim[0] - xl[3 * k]).abs());
            diff = diff.max((xt[4 * k + 1] - x_trim[1] - xl[3 * k + 1]).abs());
            diff = diff.max((xt[4 * k + 2] - x_trim[2]).abs());
            diff = diff.max((xt[4 * k + 3] - xl[3 * k + 2]).abs());
        }
        for (a, b) in ut.iter().zip(&ul) {
            diff = diff.max((a - u_trim[0] - b).abs());
        }
        assert!(diff < 1e-9, "{diff}");
        let (a, b) = (&ml.outputs[0], &mt.outputs[0]);
        assert!((a.overshoot - b.overshoot).abs() < 1e-6);
        assert!((a.settling_time - b.settling_time).abs() < 1e-9);
        ml
    }

    #[test]
    fn truth_loop_around_a_linear_plant_is_the_linear_loop_shifted_by_the_trim() {
        // Wide bounds put the linear loop on its four-stage path, as the truth loop is.
        let wide = || Saturation::boxed(vec![-1e9], vec![1e9]).unwrap();
        check_equals_linear(wide(), None, None, None, None);
        check_equals_linear(wide(), Some(vec![0.05]), None, None, None);
        // The sampled controller sees the same deviations and integrators on both.
        let sampled = |delay| {
            Some(Sampling {
                period: 0.05,
                delay,
                measured: 2,
            })
        };
        check_equals_linear(wide(), None, sampled(0), None, None);
        check_equals_linear(wide(), Some(vec![0.05]), sampled(2), None, None);
    }

    #[test]
    fn a_step_after_observe_is_the_step_without_it_to_the_bit() {
        // The first stage reuses the observed command; without `observe` (or with other
        // references since) it computes it. Clipped by the bounds, lagged, with anti-windup
        // and each feedforward law, so that every part of the command is in play.
        let plant = trimmed_plant();
        let truth = truth_of(&plant);
        let laws = [
            FeedforwardKind::Full,
            FeedforwardKind::Ramp,
            FeedforwardKind::Model { tau: 0.05 },
        ];
        for (lag, kind) in [None, Some(vec![0.05])]
            .into_iter()
            .flat_map(|lag| laws.map(|kind| (lag.clone(), kind)))
        {
            let what = format!("{kind:?}, lag {lag:?}");
            let ff = Feedforward::new(
                &tracking_loop(Saturation::None, None),
                2,
                ErrorKind::Simulation,
            );
            let cl = ClosedLoop {
                anti_windup: Some(AntiWindup {
                    law: Law::BackCalculation { gain: 4.0 },
                    measured: 2,
                }),
                feedforward: Some(ff.unwrap().with_kind(kind)),
                ..tracking_loop(Saturation::boxed(vec![-1.0], vec![2.6]).unwrap(), lag)
            };
            let x0 = [-0.5, 0.2, 0.05];
            let mut a = TruthStepper::new(&cl, &truth, 0.01, &x0);
            let mut b = TruthStepper::new(&cl, &truth, 0.01, &x0);
            assert!(check_observed_reuse(&mut a, &mut b, &what));
        }
    }

    #[test]
    fn anti_windup_acts_alike_on_the_truth_and_the_linear_loop() {
        // Bounds that clip the step's command, shifted by the trim input 2 on the truth loop.
        let clip = |shift: f64| Saturation::boxed(vec![-3.0 + shift], vec![0.4 + shift]).unwrap();
        let law = |law| Some(AntiWindup { law, measured: 2 });
        let back = law(Law::BackCalculation { gain: 4.0 });
        let sampled = Some(Sampling {
            period: 0.05,
            delay: 0,
            measured: 2,
        });
        for (lag, smp, aw) in [
            (None, None, back.clone()),
            (Some(vec![0.05]), None, back.clone()),
            (None, sampled.clone(), back.clone()),
            (Some(vec![0.05]), sampled.clone(), back),
            (None, sampled.clone(), law(Law::Conditioning)),
            (Some(vec![0.05]), sampled, law(Law::Conditioning)),
        ] {
            let with = check_equals_linear(
                clip(0.0),
                lag.clone(),
                smp.clone(),
                aw.clone(),
                Some(clip(2.0)),
            );
            let without = check_equals_linear(clip(0.0), lag, smp, None, Some(clip(2.0)));
            assert!(with.inputs[0].saturated_fraction > 0.0);
            // The wound-up loop overshoots more; the anti-windup reduces it.
            let (o1, o0) = (with.outputs[0].overshoot, without.outputs[0].overshoot);
            assert!(o1 < o0, "{aw:?}: {o1} vs {o0}");
        }
    }

    #[test]
    fn bad_truth_descriptions_are_errors() {
        let cl = tracking_loop(Saturation::None, None);
        let plant = Lti {
            n: 2,
            m: 1,
            a: vec![0.0; 4],
            b: vec![0.0; 2],
            x_trim: vec![0.0; 2],
            u_trim: vec![0.0],
        };
        let (refs, _) = GridReference::sample(&[Signal::constant(0.0)], 0.01, 10);
        let opts = RunOptions {
            x0: &[0.0; 3],
            divergence_limit: 1e10,
        };
        let mut acc = MetricsAccumulator::default();
        for (x_trim, u_trim, states) in [
            (vec![0.0; 3], vec![0.0], vec![0, 1]),
            (vec![0.0; 2], vec![0.0, 0.0], vec![0, 1]),
            (vec![f64::NAN, 0.0], vec![0.0], vec![0, 1]),
            (vec![0.0; 2], vec![0.0], vec![0, 0]),
            (vec![0.0; 2], vec![0.0], vec![0, 2]),
            (vec![0.0; 2], vec![0.0], vec![0, 1, 0, 1]),
        ] {
            let truth = Truth {
                plant: &plant,
                x_trim: &x_trim,
                u_trim: &u_trim,
                states: &states,
            };
            assert!(simulate_truth(&cl, &truth, &refs, &opts, None, &mut acc).is_err());
        }
    }
}
