//! Saturated loops in lanes: the input limits ([`Saturation::apply`]) and the four-stage RK4
//! step ([`crate::simulate`]'s `Stepper::step` without a collapsed form) lane-wise.
//!
//! A saturated loop does not collapse to one product per step: each of the four stages
//! evaluates `z' = Az z + Bz sat(-K z (+ F0 r_s + F1 r')) + Gz r`. Lane by lane the operations are the scalar
//! stepper's, in its order: nalgebra's `gemv` for `Az z`, its `axpy`s for the `Bz` and `Gz`
//! columns and the stage combinations, its `dot` for `K z`, and `Saturation::apply`'s clamps,
//! sums (folded from `-0.0`, as the standard library's `Sum` of `f64`) and tolerance, and
//! back-calculation anti-windup as [`crate::antiwindup::Windup`] adds it and the feedforward
//! as `Feedforward::add` does.

use nalgebra::{DefaultAllocator, Dim};

use super::vector::{Mask, Part, V};
use super::{add_feedforward, commands, Product, Size, StepFeedforward};
use crate::antiwindup::Windup;
use crate::simulate::{rk4_stages, ClosedLoop, Kernel, KernelAlloc, Saturation};

/// The kind of limits a group's loops share (with the allocation's actuator count).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Kind {
    Box,
    Allocation { q: usize },
}

impl Kind {
    /// `None` for a loop without limits.
    pub(super) fn of(s: &Saturation) -> Option<Kind> {
        match s {
            Saturation::None => None,
            Saturation::Box { .. } => Some(Kind::Box),
            Saturation::Allocation { q, .. } => Some(Kind::Allocation { q: *q }),
        }
    }
}

/// Every lane's limits, structure of arrays.
#[derive(Clone, Debug)]
pub(super) struct Limits {
    kind: Kind,
    /// Bounds per input (box) or per actuator (allocation).
    lo: Vec<V>,
    hi: Vec<V>,
    /// `P^+` (`q x m`) and `P` (`m x q`), column-major (allocation).
    pinv: Vec<V>,
    alloc: Vec<V>,
}

impl Limits {
    /// Limits of `kind` for `m` inputs, every lane's bounds zero until loaded.
    pub(super) fn new(kind: Kind, m: usize) -> Limits {
        let zero = V::splat(0.0);
        let (bounds, q) = match kind {
            Kind::Box => (m, 0),
            Kind::Allocation { q } => (q, q),
        };
        Limits {
            kind,
            lo: vec![zero; bounds],
            hi: vec![zero; bounds],
            pinv: vec![zero; q * m],
            alloc: vec![zero; m * q],
        }
    }

    /// The allocation's actuator count (0 for a box).
    pub(super) fn actuators(&self) -> usize {
        match self.kind {
            Kind::Box => 0,
            Kind::Allocation { q } => q,
        }
    }

    /// Put `saturation` (of this kind) in lane `l`.
    pub(super) fn load(&mut self, l: usize, saturation: &Saturation) {
        let put =
            |to: &mut [V], from: &[f64]| to.iter_mut().zip(from).for_each(|(t, v)| t.0[l] = *v);
        match saturation {
            Saturation::None => {}
            Saturation::Box { lo, hi } => {
                put(&mut self.lo, lo);
                put(&mut self.hi, hi);
            }
            Saturation::Allocation {
                alloc,
                pinv,
                lo,
                hi,
                ..
            } => {
                put(&mut self.lo, lo);
                put(&mut self.hi, hi);
                put(&mut self.pinv, pinv);
                put(&mut self.alloc, alloc);
            }
        }
    }

    /// Every value of lane `from` into lane `to`.
    pub(super) fn copy_lane(&mut self, from: usize, to: usize) {
        for v in [&mut self.lo, &mut self.hi, &mut self.pinv, &mut self.alloc] {
            for x in v.iter_mut() {
                x.0[to] = x.0[from];
            }
        }
    }

    /// `u = sat(cmd)` and which commands were changed, as [`Saturation::apply`] gives them;
    /// `f` holds the allocation's `q` actuator forces.
    #[inline(always)]
    pub(super) fn apply(&self, cmd: &[V], f: &mut [V], u: &mut [V], flags: &mut [Mask]) {
        match self.kind {
            Kind::Box => {
                for j in 0..cmd.len() {
                    u[j] = cmd[j].clamp(self.lo[j], self.hi[j]);
                    flags[j] = u[j].ne(cmd[j]);
                }
            }
            Kind::Allocation { q } => {
                let m = cmd.len();
                let mut clipped = Mask::splat(false);
                for a in 0..q {
                    let mut fa = V::splat(-0.0);
                    for j in 0..m {
                        fa = fa + self.pinv[a + j * q] * cmd[j];
                    }
                    f[a] = fa.clamp(self.lo[a], self.hi[a]);
                    clipped = clipped.or(f[a].ne(fa));
                }
                for j in 0..m {
                    let mut uj = V::splat(-0.0);
                    for a in 0..q {
                        uj = uj + self.alloc[j + a * m] * f[a];
                    }
                    u[j] = V::select(clipped, uj, cmd[j]);
                    let tol = cmd[j].abs().at_least(1.0) * 1e-12;
                    flags[j] = clipped.and((u[j] - cmd[j]).abs().gt(tol));
                }
            }
        }
    }
}

/// `rates += map (applied - cmd)` for the integrators' rates (`map` `rates.len() x m`
/// column-major, each lane's own), as [`Windup::add`] adds it: only where the limits changed a
/// command, as it skips a zero difference (adding `map * 0` could turn a `-0.0` rate into
/// `+0.0`).
#[inline(always)]
pub(super) fn back_calculate(map: &[V], cmd: &[V], applied: &[V], rates: &mut [V]) {
    for (r, col) in map.chunks_exact(rates.len()).enumerate() {
        let d = applied[r] - cmd[r];
        let moved = d.ne(V::splat(0.0));
        for (o, &mi) in rates.iter_mut().zip(col) {
            // Adding `-0.0` leaves every rate as it is, `-0.0` included; a select between the
            // sum and the rate itself would compile to a masked store.
            *o = *o + V::select(moved, mi * d, V::splat(-0.0));
        }
    }
}

/// Every lane's back-calculation: the integrators' rate correction `map (u_sat - u_cmd)`.
#[derive(Clone, Debug)]
struct BackCalculation {
    /// The leading plant states; the integrators follow.
    measured: usize,
    /// `ni x m` column-major.
    map: Vec<V>,
}

/// A saturated group's matrices, limits and anti-windup, and the four-stage step's working
/// values.
#[derive(Clone, Debug)]
pub(super) struct Saturated {
    limits: Limits,
    windup: Option<BackCalculation>,
    /// `Az` (`n x n`), `Bz` (`n x m`), `Gz` (`n x p`), column-major.
    az: Vec<V>,
    bz: Vec<V>,
    gz: Vec<V>,
    stage: Vec<V>,
    acc: Vec<V>,
    cmd: Vec<V>,
    f: Vec<V>,
    /// The applied inputs and which commands were saturated, at the last [`Self::limit`]
    /// (the last stage's after a step, as the scalar stepper leaves them).
    pub(super) applied: Vec<V>,
    pub(super) flags: Vec<Mask>,
}

impl Saturated {
    /// Buffers for loops of `n` states, `m` inputs, `p` references, limits `kind` and, with
    /// back-calculation, `measured` plant states.
    pub(super) fn new(
        kind: Kind,
        n: usize,
        m: usize,
        p: usize,
        measured: Option<usize>,
    ) -> Saturated {
        let zero = V::splat(0.0);
        let limits = Limits::new(kind, m);
        let q = limits.actuators();
        Saturated {
            limits,
            windup: measured.map(|measured| BackCalculation {
                measured,
                map: vec![zero; (n - measured) * m],
            }),
            az: vec![zero; n * n],
            bz: vec![zero; n * m],
            gz: vec![zero; n * p],
            stage: vec![zero; n],
            acc: vec![zero; n],
            cmd: vec![zero; m],
            f: vec![zero; q],
            applied: vec![zero; m],
            flags: vec![Mask::splat(false); m],
        }
    }

    /// Whether the buffers are those of [`Saturated::new`] for these arguments (a group of
    /// the same shape reuses them).
    pub(super) fn fits(
        &self,
        kind: Kind,
        n: usize,
        m: usize,
        p: usize,
        measured: Option<usize>,
    ) -> bool {
        self.limits.kind == kind
            && self.stage.len() == n
            && self.cmd.len() == m
            && self.gz.len() == n * p
            && self.windup.as_ref().map(|w| w.measured) == measured
    }

    /// Put a loop's kernel matrices, limits and anti-windup (of this group's kinds) in lane
    /// `l`.
    pub(super) fn load<D: Dim>(&mut self, l: usize, kernel: &Kernel<D>, cl: &ClosedLoop)
    where
        DefaultAllocator: KernelAlloc<D>,
    {
        let n = self.stage.len();
        for j in 0..n {
            for i in 0..n {
                self.az[j * n + i].0[l] = kernel.az[(i, j)];
            }
        }
        for (out, cols) in [
            (&mut self.bz, &kernel.b_cols),
            (&mut self.gz, &kernel.g_cols),
        ] {
            for (j, col) in cols.iter().enumerate() {
                for i in 0..n {
                    out[j * n + i].0[l] = col[i];
                }
            }
        }
        if let (Some(w), Some(of)) = (&mut self.windup, Windup::of(cl)) {
            for (t, v) in w.map.iter_mut().zip(of.map()) {
                t.0[l] = *v;
            }
        }
        self.limits.load(l, &cl.saturation);
    }

    /// Every value of lane `from` into lane `to` (padding a short group).
    pub(super) fn copy_lane(&mut self, from: usize, to: usize) {
        for v in [&mut self.az, &mut self.bz, &mut self.gz]
            .into_iter()
            .chain(self.windup.as_mut().map(|w| &mut w.map))
        {
            for x in v.iter_mut() {
                x.0[to] = x.0[from];
            }
        }
        self.limits.copy_lane(from, to);
    }

    /// Limit the commands `cmd` into [`Self::applied`] and [`Self::flags`].
    #[inline(always)]
    pub(super) fn limit(&mut self, cmd: &[V]) {
        self.limits
            .apply(cmd, &mut self.f, &mut self.applied, &mut self.flags);
    }

    /// One RK4 step of `h` from `z` (`n` states; `K` `m x n` row-major) with references
    /// `refs` at the step's start, middle and end and, with `ff`, the feedforward in each
    /// stage's command, in `zn` (a scratch of `n`); returns the lanes whose states all stay
    /// within `limit`. `observed` is the command at `z` and `refs[0]`, which [`Self::limit`]
    /// has just limited: the first stage's, to the bit, so that stage does not compute it
    /// again. The stage products (of `size` states) run on parts of `width` lanes
    /// (`by_parts!`).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn step<S: Size>(
        &mut self,
        size: S,
        width: usize,
        k: &[V],
        z: &mut [V],
        zn: &mut [V],
        h: f64,
        refs: [&[f64]; 3],
        limit: f64,
        mut ff: Option<StepFeedforward>,
        observed: &[V],
    ) -> Mask {
        let n = z.len();
        for a in zn.iter_mut() {
            *a = V::splat(0.0);
        }
        for (s, (c, b, rs)) in rk4_stages(refs[0], refs[1], refs[2])
            .into_iter()
            .enumerate()
        {
            let ch = c * h;
            for ((st, &zi), &ai) in self.stage[..n].iter_mut().zip(z.iter()).zip(&self.acc) {
                *st = if s > 0 { ai * ch + zi } else { zi };
            }
            if s == 0 {
                self.cmd.copy_from_slice(observed);
            } else {
                commands(k, &self.stage[..n], &mut self.cmd);
                if let Some(ff) = ff.as_mut() {
                    let r = ff.ramp.at(rs, ch, ff.rate);
                    add_feedforward(ff.f0, ff.f1, r, ff.rate, &mut self.cmd);
                }
                self.limits
                    .apply(&self.cmd, &mut self.f, &mut self.applied, &mut self.flags);
            }
            let acc = &mut self.acc[..n];
            let prod = Product {
                m: &self.az,
                x: &self.stage[..n],
                g: &self.bz,
                c: &self.applied,
                h: &self.gz,
                d: rs,
            };
            by_parts!(width, size.product(prod, acc));
            if let Some(w) = &self.windup {
                // A validated loop has integrators after its `measured` plant states.
                back_calculate(&w.map, &self.cmd, &self.applied, &mut acc[w.measured..]);
            }
            for (a, &ki) in zn.iter_mut().zip(acc.iter()) {
                *a = ki * b + *a;
            }
        }
        let h6 = h / 6.0;
        let mut within = Mask::splat(true);
        for (zi, &a) in z.iter_mut().zip(zn.iter()) {
            *zi = a * h6 + *zi;
            within = within.and(zi.within(limit));
        }
        within
    }
}
