//! Truth loops in lanes: [`LANES`] controllers flown together, each on its own nonlinear
//! truth model ([`Truth`]), each bit for bit as [`simulate_truth`] flies it alone.
//!
//! A truth loop's step is [`crate::truth`]'s four-stage RK4 step. Everything but the plant's
//! derivative is lane-wise, in the scalar stepper's order: the deviations from each lane's
//! trim, the commands `u_trim - K x_dev` (folded from `-0.0`, as the standard library's
//! `Sum` of `f64`), the feedforward as `Feedforward::add`, the limits as
//! [`Saturation::apply`], back-calculation as [`crate::antiwindup::Windup`] and the
//! integrator rows of `[A | B | G]` from `0.0`. A sampled controller's command is its
//! sample's, held over the period by the lanes' sampled controller (module `sampled`),
//! its integrators frozen inside the steps and updated at the period's end, as
//! `TruthStepper` holds and updates them. The plant's derivative is lane-wise when
//! every lane flies a vehicle of one kind ([`Dynamics::vehicle`]: the same generic code as
//! the scalar derivative, [`crate::real`]); any other truth model's is its own
//! [`Dynamics::deriv`], called lane by lane on that lane's values, the very function the
//! scalar run calls. Either way a lane gives the scalar run's bits.
//!
//! [`Saturation::apply`]: crate::simulate::Saturation
//! [`simulate_truth`]: crate::truth::simulate_truth

use super::sampled::{SampleFeedforward, SampledLanes};
use super::saturated::{back_calculate, Limits};
use super::vector::{Mask, V};
use super::{add_feedforward, stop_diverged, together, Backend, LaneMetrics, Shape, LANES};
use crate::antiwindup::Windup;
use crate::dynamics::Dynamics;
use crate::error::CoreError;
use crate::feedforward::RampPart;
use crate::metrics::MetricsAccumulator;
use crate::reference::GridReference;
use crate::simulate::{check_run, rk4_stages, ClosedLoop, RunOptions, RunSummary};
use crate::truth::{gain_rows, integrator_rows, simulate_truth, Truth};
use crate::vehicle::Body;

/// What every loop of a group shares: the controller's shape, the truth model's state
/// count and which truth states the controller sees.
#[derive(Clone, Debug, Default, PartialEq)]
struct TruthShape {
    shape: Shape,
    nt: usize,
    states: Vec<usize>,
}

impl TruthShape {
    fn of(cl: &ClosedLoop, truth: &Truth) -> TruthShape {
        TruthShape {
            shape: Shape::of(cl),
            nt: truth.plant.n_states(),
            states: truth.states.to_vec(),
        }
    }
}

/// A group's loops, structure of arrays, and the step's working values. The integrated
/// vector is `[truth state; integrators]`, as the scalar stepper's without a lag.
#[derive(Clone, Debug, Default)]
struct Group {
    shape: TruthShape,
    /// `K`, `m x n` row-major.
    k: Vec<V>,
    /// Each integrator row's `[A | B | G]` entries, row after row.
    rows: Vec<V>,
    x_trim: Vec<V>,
    u_trim: Vec<V>,
    /// `F0`, `F1`, `m x p` column-major (with feedforward).
    f0: Vec<V>,
    f1: Vec<V>,
    limits: Option<Limits>,
    /// Back-calculation's map, `ni x m` column-major.
    windup: Option<Vec<V>>,
    z: Vec<V>,
    z_next: Vec<V>,
    stage: Vec<V>,
    acc: Vec<V>,
    /// The controller's state at the last command: deviations, then integrators.
    xc: Vec<V>,
    cmd: Vec<V>,
    applied: Vec<V>,
    flags: Vec<Mask>,
    /// The allocation's actuator forces.
    forces: Vec<V>,
    y: Vec<V>,
    /// When every lane's truth model is a vehicle of one kind, their coefficients: the
    /// derivative is then lane-wise too.
    bodies: Option<Body<V>>,
    /// A sampled group's controller, whose held command is `applied` (its limits are the
    /// controller's; `limits` and `windup` are then unused).
    sampled: Option<SampledLanes>,
    /// One lane's truth state, inputs and derivative, for its plant (any other model).
    x_lane: Vec<f64>,
    u_lane: Vec<f64>,
    dx_lane: Vec<f64>,
}

impl Group {
    /// Size the buffers for loops of `shape` (of `cl`, on a grid of steps `h`).
    fn reset(&mut self, shape: TruthShape, cl: &ClosedLoop, h: f64) {
        let (n, m, p, nt) = (cl.n, cl.m, cl.p, shape.nt);
        let ni = n - shape.states.len();
        let zero = V::splat(0.0);
        let ff = if cl.feedforward.is_some() { m * p } else { 0 };
        for (v, len) in [
            (&mut self.k, m * n),
            (&mut self.rows, ni * (n + m + p)),
            (&mut self.x_trim, nt),
            (&mut self.u_trim, m),
            (&mut self.f0, ff),
            (&mut self.f1, ff),
            (&mut self.z, nt + ni),
            (&mut self.z_next, nt + ni),
            (&mut self.stage, nt + ni),
            (&mut self.acc, nt + ni),
            (&mut self.xc, n),
            (&mut self.cmd, m),
            (&mut self.applied, m),
            (&mut self.y, p),
        ] {
            v.clear();
            v.resize(len, zero);
        }
        self.flags.clear();
        self.flags.resize(m, Mask::splat(false));
        self.sampled = shape.shape.sampling.as_ref().map(|(s, _)| {
            // Checked by the run's setup (`check_run`).
            let steps = s
                .steps_per_period(h, crate::ErrorKind::Simulation)
                .unwrap_or(1);
            SampledLanes::new(cl, s.clone(), shape.shape.saturation, steps)
        });
        self.limits = (shape.shape.saturation)
            .filter(|_| self.sampled.is_none())
            .map(|kind| Limits::new(kind, m));
        self.forces.clear();
        self.forces
            .resize(self.limits.as_ref().map_or(0, Limits::actuators), zero);
        self.windup = shape.shape.windup.map(|_| vec![zero; ni * m]);
        self.x_lane.resize(nt, 0.0);
        self.u_lane.resize(m, 0.0);
        self.dx_lane.resize(nt, 0.0);
        self.shape = shape;
    }

    /// Put `cl` on `truth` (of the group's shape, validated) in lane `l`.
    fn load(&mut self, l: usize, cl: &ClosedLoop, truth: &Truth) {
        let put = |to: &mut [V], from: &mut dyn Iterator<Item = f64>| {
            to.iter_mut().zip(from).for_each(|(t, v)| t.0[l] = v);
        };
        put(&mut self.k, &mut gain_rows(cl));
        put(&mut self.rows, &mut integrator_rows(cl, truth.states.len()));
        put(&mut self.x_trim, &mut truth.x_trim.iter().copied());
        put(&mut self.u_trim, &mut truth.u_trim.iter().copied());
        if let Some(ff) = &cl.feedforward {
            put(&mut self.f0, &mut ff.f0.iter().copied());
            put(&mut self.f1, &mut ff.f1.iter().copied());
        }
        if let Some(limits) = &mut self.limits {
            limits.load(l, &cl.saturation);
        }
        if let (Some(map), Some(w)) = (&mut self.windup, Windup::of(cl)) {
            put(map, &mut w.map().iter().copied());
        }
        if let Some(smp) = &mut self.sampled {
            smp.load(l, cl);
            smp.set_trim(l, truth.u_trim);
        }
    }

    /// Copy lane `from` into lane `to` (padding a short group).
    fn copy_lane(&mut self, from: usize, to: usize) {
        for v in [
            &mut self.k,
            &mut self.rows,
            &mut self.x_trim,
            &mut self.u_trim,
            &mut self.f0,
            &mut self.f1,
        ]
        .into_iter()
        .chain(self.windup.as_mut())
        {
            for x in v.iter_mut() {
                x.0[to] = x.0[from];
            }
        }
        if let Some(limits) = &mut self.limits {
            limits.copy_lane(from, to);
        }
        if let Some(smp) = &mut self.sampled {
            smp.copy_lane(from, to);
        }
    }

    /// Every lane's start: the trim, moved by the controller's initial state `x0`.
    fn start(&mut self, x0: &[f64]) {
        let (nt, nb) = (self.shape.nt, self.shape.states.len());
        self.z[..nt].copy_from_slice(&self.x_trim);
        for (i, &s) in self.shape.states.iter().enumerate() {
            self.z[s] = self.z[s] + V::splat(x0[i]);
        }
        for (z, &v) in self.z[nt..].iter_mut().zip(&x0[nb..]) {
            *z = V::splat(v);
        }
        if let Some(smp) = &mut self.sampled {
            smp.start(x0);
        }
    }

    /// The controller's state at `stage`.
    #[inline(always)]
    fn measure(&mut self) {
        let (nt, nb) = (self.shape.nt, self.shape.states.len());
        for (i, &s) in self.shape.states.iter().enumerate() {
            self.xc[i] = self.stage[s] - self.x_trim[s];
        }
        self.xc[nb..].copy_from_slice(&self.stage[nt..]);
    }

    /// The controller's state and its limited command at `stage` (a continuous
    /// controller's), with `ff`: the reference the feedforward acts on at the stage and the
    /// step's rate.
    #[inline(always)]
    fn command(&mut self, ff: Option<(&[f64], &[f64])>) {
        self.measure();
        let n = self.xc.len();
        for (r, u) in self.cmd.iter_mut().enumerate() {
            let row = &self.k[r * n..(r + 1) * n];
            let mut sum = V::splat(-0.0);
            for (&k, &x) in row.iter().zip(&self.xc) {
                sum = sum + k * x;
            }
            *u = self.u_trim[r] - sum;
        }
        if let Some((r, rate)) = ff {
            add_feedforward(&self.f0, &self.f1, r, rate, &mut self.cmd);
        }
        match &self.limits {
            Some(limits) => limits.apply(
                &self.cmd,
                &mut self.forces,
                &mut self.applied,
                &mut self.flags,
            ),
            None => self.applied.copy_from_slice(&self.cmd),
        }
    }

    /// `acc = f(stage)` under the command at `stage` (a sampled controller's: the held
    /// one, its integrators frozen) and the reference `r` there.
    #[inline(always)]
    fn deriv(&mut self, plants: &[&dyn Dynamics; LANES], r: &[f64]) {
        let nt = self.shape.nt;
        let (n, m) = (self.xc.len(), self.cmd.len());
        match &self.bodies {
            Some(body) => body.deriv(&self.stage[..nt], &self.applied, &mut self.acc[..nt]),
            // Padding lanes and lanes stopped at their divergence too (a model's `deriv` takes
            // any values, `Dynamics`).
            None => {
                for (l, plant) in plants.iter().enumerate() {
                    for (x, s) in self.x_lane.iter_mut().zip(&self.stage[..nt]) {
                        *x = s.0[l];
                    }
                    for (u, a) in self.u_lane.iter_mut().zip(&self.applied) {
                        *u = a.0[l];
                    }
                    plant.deriv(&self.x_lane, &self.u_lane, &mut self.dx_lane);
                    for (a, &d) in self.acc[..nt].iter_mut().zip(&self.dx_lane) {
                        a.0[l] = d;
                    }
                }
            }
        }
        let rates = &mut self.acc[nt..];
        if self.sampled.is_some() {
            rates.fill(V::splat(0.0));
            return;
        }
        let width = n + m + r.len();
        for (out, row) in rates.iter_mut().zip(self.rows.chunks_exact(width)) {
            let (ra, rest) = row.split_at(n);
            let (rb, rg) = rest.split_at(m);
            let mut v = V::splat(0.0);
            for (&a, &x) in ra.iter().zip(&self.xc) {
                v = v + a * x;
            }
            for ((&b, &u), &trim) in rb.iter().zip(&self.applied).zip(&self.u_trim) {
                v = v + b * (u - trim);
            }
            for (&g, &rc) in rg.iter().zip(r) {
                v = v + g * rc;
            }
            *out = v;
        }
        if let Some(map) = &self.windup {
            back_calculate(map, &self.cmd, &self.applied, rates);
        }
    }

    /// One RK4 step of `h` with references `refs` at the step's start, middle and end and,
    /// with `ramp`, the feedforward at the step's rate `rate`; the first stage's command is
    /// the one the observation just gave at `z` and `refs[0]` (a sampled controller's is
    /// held over the step).
    #[inline(always)]
    fn step(
        &mut self,
        plants: &[&dyn Dynamics; LANES],
        h: f64,
        refs: [&[f64]; 3],
        rate: &[f64],
        mut ramp: Option<&mut RampPart>,
    ) {
        for a in self.z_next.iter_mut() {
            *a = V::splat(0.0);
        }
        for (s, (c, b, rs)) in rk4_stages(refs[0], refs[1], refs[2])
            .into_iter()
            .enumerate()
        {
            let ch = c * h;
            if s > 0 {
                for ((st, &z), &a) in self.stage.iter_mut().zip(&self.z).zip(&self.acc) {
                    *st = z + a * ch;
                }
            }
            if s > 0 && self.sampled.is_none() {
                match ramp.as_deref_mut() {
                    Some(ramp) => self.command(Some((ramp.at(rs, ch, rate), rate))),
                    None => self.command(None),
                }
            }
            self.deriv(plants, rs);
            for (zn, &a) in self.z_next.iter_mut().zip(&self.acc) {
                *zn = *zn + a * b;
            }
        }
        let h6 = h / 6.0;
        for (z, &zn) in self.z.iter_mut().zip(&self.z_next) {
            *z = *z + zn * h6;
        }
    }

    /// The lanes whose state is finite and whose controller state is within `limit`.
    #[inline(always)]
    fn within(&self, limit: f64) -> Mask {
        let nt = self.shape.nt;
        let mut ok = Mask::splat(true);
        for z in &self.z {
            ok = ok.and(z.within(f64::MAX));
        }
        for &s in &self.shape.states {
            ok = ok.and((self.z[s] - self.x_trim[s]).within(limit));
        }
        for z in &self.z[nt..] {
            ok = ok.and(z.within(limit));
        }
        ok
    }
}

/// What a group's run flies on and where its metrics go.
struct Flight<'a> {
    plants: &'a [&'a dyn Dynamics; LANES],
    refs: &'a GridReference,
    x0: &'a [f64],
    limit: f64,
    e: &'a [f64],
    ramp: &'a mut RampPart,
    lm: &'a mut LaneMetrics,
    accs: &'a mut [MetricsAccumulator],
}

/// Fly the group's lanes; each lane's metrics go to `accs[lane]` (started from `accs[0]`).
#[inline(always)]
fn fly(g: &mut Group, flight: Flight) -> [RunSummary; LANES] {
    let Flight {
        plants,
        refs,
        x0,
        limit,
        e,
        ramp,
        lm,
        accs,
    } = flight;
    let p = refs.p;
    let ff = g.shape.shape.feedforward.is_some();
    let steps = refs.n_steps;
    let mut ends = [RunSummary {
        samples: steps + 1,
        diverged: false,
    }; LANES];
    let mut alive = Mask::splat(true);
    g.start(x0);
    for k in 0..=steps {
        let (r_k, rate) = (&refs.start[k * p..(k + 1) * p], refs.rate_at(k));
        // Observe: the command at `z` (a sampled controller's at its sample, else held) and
        // `y = E x_dev`.
        g.stage.copy_from_slice(&g.z);
        ramp.begin(r_k);
        if g.sampled.is_some() {
            g.measure();
        }
        match g.sampled.as_mut() {
            Some(smp) => {
                if smp.due() {
                    let gains = ff.then(|| SampleFeedforward {
                        f0: &g.f0,
                        f1: &g.f1,
                        r: ramp.at(r_k, 0.0, rate),
                        rate,
                    });
                    smp.sample(&g.k, &g.xc, gains);
                    g.applied.copy_from_slice(&smp.applied);
                    g.flags.copy_from_slice(&smp.flags);
                }
            }
            None if ff => g.command(Some((ramp.at(r_k, 0.0, rate), rate))),
            None => g.command(None),
        }
        for (i, y) in g.y.iter_mut().enumerate() {
            let mut sum = V::splat(-0.0);
            for (j, &x) in g.xc.iter().enumerate() {
                sum = sum + x * e[i + j * p];
            }
            *y = sum;
        }
        let flags = (g.limits.is_some() || g.sampled.is_some()).then_some(&g.flags[..]);
        lm.push(k, &g.y, r_k, &g.applied, flags);
        if k == steps {
            break;
        }
        let at = [
            r_k,
            &refs.mid[k * p..(k + 1) * p],
            &refs.end[k * p..(k + 1) * p],
        ];
        g.step(plants, refs.h, at, rate, ff.then_some(&mut *ramp));
        ramp.end_step(refs.h, rate);
        if let Some(smp) = g.sampled.as_mut() {
            smp.tick(r_k, &mut g.z[g.shape.nt..]);
        }
        let within = g.within(limit);
        if !stop_diverged(k, within, &mut alive, &mut ends, lm, accs) {
            break;
        }
    }
    for (l, acc) in accs.iter_mut().enumerate().filter(|(l, _)| alive.get(*l)) {
        lm.hand_back(l, steps + 1, acc);
    }
    ends
}

on_backend!(
    /// [`fly`] on `backend`.
    fn fly_on[](g: &mut Group, flight: Flight) -> [RunSummary; LANES] = fly
);

/// Reusable buffers of lane-batched truth runs.
#[derive(Clone, Debug, Default)]
pub struct TruthLanes {
    group: Group,
    metrics: LaneMetrics,
    members: Vec<usize>,
}

impl TruthLanes {
    /// Buffers for the first group.
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether `cl` can fly on a truth model in lanes: it has states, no actuator lag and no
    /// reference model ([`ClosedLoop::follows_a_model`]); continuous or sampled, with or
    /// without limits, anti-windup and the full or ramp feedforward.
    pub fn accepts(cl: &ClosedLoop) -> bool {
        cl.n > 0 && cl.lag.is_none() && !cl.follows_a_model()
    }

    /// Simulate each loop `loops[i]` on its truth model as [`simulate_truth`] does without a
    /// recording: its metrics go to `metrics[i]` and its outcome to `results[i]`. Accepted
    /// loops ([`TruthLanes::accepts`]) of the first accepted one's shape fly together,
    /// [`LANES`] at a time; any other flies alone. Either way each loop's outcome and metrics
    /// are [`simulate_truth`]'s, bit for bit, on the [`Backend::detected`] backend.
    pub fn simulate(
        &mut self,
        loops: &[(&ClosedLoop, Truth)],
        refs: &GridReference,
        opts: &RunOptions,
        metrics: &mut [MetricsAccumulator],
        results: &mut Vec<Result<RunSummary, CoreError>>,
    ) {
        self.simulate_on(Backend::detected(), loops, refs, opts, metrics, results)
    }

    /// [`TruthLanes::simulate`] on `backend`, one of [`Backend::available`] (any other runs
    /// the baseline).
    pub fn simulate_on(
        &mut self,
        backend: Backend,
        loops: &[(&ClosedLoop, Truth)],
        refs: &GridReference,
        opts: &RunOptions,
        metrics: &mut [MetricsAccumulator],
        results: &mut Vec<Result<RunSummary, CoreError>>,
    ) {
        assert_eq!(loops.len(), metrics.len(), "one accumulator per loop");
        results.clear();
        results.extend(
            loops
                .iter()
                .zip(metrics.iter_mut())
                .map(|((cl, truth), acc)| {
                    truth.validate(cl)?;
                    check_run(cl, refs, opts)?;
                    acc.reset(&refs.shapes, cl.m, refs.h);
                    Ok(RunSummary {
                        samples: 0,
                        diverged: false,
                    })
                }),
        );
        let shape = |i: usize| TruthShape::of(loops[i].0, &loops[i].1);
        let together = together(
            loops.len(),
            |i| results[i].is_ok() && Self::accepts(loops[i].0),
            |lead| {
                let first = shape(lead);
                move |j| shape(j) == first
            },
        );
        for (i, ((cl, truth), acc)) in loops.iter().zip(metrics.iter_mut()).enumerate() {
            if results[i].is_ok() && !together.contains(&i) {
                results[i] = simulate_truth(cl, truth, refs, opts, None, acc);
            }
        }
        for chunk in together.chunks(LANES) {
            self.members.clear();
            self.members.extend_from_slice(chunk);
            self.fly_group(backend, loops, refs, opts, metrics, results);
        }
    }

    /// Fly the loops `self.members` (at most [`LANES`], accepted, of one shape, checked).
    fn fly_group(
        &mut self,
        backend: Backend,
        loops: &[(&ClosedLoop, Truth)],
        refs: &GridReference,
        opts: &RunOptions,
        metrics: &mut [MetricsAccumulator],
        results: &mut [Result<RunSummary, CoreError>],
    ) {
        let members = &self.members;
        let (first, first_truth) = &loops[members[0]];
        self.group
            .reset(TruthShape::of(first, first_truth), first, refs.h);
        let mut plants = [first_truth.plant; LANES];
        let mut bodies = first_truth.plant.vehicle().map(|v| Body::like(v.body()));
        for (lane, &i) in members.iter().enumerate() {
            let (cl, truth) = &loops[i];
            self.group.load(lane, cl, truth);
            plants[lane] = truth.plant;
            if let Some(b) = &mut bodies {
                if !truth
                    .plant
                    .vehicle()
                    .is_some_and(|v| b.set_lane(lane, v.body()))
                {
                    bodies = None;
                }
            }
        }
        self.group.bodies = bodies;
        for lane in members.len()..LANES {
            self.group.copy_lane(0, lane);
        }
        let mut accs: Vec<MetricsAccumulator> = members
            .iter()
            .map(|&i| std::mem::take(&mut metrics[i]))
            .collect();
        self.metrics.start(&mut accs[0], first.m, refs.h);
        let mut ramp = RampPart::of(first);
        let g = &mut self.group;
        let flight = Flight {
            plants: &plants,
            refs,
            x0: opts.x0,
            limit: opts.divergence_limit,
            e: &first.e,
            ramp: &mut ramp,
            lm: &mut self.metrics,
            accs: &mut accs,
        };
        let ends = fly_on(backend, g, flight);
        for ((&i, acc), end) in members.iter().zip(accs).zip(ends) {
            metrics[i] = acc;
            results[i] = Ok(end);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{bits, slope};
    use super::*;
    use crate::antiwindup::{AntiWindup, Law};
    use crate::feedforward::{Feedforward, FeedforwardKind};
    use crate::mares::{paper_closed_loop, tracking_plant};
    use crate::simulate::Saturation;
    use crate::vehicle::{Model, Trim, Vehicle};
    use crate::{Complex, Designer, Free, Method, Problem};

    /// `model`'s vehicle with every parameter but its weight and buoyancy scaled by a
    /// sample-dependent factor within 4 % and a current of its own, trimmed at its nominal
    /// speed.
    fn vehicle(model: Model, i: usize) -> (Vehicle, Trim) {
        let f = |k: usize| 1.0 + 0.04 * (((i * 7 + k * 3) % 11) as f64 - 5.0) / 5.0;
        let names = model.parameter_names();
        let params: Vec<f64> = model
            .nominal()
            .iter()
            .enumerate()
            .map(|(k, v)| match names[k] {
                "W" | "B" => *v,
                "V_cx" => 0.05 * (i % 3) as f64,
                "V_cz" => 0.01 * (i % 2) as f64,
                _ => v * f(k),
            })
            .collect();
        let v = Vehicle::new(model, &params).unwrap();
        let trim = v.trim(model.nominal_speed()).unwrap();
        (v, trim)
    }

    /// A pitch-depth tracking loop for the REMUS 100 (thrust and stern plane): its
    /// linearisation with the paper's two integrators, under a pole-placement gain.
    fn remus_loop() -> ClosedLoop {
        let (v, trim) = vehicle(Model::Remus100, 0);
        let (a5, b5) = v.linearize(&trim);
        let (n, m) = (7, 2);
        let (a, b, g, e) = tracking_plant(&a5, &b5, m);
        let eigenvalues: Vec<Complex> = [-0.3, -0.4, -0.5, -0.6, -0.7, -0.8, -0.9]
            .map(|r| Complex::new(r, 0.0))
            .to_vec();
        let design = Designer::new()
            .design(&Problem {
                n,
                m,
                a: &a,
                b: &b,
                eigenvalues: &eigenvalues,
                desired: None,
                weights: None,
                method: Method::Cls,
                free: Free::MinNorm,
                state_names: &[],
            })
            .unwrap();
        ClosedLoop {
            n,
            m,
            p: 2,
            a,
            b,
            g,
            e,
            k: design.k,
            saturation: v.saturation(),
            lag: None,
            sampling: None,
            anti_windup: None,
            feedforward: None,
        }
    }

    const STATES: [usize; 5] = [0, 1, 2, 3, 4];

    /// A vehicle that does not say it is one ([`Dynamics::vehicle`]): the lanes evaluate it
    /// lane by lane, as any other truth model.
    struct Opaque(Vehicle);

    impl Dynamics for Opaque {
        fn n_states(&self) -> usize {
            self.0.n_states()
        }
        fn n_inputs(&self) -> usize {
            self.0.n_inputs()
        }
        fn deriv(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
            self.0.deriv(x, u, dx)
        }
    }

    /// Loops with their vehicles and trims; `truths` borrows them. The vehicles in `opaque`
    /// fly as [`Opaque`] models.
    struct Fleet {
        loops: Vec<ClosedLoop>,
        vehicles: Vec<(Vehicle, Trim)>,
        opaque: Vec<Option<Opaque>>,
        /// The controller's initial state (deviations and integrators) of every run.
        x0: Vec<f64>,
    }

    impl Fleet {
        /// `count` vehicles of `model`, each flying `cl` as `tune` changes it for sample `i`.
        fn new(
            model: Model,
            count: usize,
            cl: &ClosedLoop,
            tune: impl Fn(usize, &mut ClosedLoop),
        ) -> Fleet {
            let vehicles: Vec<_> = (0..count).map(|i| vehicle(model, i)).collect();
            let loops = (0..count)
                .map(|i| {
                    let mut cl = cl.clone();
                    cl.saturation = vehicles[i].0.saturation();
                    tune(i, &mut cl);
                    cl
                })
                .collect();
            let opaque = (0..count).map(|_| None).collect();
            Fleet {
                x0: vec![0.0; cl.n],
                loops,
                vehicles,
                opaque,
            }
        }

        /// The same fleet with vehicles `which` opaque.
        fn with_opaque(mut self, which: impl Fn(usize) -> bool) -> Fleet {
            for (i, (v, _)) in self.vehicles.iter().enumerate() {
                self.opaque[i] = which(i).then(|| Opaque(v.clone()));
            }
            self
        }

        fn truths(&self) -> Vec<(&ClosedLoop, Truth<'_>)> {
            self.loops
                .iter()
                .zip(&self.vehicles)
                .zip(&self.opaque)
                .map(|((cl, (v, trim)), opaque)| {
                    let plant: &dyn Dynamics = match opaque {
                        Some(o) => o,
                        None => v,
                    };
                    let truth = Truth {
                        plant,
                        x_trim: &trim.state,
                        u_trim: &trim.inputs,
                        states: &STATES,
                    };
                    (cl, truth)
                })
                .collect()
        }

        /// Each loop through the lanes on `backend`, as bits; checks that the last group
        /// took the vehicles' lane-wise derivative if and only if none of its lanes is opaque.
        fn flown_on(&self, backend: Backend, refs: &GridReference, limit: f64) -> Vec<Vec<u64>> {
            let opts = RunOptions {
                x0: &self.x0,
                divergence_limit: limit,
            };
            let mut accs = vec![MetricsAccumulator::default(); self.loops.len()];
            let mut results = Vec::new();
            let loops = self.truths();
            let mut lanes = TruthLanes::new();
            lanes.simulate_on(backend, &loops, refs, &opts, &mut accs, &mut results);
            let mut last = lanes.members.iter().map(|&i| &self.opaque[i]);
            assert_eq!(
                lanes.group.bodies.is_some(),
                last.all(Option::is_none),
                "the lane-wise derivative"
            );
            results.iter().zip(&accs).map(|(r, a)| bits(r, a)).collect()
        }

        /// Each loop alone through `simulate_truth`, as bits.
        fn alone(&self, refs: &GridReference, limit: f64) -> Vec<Vec<u64>> {
            let opts = RunOptions {
                x0: &self.x0,
                divergence_limit: limit,
            };
            self.truths()
                .iter()
                .map(|(cl, truth)| {
                    let mut acc = MetricsAccumulator::default();
                    let r = simulate_truth(cl, truth, refs, &opts, None, &mut acc);
                    bits(&r, &acc)
                })
                .collect()
        }

        /// Check that every backend gives every loop its `simulate_truth` bits; those bits.
        fn lanes_equal_alone(&self, refs: &GridReference, limit: f64, what: &str) -> Vec<Vec<u64>> {
            let want = self.alone(refs, limit);
            for backend in Backend::available() {
                assert_eq!(
                    self.flown_on(backend, refs, limit),
                    want,
                    "{what}, {backend:?}"
                );
            }
            want
        }
    }

    fn back_calculation(gain: f64) -> AntiWindup {
        AntiWindup {
            law: Law::BackCalculation { gain },
            measured: 5,
        }
    }

    fn sampling(period: f64, delay: usize) -> crate::sampled::Sampling {
        crate::sampled::Sampling {
            period,
            delay,
            measured: 5,
        }
    }

    fn with_feedforward(cl: &mut ClosedLoop, kind: FeedforwardKind) {
        let ff = Feedforward::new(cl, 5, crate::ErrorKind::Simulation).unwrap();
        cl.feedforward = Some(ff.with_kind(kind));
    }

    #[test]
    fn every_truth_lane_is_simulate_truth_bit_for_bit() {
        let refs = slope();
        let paper = paper_closed_loop(Saturation::None);
        let (full, ramp) = (Some(FeedforwardKind::Full), Some(FeedforwardKind::Ramp));
        let mut wants = Vec::new();
        // The MARES's thrusters (saturated on the slope), without limits, with
        // back-calculation (a gain per lane), each feedforward law; 11 vehicles: a full group
        // and a padded one.
        // One case's integrators are driven by the inputs too (the paper's are not).
        for (limited, windup, ff) in [
            (true, None, None),
            (false, None, None),
            (true, Some(2.0), None),
            (true, None, full),
            (true, Some(2.0), ramp),
            (false, None, ramp),
        ] {
            let fleet = Fleet::new(Model::Mares, 11, &paper, |i, cl| {
                if !limited {
                    cl.saturation = Saturation::None;
                    if ff.is_none() {
                        for j in 0..cl.m {
                            cl.b[5 + j * cl.n] = 1e-3 * (j + i) as f64;
                        }
                    }
                }
                cl.anti_windup = windup.map(|g| back_calculation(g + 0.5 * i as f64));
                if let Some(kind) = ff {
                    with_feedforward(cl, kind);
                }
            });
            assert!(fleet.loops.iter().all(TruthLanes::accepts));
            let what = format!("MARES, limits {limited}, {windup:?}, {ff:?}");
            let want = fleet.lanes_equal_alone(&refs, 1e10, &what);
            assert!(want.iter().all(|w| w[1] == 0), "{what}: a run diverged");
            wants.push(want);
        }
        // The options change the runs, so the lanes' limits, anti-windup and feedforward are
        // tested; the vehicles differ, so each lane's own plant and trim are.
        for (a, b) in [(0, 1), (0, 2), (0, 3), (3, 4), (1, 5)] {
            assert_ne!(wants[a], wants[b], "{a} and {b}");
        }
        assert_ne!(wants[0][0], wants[0][1]);
        // Any other truth model, lane by lane: a whole group of them, and one among
        // vehicles (which makes its group fly lane by lane).
        for (what, which) in [
            ("opaque", &(|_| true) as &dyn Fn(usize) -> bool),
            ("one opaque", &|i| i == 3),
        ] {
            let fleet = Fleet::new(Model::Mares, 11, &paper, |_, _| {}).with_opaque(which);
            assert_eq!(
                fleet.lanes_equal_alone(&refs, 1e10, what),
                wants[0],
                "{what}"
            );
        }
        // Sampled controllers: the thrusters, each anti-windup law, delays, both feedforward
        // laws, and without limits.
        let cond = AntiWindup {
            law: Law::Conditioning,
            measured: 5,
        };
        for (limited, windup, ff, period, delay) in [
            (true, None, None, 0.1, 0),
            (true, Some(back_calculation(2.0)), None, 0.1, 1),
            (true, Some(cond.clone()), ramp, 0.05, 0),
            (false, None, full, 0.1, 2),
            (true, Some(cond), None, 0.1, 0),
        ] {
            let fleet = Fleet::new(Model::Mares, 11, &paper, |_, cl| {
                if !limited {
                    cl.saturation = Saturation::None;
                }
                cl.anti_windup = windup.clone();
                if let Some(kind) = ff {
                    with_feedforward(cl, kind);
                }
                cl.sampling = Some(sampling(period, delay));
            });
            assert!(fleet.loops.iter().all(TruthLanes::accepts));
            let what = format!("sampled {period} s, delay {delay}, {windup:?}, {ff:?}");
            let want = fleet.lanes_equal_alone(&refs, 1e10, &what);
            assert!(want.iter().all(|w| w[1] == 0), "{what}: a run diverged");
            wants.push(want);
        }
        // From a state off the trim (which fills the delay line), with integrators driven by
        // the inputs too (so the trim input enters their update).
        for (windup, delay) in [(None, 2), (Some(back_calculation(2.0)), 1)] {
            let mut fleet = Fleet::new(Model::Mares, 8, &paper, |i, cl| {
                for j in 0..cl.m {
                    for row in 5..7 {
                        cl.b[row + j * cl.n] = 1e-3 * (j + i + row) as f64;
                    }
                }
                cl.anti_windup = windup.clone();
                cl.sampling = Some(sampling(0.1, delay));
            });
            fleet.x0 = (0..7).map(|j| 0.01 * (j + 1) as f64).collect();
            let what = format!("sampled from x0, delay {delay}, {windup:?}");
            let want = fleet.lanes_equal_alone(&refs, 1e10, &what);
            assert!(want.iter().all(|w| w[1] == 0), "{what}: a run diverged");
        }
        // Sampling, its delay and the anti-windup change the runs.
        assert_ne!(wants[6], wants[0]);
        assert_ne!(wants[7], wants[6]);
        assert_ne!(wants[10], wants[6]);
        // The REMUS 100: its box limits, two inputs.
        let remus = remus_loop();
        for windup in [None, Some(4.0)] {
            let fleet = Fleet::new(Model::Remus100, 9, &remus, |_, cl| {
                cl.anti_windup = windup.map(back_calculation);
            });
            let want = fleet.lanes_equal_alone(&refs, 1e10, &format!("REMUS 100, {windup:?}"));
            assert!(want.iter().all(|w| w[1] == 0), "REMUS 100: a run diverged");
        }
    }

    #[test]
    fn a_diverging_truth_lane_stops_where_simulate_truth_stops() {
        let refs = slope();
        let paper = paper_closed_loop(Saturation::None);
        // Lanes 2 and 5 with the gain's sign flipped: they diverge, at different steps.
        let fleet = Fleet::new(Model::Mares, 8, &paper, |i, cl| {
            cl.saturation = Saturation::None;
            if i == 2 || i == 5 {
                cl.k.iter_mut().for_each(|k| *k *= -0.5 - 0.1 * i as f64);
            }
        });
        let want = fleet.lanes_equal_alone(&refs, 50.0, "diverging");
        let diverged: Vec<usize> = (0..8).filter(|&i| want[i][1] == 1).collect();
        assert_eq!(diverged, [2, 5]);
        assert_ne!(want[2][0], want[5][0]);
    }

    #[test]
    fn truth_loops_the_lanes_do_not_take_fly_alone_and_bad_ones_keep_their_error() {
        let refs = slope();
        let paper = paper_closed_loop(Saturation::None);
        // A lag, the model law, two other shapes (sampled, and without limits: both fly
        // alone, only the first accepted shape flies together), and a bad trim, among loops of
        // the first one's shape.
        let fleet = Fleet::new(Model::Mares, 10, &paper, |i, cl| match i {
            1 => cl.lag = Some(vec![0.2; 3]),
            3 => cl.sampling = Some(sampling(0.1, 0)),
            4 => with_feedforward(cl, FeedforwardKind::Model { tau: 0.5 }),
            6 => cl.saturation = Saturation::None,
            _ => {}
        });
        for i in [1, 4] {
            assert!(!TruthLanes::accepts(&fleet.loops[i]), "{i}");
        }
        let want = fleet.lanes_equal_alone(&refs, 1e10, "mixed");
        assert!(want.iter().all(|w| w[1] == 0));
        let mut loops = fleet.truths();
        let short = [0.0; 2];
        loops[7].1.u_trim = &short;
        let x0 = vec![0.0; 7];
        let opts = RunOptions {
            x0: &x0,
            divergence_limit: 1e10,
        };
        let mut accs = vec![MetricsAccumulator::default(); loops.len()];
        let mut results = Vec::new();
        TruthLanes::new().simulate(&loops, &refs, &opts, &mut accs, &mut results);
        let err = results[7].as_ref().unwrap_err();
        assert!(err.message.contains("trim"), "{}", err.message);
        for i in (0..10).filter(|&i| i != 7) {
            assert_eq!(bits(&results[i], &accs[i]), want[i], "{i}");
        }
    }
}
