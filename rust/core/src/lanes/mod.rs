//! Lane-batched tracking runs: [`LANES`] loops (collapsed linear ones, or saturated ones)
//! flown together on one reference grid, each bit for bit as [`simulate`] flies it alone.
//!
//! One sample's collapsed RK4 step ([`crate::simulate`]: `z' = P z + G0 r0 + G1 rh + G2 r1
//! (+ G3 r' + G4 r_s)`) is a short chain of dependent 7-element products, too narrow for the
//! vector units and too sequential to hide their latency. The samples of a sweep are
//! independent, so here the same product of [`LANES`] samples is one lane-wise operation on
//! structure-of-arrays data (lane `l` of every value belongs to loop `l`): `P`, `G`, `K` and
//! the feedforward gains differ per lane, the references are the same for every lane and are
//! broadcast. The outputs `y`, the command `u = -K z (+ F0 r + F1 r')`, the divergence check
//! and the metrics ([`metrics`]) are lane-wise too. A saturated loop (continuous, with or
//! without back-calculation and feedforward) does not collapse: its lanes take the
//! four-stage step with the limits lane-wise (module `saturated`). A sampled loop collapses
//! under its held command; its controller's samples are lane-wise too (module `sampled`).
//! A loop on a nonlinear truth model takes the four-stage step of [`crate::truth`] in lanes,
//! its plant's derivative too when every lane flies a vehicle ([`TruthLanes`]).
//!
//! **Bit-identity.** Each lane does the IEEE operations of the scalar [`Stepper`] in its
//! order: `P z` in nalgebra's `gemv` order (column by column), the reference columns as its
//! `axpy`s, `K z` and `E z` as its `dot` (with its special forms for 2, 3 and 4 states and
//! its eight accumulators from 8 on, [`dot`]), the feedforward as [`Feedforward::add`],
//! separate multiplies and adds (the scalar build fuses none either). So a loop's outcome and
//! metrics do not depend on its lane, on the other lanes, on padding or on the backend, and
//! equal [`simulate`]'s (tested).
//!
//! **Backends.** The kernel is one generic body over [`vector::V`], compiled three times:
//! with AVX-512F, with AVX2, and for the target's baseline (SSE2 on x86-64, NEON on aarch64);
//! the best the CPU has is chosen at run time ([`Backend::detected`]), so one portable build
//! uses the wide units where they exist. For the fixed sizes (5 to 8 states) the state
//! products run on parts of the lanes, as many as the backend's registers hold the running
//! sums of (`by_parts!`, `Size::part`); other sizes take all lanes at once. `pulp` (which
//! faer builds on) was the alternative; its vector types are as wide as the backend (4
//! doubles on AVX2, 8 on AVX-512), so the lane count or the code would follow the machine,
//! where plain arrays keep one width and one code path, and need no dependency.
//!
//! [`Stepper`]: crate::simulate
//! [`Feedforward::add`]: crate::feedforward::Feedforward

/// `fn $name(backend, args..) -> ret`: `$body(args..)` compiled for each instruction set,
/// AVX-512F, AVX2 and the target's baseline, run on the one `backend` names when the CPU has
/// it (else on the baseline). One body compiled three times: the same IEEE operations. With
/// `= $body(backend)`, the body is also given the backend it is compiled for, a constant in
/// it (for [`Size::part`]).
macro_rules! on_backend {
    ($(#[$doc:meta])* fn $name:ident[$($gen:tt)*]($($arg:ident: $ty:ty),*) -> $ret:ty = $body:ident) => {
        on_backend!(@ $(#[$doc])* fn $name[$($gen)*]($($arg: $ty),*) -> $ret = $body[]);
    };
    ($(#[$doc:meta])* fn $name:ident[$($gen:tt)*]($($arg:ident: $ty:ty),*) -> $ret:ty = $body:ident(backend)) => {
        on_backend!(@ $(#[$doc])* fn $name[$($gen)*]($($arg: $ty),*) -> $ret = $body[backend]);
    };
    (@ $(#[$doc:meta])* fn $name:ident[$($gen:tt)*]($($arg:ident: $ty:ty),*) -> $ret:ty = $body:ident[$($b:ident)?]) => {
        $(#[$doc])*
        fn $name<$($gen)*>(backend: Backend, $($arg: $ty),*) -> $ret {
            fn baseline<$($gen)*>($($arg: $ty),*) -> $ret {
                $body($(on_backend!(@$b Baseline),)? $($arg),*)
            }
            /// # Safety
            /// The CPU must have AVX2.
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2")]
            unsafe fn avx2<$($gen)*>($($arg: $ty),*) -> $ret {
                $body($(on_backend!(@$b Avx2),)? $($arg),*)
            }
            /// # Safety
            /// The CPU must have AVX-512F.
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f")]
            unsafe fn avx512<$($gen)*>($($arg: $ty),*) -> $ret {
                $body($(on_backend!(@$b Avx512),)? $($arg),*)
            }
            match backend {
                // SAFETY: `runs` checked that the CPU has the instructions.
                #[cfg(target_arch = "x86_64")]
                Backend::Avx512 if backend.runs() => unsafe { avx512($($arg),*) },
                #[cfg(target_arch = "x86_64")]
                Backend::Avx2 if backend.runs() => unsafe { avx2($($arg),*) },
                _ => baseline($($arg),*),
            }
        }
    };
    (@backend $which:ident) => {
        Backend::$which
    };
}

/// `size.f(part, args..)` on every part of `width` lanes (8, 4 or 2), in lane order ([`Part`]):
/// for products whose running sums, one per state and lane, would not all fit in the
/// backend's registers at once (AVX2 has 16, and 7 states of 8 lanes take 14 plus the
/// operands), where those of one part do ([`Size::part`]). Each lane does the same
/// operations whatever the parts, so the backends stay bit-identical.
macro_rules! by_parts {
    ($width:expr, $size:ident.$f:ident($($arg:expr),*)) => {
        match $width {
            8 => $size.$f(Part::<0, 8>, $($arg),*),
            4 => {
                $size.$f(Part::<0, 4>, $($arg),*);
                $size.$f(Part::<4, 4>, $($arg),*);
            }
            width => {
                debug_assert_eq!(width, 2);
                $size.$f(Part::<0, 2>, $($arg),*);
                $size.$f(Part::<2, 2>, $($arg),*);
                $size.$f(Part::<4, 2>, $($arg),*);
                $size.$f(Part::<6, 2>, $($arg),*);
            }
        }
    };
}

mod metrics;
mod sampled;
mod saturated;
mod truth;
mod vector;

use nalgebra::{DefaultAllocator, Dim};

use crate::antiwindup::{AntiWindup, Law};
use crate::error::CoreError;
use crate::feedforward::{FeedforwardKind, RampPart};
use crate::metrics::MetricsAccumulator;
use crate::reference::GridReference;
use crate::sampled::Sampling;
use crate::simulate::{
    check_run, simulate, with_kernel, ClosedLoop, Kernel, KernelAlloc, KernelJob, RunOptions,
    RunSummary,
};
use metrics::LaneMetrics;
use sampled::{SampleFeedforward, SampledLanes};
use saturated::{Kind, Saturated};
pub use truth::TruthLanes;
pub(crate) use vector::V;
use vector::{Coefficient, Mask, Part};

/// Loops flown together: one 512-bit vector, two AVX2 or four SSE2/NEON vectors per value.
pub const LANES: usize = 8;

// `by_parts!`'s parts cover the lanes `0..8`.
const _: () = assert!(LANES == 8);

/// The instruction sets the kernel is compiled for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// The target's baseline (SSE2 on x86-64, NEON on aarch64).
    Baseline,
    /// x86-64 with AVX2.
    Avx2,
    /// x86-64 with AVX-512F.
    Avx512,
}

impl Backend {
    /// Whether this CPU runs the backend (`is_x86_feature_detected!`, which caches).
    pub fn runs(self) -> bool {
        match self {
            Backend::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Backend::Avx2 => is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Backend::Avx512 => is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The widest backend this CPU runs.
    pub fn detected() -> Backend {
        *Backend::available().last().unwrap_or(&Backend::Baseline)
    }

    /// The lanes of a part (`by_parts!`): as many as the backend's vector registers hold
    /// the running sums of, for up to 8 states, without spilling them (8, 4 or 2).
    #[inline(always)]
    const fn part(self) -> usize {
        match self {
            // 32 registers of 8 lanes.
            Backend::Avx512 => 8,
            // 16 registers of 4.
            Backend::Avx2 => 4,
            // NEON: 32 registers of 2; SSE2: 16 of 2.
            Backend::Baseline if cfg!(target_arch = "aarch64") => 4,
            Backend::Baseline => 2,
        }
    }

    /// Every backend this CPU runs, the baseline first.
    pub fn available() -> Vec<Backend> {
        [Backend::Baseline, Backend::Avx2, Backend::Avx512]
            .into_iter()
            .filter(|b| b.runs())
            .collect()
    }
}

/// The shape every loop of a group shares: dimensions, tracked outputs, feedforward law,
/// kind of limits.
#[derive(Clone, Debug, Default, PartialEq)]
struct Shape {
    n: usize,
    m: usize,
    p: usize,
    e: Vec<f64>,
    feedforward: Option<FeedforwardKind>,
    saturation: Option<Kind>,
    /// With limits and back-calculation, the plant states it leaves alone.
    windup: Option<usize>,
    /// The control period, delay, plant states and anti-windup law of a sampled loop.
    sampling: Option<(Sampling, Option<Law>)>,
}

impl Shape {
    fn of(cl: &ClosedLoop) -> Shape {
        Shape {
            n: cl.n,
            m: cl.m,
            p: cl.p,
            e: cl.e.clone(),
            feedforward: cl.feedforward.as_ref().map(|f| f.kind),
            saturation: Kind::of(&cl.saturation),
            windup: Self::windup_of(cl),
            sampling: Self::sampling_of(cl),
        }
    }

    /// A continuous saturated loop's back-calculation (a sampled loop's anti-windup is its
    /// controller's, [`Self::sampling_of`]).
    fn windup_of(cl: &ClosedLoop) -> Option<usize> {
        let limited = Kind::of(&cl.saturation).is_some();
        cl.anti_windup
            .as_ref()
            .filter(|_| limited && cl.sampling.is_none())
            .map(|aw| aw.measured)
    }

    fn sampling_of(cl: &ClosedLoop) -> Option<(Sampling, Option<Law>)> {
        let law = |aw: &AntiWindup| match aw.law {
            // Every gain flies in one group: the map is each lane's.
            Law::BackCalculation { .. } => Law::BackCalculation { gain: 0.0 },
            Law::Conditioning => Law::Conditioning,
        };
        cl.sampling
            .clone()
            .map(|s| (s, cl.anti_windup.as_ref().map(law)))
    }

    fn matches(&self, cl: &ClosedLoop) -> bool {
        self.n == cl.n
            && self.m == cl.m
            && self.p == cl.p
            && self.e == cl.e
            && self.feedforward == cl.feedforward.as_ref().map(|f| f.kind)
            && self.saturation == Kind::of(&cl.saturation)
            && self.windup == Self::windup_of(cl)
            && self.sampling == Self::sampling_of(cl)
    }
}

/// A group's loops, structure of arrays, and the run's working values.
#[derive(Clone, Debug, Default)]
struct Group {
    shape: Shape,
    /// Reference columns: `G0 G1 G2` (`3p`), then `G3` with feedforward, `G4` with the ramp
    /// law.
    cols: usize,
    /// When every output is a single state, its index (the kernel's `e_select`; set with
    /// lane 0).
    select: Option<Vec<usize>>,
    /// A saturated group's matrices, limits and four-stage working values (the collapsed
    /// `P` and `G` are then unused).
    sat: Option<Saturated>,
    /// A sampled group's controller (its step is the collapsed one, with the held inputs'
    /// columns after the references').
    sampled: Option<SampledLanes>,
    /// `P`, `n x n` column-major.
    pm: Vec<V>,
    /// `[G0 G1 G2 G3 G4]` (a sampled group: `[G0 G1 G2 Gu]`), `n x cols` column-major.
    g: Vec<V>,
    /// `K`, `m x n` row-major.
    k: Vec<V>,
    /// `E`, `p x n` row-major (without `select`).
    e: Vec<V>,
    /// `F0`, `F1`, `m x p` column-major (with feedforward).
    f0: Vec<V>,
    f1: Vec<V>,
    z: Vec<V>,
    /// The next states' scratch when the state dimension is not fixed ([`Size::Scratch`]).
    z_next: Vec<V>,
    u: Vec<V>,
    y: Vec<V>,
    /// The coefficients of the reference columns in a step and the reference the
    /// feedforward's `F0` acts on (both shared).
    coef: Vec<f64>,
    ff_ref: Vec<f64>,
}

/// Copy a loop's collapsed kernel into its lane of a [`Group`].
struct Load<'a> {
    group: &'a mut Group,
    lane: usize,
    cl: &'a ClosedLoop,
}

impl KernelJob for Load<'_> {
    /// `false` if the kernel is not of the group's form, collapsed (continuous or sampled)
    /// or saturated (never for a loop [`Lanes::accepts`] of the group's shape).
    type Output = bool;

    fn run<D: Dim>(self, kernel: &Kernel<D>) -> bool
    where
        DefaultAllocator: KernelAlloc<D>,
    {
        let (g, l) = (self.group, self.lane);
        let n = g.shape.n;
        match (&kernel.lti, &mut g.sat) {
            (Some((pm, gall)), None) => {
                for i in 0..n {
                    for j in 0..n {
                        g.pm[j * n + i].0[l] = pm[(i, j)];
                    }
                    for (c, col) in gall.iter().enumerate() {
                        g.g[c * n + i].0[l] = col[i];
                    }
                }
            }
            (None, Some(sat)) => sat.load(l, kernel, self.cl),
            _ => return false,
        }
        if l == 0 {
            // Every lane has the same `E` (the group's shape), so the same selection.
            g.select.clone_from(&kernel.e_select);
            let len = if g.select.is_none() { g.shape.p * n } else { 0 };
            g.e.clear();
            g.e.resize(len, V::splat(0.0));
        }
        for (j, row) in kernel.k_rows.iter().enumerate() {
            for i in 0..n {
                g.k[j * n + i].0[l] = row[i];
            }
        }
        if g.select.is_none() {
            for (o, row) in kernel.e_rows.iter().enumerate() {
                for i in 0..n {
                    g.e[o * n + i].0[l] = row[i];
                }
            }
        }
        true
    }
}

impl Group {
    /// Size the buffers for loops of `cl`'s shape (`E`'s, once lane 0 is loaded).
    fn reset(&mut self, cl: &ClosedLoop, h: f64) {
        let shape = Shape::of(cl);
        let (n, m, p) = (shape.n, shape.m, shape.p);
        self.cols = match (&shape.sampling, shape.feedforward) {
            // `G0 G1 G2` and the held command's columns (the feedforward is in the command).
            (Some(_), _) => 3 * p + m,
            (None, None) => 3 * p,
            (None, Some(FeedforwardKind::Full)) => 4 * p,
            // The model law never flies in lanes (`Lanes::accepts`).
            (None, Some(FeedforwardKind::Ramp | FeedforwardKind::Model { .. })) => 5 * p,
        };
        let zero = V::splat(0.0);
        let collapsed = shape.saturation.is_none() || shape.sampling.is_some();
        let ff = if shape.feedforward.is_some() {
            m * p
        } else {
            0
        };
        for (v, len) in [
            (&mut self.pm, if collapsed { n * n } else { 0 }),
            (&mut self.g, if collapsed { n * self.cols } else { 0 }),
            (&mut self.k, m * n),
            (&mut self.f0, ff),
            (&mut self.f1, ff),
            (&mut self.z, n),
            (&mut self.z_next, n),
            (&mut self.u, m),
            (&mut self.y, p),
        ] {
            v.clear();
            v.resize(len, zero);
        }
        self.coef.resize(self.cols, 0.0);
        self.ff_ref.resize(p, 0.0);
        let measured = shape.windup;
        let four_stage = shape.saturation.filter(|_| shape.sampling.is_none());
        match (four_stage, &self.sat) {
            (Some(kind), Some(sat)) if sat.fits(kind, n, m, p, measured) => {}
            (kind, _) => self.sat = kind.map(|kind| Saturated::new(kind, n, m, p, measured)),
        }
        self.sampled = shape.sampling.as_ref().map(|(s, _)| {
            // Checked by the run's setup (`check_run`).
            let steps = s
                .steps_per_period(h, crate::ErrorKind::Simulation)
                .unwrap_or(1);
            SampledLanes::new(cl, s.clone(), shape.saturation, steps)
        });
        self.shape = shape;
    }

    /// Put `cl` (of the group's shape, accepted) in lane `lane` for steps of `h`.
    fn load(&mut self, lane: usize, cl: &ClosedLoop, h: f64) -> bool {
        if let Some(s) = self.sampled.as_mut() {
            s.load(lane, cl);
        }
        if let Some(ff) = &cl.feedforward {
            for (i, (a, b)) in ff.f0.iter().zip(&ff.f1).enumerate() {
                self.f0[i].0[lane] = *a;
                self.f1[i].0[lane] = *b;
            }
        }
        with_kernel(
            cl,
            h,
            Load {
                group: self,
                lane,
                cl,
            },
        )
    }

    /// Copy lane `from` into lane `to` (padding a short group).
    fn copy_lane(&mut self, from: usize, to: usize) {
        for v in [
            &mut self.pm,
            &mut self.g,
            &mut self.k,
            &mut self.e,
            &mut self.f0,
            &mut self.f1,
        ] {
            for x in v.iter_mut() {
                x.0[to] = x.0[from];
            }
        }
        if let Some(sat) = &mut self.sat {
            sat.copy_lane(from, to);
        }
        if let Some(s) = &mut self.sampled {
            s.copy_lane(from, to);
        }
    }
}

/// `sum_i a_i b_i` of two `n`-vectors in the order nalgebra's `dot` takes for a vector of
/// that dimension (the kernel's: fixed-size up to 16, then dynamic, which takes the general
/// form too).
#[inline(always)]
fn dot(n: usize, a: &[V], b: &[V]) -> V {
    let p = |i: usize| a[i] * b[i];
    match n {
        2 => p(0) + p(1),
        3 => p(0) + p(1) + p(2),
        4 => (p(0) + p(2)) + (p(1) + p(3)),
        _ => {
            let zero = V::splat(0.0);
            let mut acc = [zero; 8];
            let mut i = 0;
            while n - i >= 8 {
                for (s, a) in acc.iter_mut().enumerate() {
                    *a = *a + p(i + s);
                }
                i += 8;
            }
            let mut res = zero;
            for s in 0..4 {
                res = res + (acc[s] + acc[s + 4]);
            }
            for k in i..n {
                res = res + p(k);
            }
            res
        }
    }
}

/// How a group's run ended for each lane: the grid samples written (`n_steps + 1` unless it
/// diverged) and whether it diverged.
type Ends = [RunSummary; LANES];

/// A state dimension: known at compile time, so that the products over the states unroll,
/// or not.
trait Size: Copy {
    /// The next states' scratch when the size is fixed: a local array (empty when the size
    /// is not fixed; [`Group::z_next`] serves then).
    type Scratch: AsMut<[V]>;

    fn get(self) -> usize;

    fn scratch(self) -> Self::Scratch;

    /// The lanes of a part of the products on `backend` (`by_parts!`): the backend's
    /// [`Backend::part`] for a fixed size, whose sums LLVM can keep in registers, all lanes
    /// for a dynamic one, whose sums are in memory anyway and where parts would only repeat
    /// the loops.
    fn part(self, backend: Backend) -> usize;

    /// `out = p` ([`Product`]) on the lanes of `part`.
    fn product<const OFF: usize, const W: usize, C: Coefficient, D: Coefficient>(
        self,
        part: Part<OFF, W>,
        p: Product<C, D>,
        out: &mut [V],
    );
}

/// `M x + G c + H d` (`M` `n x n`, `G` and `H` of `n` rows, column-major; `n` =
/// `x.len()`; a coefficient of `c` or `d` per column), each entry summed in the scalar
/// kernel's order: `M x` as nalgebra's `gemv` goes, column by column, then one `axpy` per
/// column of `G`, then of `H`. A coefficient is a lane's own (`V`) or shared by every lane
/// (`f64`).
#[derive(Clone, Copy)]
struct Product<'a, C, D> {
    m: &'a [V],
    x: &'a [V],
    g: &'a [V],
    c: &'a [C],
    h: &'a [V],
    d: &'a [D],
}

/// `s += sum_c coef_c G_c` (`G`'s columns of `N`, column-major) on the lanes of `part`.
#[inline(always)]
fn add_to_sums<const OFF: usize, const W: usize, const N: usize, T: Coefficient>(
    part: Part<OFF, W>,
    s: &mut [[f64; W]; N],
    gm: &[V],
    coef: &[T],
) {
    for (col, c) in gm.chunks_exact(N).zip(coef) {
        let c = c.on(part);
        for (si, gi) in s.iter_mut().zip(col) {
            let (g, a) = (part.get(gi), *si);
            *si = std::array::from_fn(|l| g[l] * c[l] + a[l]);
        }
    }
}

#[derive(Clone, Copy)]
struct Fixed<const N: usize>;

impl<const N: usize> Size for Fixed<N> {
    type Scratch = [V; N];

    #[inline(always)]
    fn get(self) -> usize {
        N
    }

    #[inline(always)]
    fn scratch(self) -> [V; N] {
        [V::splat(0.0); N]
    }

    #[inline(always)]
    fn part(self, backend: Backend) -> usize {
        backend.part()
    }

    /// The `N` sums in a local array, which LLVM keeps in registers. Summed in `out`, the
    /// wheel's build (fat LTO) stored them back after every column.
    #[inline(always)]
    fn product<const OFF: usize, const W: usize, C: Coefficient, D: Coefficient>(
        self,
        part: Part<OFF, W>,
        p: Product<C, D>,
        out: &mut [V],
    ) {
        let (m, x, out) = (&p.m[..N * N], &p.x[..N], &mut out[..N]);
        let x0 = part.get(&x[0]);
        let mut s: [[f64; W]; N] = std::array::from_fn(|i| {
            let mi = part.get(&m[i]);
            std::array::from_fn(|l| mi[l] * x0[l])
        });
        add_to_sums(part, &mut s, &m[N..], &x[1..]);
        add_to_sums(part, &mut s, p.g, p.c);
        add_to_sums(part, &mut s, p.h, p.d);
        for (o, si) in out.iter_mut().zip(s) {
            part.put(o, si);
        }
    }
}

#[derive(Clone, Copy)]
struct Dynamic(usize);

impl Size for Dynamic {
    type Scratch = [V; 0];

    #[inline(always)]
    fn get(self) -> usize {
        self.0
    }

    #[inline(always)]
    fn scratch(self) -> [V; 0] {
        []
    }

    #[inline(always)]
    fn part(self, _: Backend) -> usize {
        LANES
    }

    #[inline(always)]
    fn product<const OFF: usize, const W: usize, C: Coefficient, D: Coefficient>(
        self,
        part: Part<OFF, W>,
        p: Product<C, D>,
        out: &mut [V],
    ) {
        column_products(part, p.m, p.x, out);
        add_columns(part, p.g, p.c, out);
        add_columns(part, p.h, p.d, out);
    }
}

/// `out = M x` (`M` `n x n` column-major, `n` = `x.len()`) in nalgebra's `gemv` order:
/// column by column, every entry's sum advancing together; on the lanes of `part`.
#[inline(always)]
fn column_products<const OFF: usize, const W: usize>(
    part: Part<OFF, W>,
    mm: &[V],
    x: &[V],
    out: &mut [V],
) {
    let n = x.len();
    let Some(x0) = x.first() else {
        return;
    };
    let x0 = part.get(x0);
    for (a, mij) in out.iter_mut().zip(&mm[..n]) {
        let m = part.get(mij);
        part.put(a, std::array::from_fn(|l| m[l] * x0[l]));
    }
    add_columns(part, &mm[n..n * n], &x[1..], &mut out[..n]);
}

/// `out += sum_c coef_c M_c` (`M`'s columns of `out.len()`, column-major), as the scalar
/// kernel's `add_cols`: one nalgebra `axpy` per column; on the lanes of `part`. A coefficient
/// is a lane's own (`V`) or shared by every lane (`f64`).
#[inline(always)]
fn add_columns<const OFF: usize, const W: usize, T: Coefficient>(
    part: Part<OFF, W>,
    mm: &[V],
    coef: &[T],
    out: &mut [V],
) {
    for (col, c) in mm.chunks_exact(out.len()).zip(coef) {
        let c = c.on(part);
        for (a, mij) in out.iter_mut().zip(col) {
            let (m, s) = (part.get(mij), part.get(a));
            part.put(a, std::array::from_fn(|l| m[l] * c[l] + s[l]));
        }
    }
}

/// The commands `u = -K z` (`K` `u.len() x z.len()` row-major), each in nalgebra's `dot`
/// order, as the scalar kernel's `mul_rows` with scale -1.
#[inline(always)]
fn commands(k: &[V], z: &[V], u: &mut [V]) {
    let n = z.len();
    for (uj, row) in u.iter_mut().zip(k.chunks_exact(n)) {
        *uj = dot(n, row, z) * -1.0;
    }
}

/// `u += F0 r + F1 r'` (`F0`, `F1` `m x p` column-major per lane; `r`, `r'` shared), as
/// [`Feedforward::add`] does it.
#[inline(always)]
fn add_feedforward(f0: &[V], f1: &[V], r: &[f64], rate: &[f64], u: &mut [V]) {
    let m = u.len();
    for (c, (&rc, &vc)) in r.iter().zip(rate).enumerate() {
        for (j, uj) in u.iter_mut().enumerate() {
            *uj = *uj + (f0[j + c * m] * rc + f1[j + c * m] * vc);
        }
    }
}

/// A saturated group's feedforward over one step: every lane's `F0`, `F1`, and the shared
/// reference part `F0` acts on ([`RampPart`], begun at the step's start) and rate.
struct StepFeedforward<'a> {
    f0: &'a [V],
    f1: &'a [V],
    ramp: &'a mut RampPart,
    rate: &'a [f64],
}

/// One step of the states, `z <- P z + G coef` (`P` `n x n` and `G` `n x cols`
/// column-major, `n` = `z.len()` of `size`), each state's sum in the scalar kernel's order
/// ([`Product`]). The `n` sums advance together, so their dependent adds overlap, where a
/// state at a time is one chain of `n + cols` dependent adds after another; on parts of
/// `width` lanes (`by_parts!`), into `zn` (a scratch of `n`). Returns the lanes whose states
/// all stay within `limit`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn advance<S: Size>(
    size: S,
    width: usize,
    pm: &[V],
    gm: &[V],
    coef: &[f64],
    z: &mut [V],
    zn: &mut [V],
    limit: f64,
) -> Mask {
    let p = Product {
        m: pm,
        x: z,
        g: gm,
        c: coef,
        h: &[],
        d: &[] as &[f64],
    };
    by_parts!(width, size.product(p, zn));
    let mut within = Mask::splat(true);
    for (zi, &a) in z.iter_mut().zip(zn.iter()) {
        *zi = a;
        within = within.and(a.within(limit));
    }
    within
}

/// What a group's run flies on and where its metrics go: the reference grid, the start
/// `x0`, the divergence limit, the feedforward's reference part (shared by the lanes), the
/// lane metrics and each lane's accumulator.
struct Flight<'a> {
    refs: &'a GridReference,
    x0: &'a [f64],
    limit: f64,
    ramp: &'a mut RampPart,
    lm: &'a mut LaneMetrics,
    accs: &'a mut [MetricsAccumulator],
}

/// Fly the group's lanes (of `size` states) on the flight's `refs` from `x0` with divergence
/// limit `limit`; each lane's metrics go to `accs[lane]` (started from `accs[0]`, which the
/// run's check reset).
#[inline(always)]
fn fly<S: Size>(backend: Backend, size: S, g: &mut Group, flight: Flight) -> Ends {
    let Flight {
        refs,
        x0,
        limit,
        ramp,
        lm,
        accs,
    } = flight;
    let (n, p) = (size.get(), g.shape.p);
    let width = size.part(backend);
    let ff = g.shape.feedforward.is_some();
    let cols = g.cols;
    let steps = refs.n_steps;
    let mut ends = [RunSummary {
        samples: steps + 1,
        diverged: false,
    }; LANES];
    let mut alive = Mask::splat(true);
    let mut fixed = size.scratch();
    let zn = match fixed.as_mut() {
        zn if zn.len() == n => zn,
        _ => &mut g.z_next[..n],
    };
    for (z, &v) in g.z.iter_mut().zip(x0) {
        *z = V::splat(v);
    }
    if let Some(smp) = g.sampled.as_mut() {
        smp.start(x0);
    }
    for k in 0..=steps {
        let (r_k, rate) = (&refs.start[k * p..(k + 1) * p], refs.rate_at(k));
        // Observe: `u = -K z (+ F0 r + F1 r')`, `y = E z`.
        if ff {
            ramp.begin(r_k);
            g.ff_ref.copy_from_slice(ramp.at(r_k, 0.0, rate));
        }
        match g.sampled.as_mut() {
            // A sampled loop's command is its sample's, held over the period.
            Some(smp) => {
                if smp.due() {
                    let gains = ff.then_some(SampleFeedforward {
                        f0: &g.f0,
                        f1: &g.f1,
                        r: &g.ff_ref,
                        rate,
                    });
                    smp.sample(&g.k, &g.z[..n], gains);
                }
            }
            None => {
                commands(&g.k, &g.z[..n], &mut g.u);
                if ff {
                    add_feedforward(&g.f0, &g.f1, &g.ff_ref, rate, &mut g.u);
                }
            }
        }
        match &g.select {
            Some(idx) => {
                for (y, &i) in g.y.iter_mut().zip(idx) {
                    *y = g.z[i];
                }
            }
            None => {
                for o in 0..p {
                    g.y[o] = dot(n, &g.e[o * n..(o + 1) * n], &g.z) * 1.0;
                }
            }
        }
        match (&mut g.sat, &g.sampled) {
            (Some(sat), _) => {
                sat.limit(&g.u);
                lm.push(k, &g.y, r_k, &sat.applied, Some(&sat.flags));
            }
            (None, Some(smp)) => lm.push(k, &g.y, r_k, &smp.applied, Some(&smp.flags)),
            (None, None) => lm.push(k, &g.y, r_k, &g.u, None),
        }
        if k == steps {
            break;
        }
        let (mid, end) = (&refs.mid[k * p..(k + 1) * p], &refs.end[k * p..(k + 1) * p]);
        let within = match (&mut g.sat, g.sampled.as_mut()) {
            // The saturated loop's four stages.
            (Some(sat), _) => {
                let ff = if ff {
                    ramp.begin(r_k);
                    Some(StepFeedforward {
                        f0: &g.f0,
                        f1: &g.f1,
                        ramp: &mut *ramp,
                        rate,
                    })
                } else {
                    None
                };
                let at = [r_k, mid, end];
                sat.step(
                    size,
                    width,
                    &g.k,
                    &mut g.z[..n],
                    zn,
                    refs.h,
                    at,
                    limit,
                    ff,
                    &g.u,
                )
            }
            // Sampled: the open loop under the held command, `z' = P z + [G0 G1 G2 Gu]
            // [r0; rh; r1; u]`, then the controller's update of the integrators.
            (None, Some(smp)) => {
                if ff {
                    ramp.begin(r_k);
                }
                for c in 0..p {
                    (g.coef[c], g.coef[p + c], g.coef[2 * p + c]) = (r_k[c], mid[c], end[c]);
                }
                let z = &mut g.z[..n];
                let refs_cols = 3 * p * n;
                let prod = Product {
                    m: &g.pm,
                    x: z,
                    g: &g.g[..refs_cols],
                    c: &g.coef[..3 * p],
                    h: &g.g[refs_cols..],
                    d: &smp.applied,
                };
                by_parts!(width, size.product(prod, zn));
                z.copy_from_slice(zn);
                let nb = smp.measured();
                smp.tick(r_k, &mut z[nb..]);
                let mut within = Mask::splat(true);
                for zi in z.iter() {
                    within = within.and(zi.within(limit));
                }
                within
            }
            // Collapsed: `z' = P z + [G0 G1 G2 G3 G4] [r0; rh; r1; r'; r_s]`.
            (None, None) => {
                if ff {
                    ramp.begin(r_k);
                }
                // Element by element: a `copy_from_slice` of a few values is a call to
                // `memcpy`.
                for c in 0..p {
                    (g.coef[c], g.coef[p + c], g.coef[2 * p + c]) = (r_k[c], mid[c], end[c]);
                    if ff {
                        g.coef[3 * p + c] = rate[c];
                    }
                }
                if ramp.is_ramp() {
                    for (c, &v) in ramp.begin(r_k).iter().enumerate() {
                        g.coef[4 * p + c] = v;
                    }
                }
                advance(
                    size,
                    width,
                    &g.pm,
                    &g.g,
                    &g.coef[..cols],
                    &mut g.z[..n],
                    zn,
                    limit,
                )
            }
        };
        ramp.end_step(refs.h, rate);
        if !stop_diverged(k, within, &mut alive, &mut ends, lm, accs) {
            break;
        }
    }
    for (l, acc) in accs.iter_mut().enumerate().filter(|(l, _)| alive.get(*l)) {
        lm.hand_back(l, steps + 1, acc);
    }
    ends
}

/// The loops of `0..count` that fly together: the `accepted` ones like the first of them
/// (`like(lead)` tells which are), in order.
fn together<F: Fn(usize) -> bool>(
    count: usize,
    accepted: impl Fn(usize) -> bool,
    like: impl FnOnce(usize) -> F,
) -> Vec<usize> {
    let Some(lead) = (0..count).find(|&i| accepted(i)) else {
        return Vec::new();
    };
    let alike = like(lead);
    (lead..count).filter(|&j| accepted(j) && alike(j)).collect()
}

/// Stop the `alive` lanes not `within` the limit after step `k` where the scalar run stops:
/// each one's metrics are those of the samples so far. Whether any lane is still alive.
#[inline(always)]
fn stop_diverged(
    k: usize,
    within: Mask,
    alive: &mut Mask,
    ends: &mut Ends,
    lm: &LaneMetrics,
    accs: &mut [MetricsAccumulator],
) -> bool {
    let stopped = alive.and_not(within);
    if stopped.any() {
        for l in (0..LANES).filter(|&l| stopped.get(l)) {
            alive.set(l, false);
            ends[l] = RunSummary {
                samples: k + 1,
                diverged: true,
            };
            if let Some(acc) = accs.get_mut(l) {
                lm.hand_back(l, k + 1, acc);
            }
        }
    }
    alive.any()
}

on_backend!(
    /// [`fly`] on `backend`.
    fn fly_on[S: Size](size: S, g: &mut Group, flight: Flight) -> Ends = fly(backend)
);

/// Reusable buffers of lane-batched runs.
#[derive(Clone, Debug, Default)]
pub struct Lanes {
    group: Group,
    metrics: LaneMetrics,
    /// Indices of the loops flown together in the current group.
    members: Vec<usize>,
}

impl Lanes {
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether `cl` can fly in lanes: it has states and no actuator lag, and its loop
    /// collapses ([`ClosedLoop::collapses`]: continuous unlimited, or sampled with or
    /// without limits, anti-windup and feedforward) or is a continuous saturated one (the
    /// four-stage step; with or without back-calculation and feedforward). The model law's
    /// feedforward flies alone ([`ClosedLoop::follows_a_model`]).
    pub fn accepts(cl: &ClosedLoop) -> bool {
        cl.n > 0 && cl.lag.is_none() && !cl.follows_a_model()
    }

    /// Simulate each of `loops` on `refs` from `opts` as [`simulate`] does without a
    /// recording: loop `i`'s metrics go to `metrics[i]` and its outcome to `results[i]`.
    /// Accepted loops ([`Lanes::accepts`]) of the first accepted one's shape fly together,
    /// [`LANES`] at a time (a short group padded with copies of its first loop); any other
    /// flies alone through [`simulate`]. Either way each loop's outcome and metrics are
    /// [`simulate`]'s, bit for bit, on the [`Backend::detected`] backend.
    pub fn simulate(
        &mut self,
        loops: &[&ClosedLoop],
        refs: &GridReference,
        opts: &RunOptions,
        metrics: &mut [MetricsAccumulator],
        results: &mut Vec<Result<RunSummary, CoreError>>,
    ) {
        self.simulate_on(Backend::detected(), loops, refs, opts, metrics, results)
    }

    /// [`Lanes::simulate`] on `backend`, one of [`Backend::available`] (any other runs the
    /// baseline).
    pub fn simulate_on(
        &mut self,
        backend: Backend,
        loops: &[&ClosedLoop],
        refs: &GridReference,
        opts: &RunOptions,
        metrics: &mut [MetricsAccumulator],
        results: &mut Vec<Result<RunSummary, CoreError>>,
    ) {
        assert_eq!(loops.len(), metrics.len(), "one accumulator per loop");
        results.clear();
        // Checked as `simulate` checks them; a loop that fails its check has its error.
        results.extend(loops.iter().zip(metrics.iter_mut()).map(|(cl, acc)| {
            check_run(cl, refs, opts).map(|()| {
                acc.reset(&refs.shapes, cl.m, refs.h);
                RunSummary {
                    samples: 0,
                    diverged: false,
                }
            })
        }));
        let together = together(
            loops.len(),
            |i| results[i].is_ok() && Self::accepts(loops[i]),
            |lead| {
                let shape = Shape::of(loops[lead]);
                move |j| shape.matches(loops[j])
            },
        );
        for (i, (cl, acc)) in loops.iter().zip(metrics.iter_mut()).enumerate() {
            if results[i].is_ok() && !together.contains(&i) {
                results[i] = simulate(cl, refs, opts, None, acc);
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
        loops: &[&ClosedLoop],
        refs: &GridReference,
        opts: &RunOptions,
        metrics: &mut [MetricsAccumulator],
        results: &mut [Result<RunSummary, CoreError>],
    ) {
        let members = &self.members;
        let first = loops[members[0]];
        self.group.reset(first, refs.h);
        let mut loaded = true;
        for (lane, &i) in members.iter().enumerate() {
            loaded &= self.group.load(lane, loops[i], refs.h);
        }
        // Never for accepted loops of one shape; in release a mismatch still gives the scalar
        // results, in the tests it fails (so they cannot pass through this fallback).
        debug_assert!(
            loaded,
            "a lane-batched loop had no kernel of its group's form"
        );
        if !loaded {
            for &i in members {
                results[i] = simulate(loops[i], refs, opts, None, &mut metrics[i]);
            }
            return;
        }
        for lane in members.len()..LANES {
            self.group.copy_lane(0, lane);
        }
        // Every member's accumulator was reset alike; the lanes start from the first's and
        // end in their own (gathered here, scattered back below).
        let mut accs: Vec<MetricsAccumulator> = members
            .iter()
            .map(|&i| std::mem::take(&mut metrics[i]))
            .collect();
        self.metrics.start(&mut accs[0], first.m, refs.h);
        let mut ramp = RampPart::of(first);
        let g = &mut self.group;
        let flight = Flight {
            refs,
            x0: opts.x0,
            limit: opts.divergence_limit,
            ramp: &mut ramp,
            lm: &mut self.metrics,
            accs: &mut accs,
        };
        // The sizes of the usual augmented loops get unrolled kernels (MARES: 7 states);
        // the results are the same either way.
        let ends = match g.shape.n {
            5 => fly_on(backend, Fixed::<5>, g, flight),
            6 => fly_on(backend, Fixed::<6>, g, flight),
            7 => fly_on(backend, Fixed::<7>, g, flight),
            8 => fly_on(backend, Fixed::<8>, g, flight),
            n => fly_on(backend, Dynamic(n), g, flight),
        };
        for ((&i, acc), end) in members.iter().zip(accs).zip(ends) {
            metrics[i] = acc;
            results[i] = Ok(end);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::antiwindup::{AntiWindup, Law};
    use crate::feedforward::Feedforward;
    use crate::mares;
    use crate::metrics::Metrics;
    use crate::reference::Signal;
    use crate::simulate::Saturation;

    /// The paper's slope scenario, shortened to 25 s: pitch step at 5 s, depth ramp 5..20 s.
    pub(super) fn slope() -> GridReference {
        let angle = 15f64.to_radians();
        let pitch = Signal::new(vec![5.0], vec![0.0], vec![angle], 0.0).unwrap();
        let end = -angle.sin() * 15.0;
        let depth = Signal::new(vec![5.0, 20.0], vec![0.0, end], vec![0.0, end], 0.0).unwrap();
        GridReference::sample(&[pitch, depth], 0.01, 2500).0
    }

    /// The paper's loop with its plant's `A` and its gain scaled by sample-dependent factors
    /// (`i` = 0 is the paper's own), under the feedforward law `ff`.
    fn mares_loop(i: usize, ff: Option<FeedforwardKind>) -> ClosedLoop {
        let mut cl = mares::paper_closed_loop(Saturation::None);
        let f = |k: usize| 1.0 + 0.03 * (((i * 7 + k * 3) % 11) as f64 - 5.0) / 5.0;
        for j in 0..5 {
            for r in 0..5 {
                cl.a[r + j * cl.n] *= f(r + 5 * j);
            }
        }
        for (k, v) in cl.k.iter_mut().enumerate() {
            *v *= f(k + i);
        }
        cl.feedforward = ff.map(|kind| {
            Feedforward::new(&cl, 5, crate::ErrorKind::Simulation)
                .unwrap()
                .with_kind(kind)
        });
        cl
    }

    /// A damped chain of `n` integrators with 3 inputs under a stabilising gain, tracking a
    /// mix of its first two states (not a selection: `E z` is a product).
    fn chain_loop(n: usize, i: usize) -> ClosedLoop {
        let (m, p) = (3, 1);
        let mut a = vec![0.0; n * n];
        for r in 0..n {
            a[r + r * n] = -1.0 - 0.1 * (r + i) as f64;
            if r + 1 < n {
                a[r + (r + 1) * n] = 0.5;
            }
        }
        let b: Vec<f64> = (0..n * m).map(|k| ((k * 5 + i) % 7) as f64 / 7.0).collect();
        let mut e = vec![0.0; n];
        e[0] = 0.75;
        if n > 1 {
            e[1] = 0.25;
        }
        ClosedLoop {
            n,
            m,
            p,
            a,
            b,
            g: (0..n).map(|r| if r == n - 1 { 1.0 } else { 0.0 }).collect(),
            e,
            k: (0..m * n).map(|k| 0.1 * ((k + i) % 4) as f64).collect(),
            saturation: Saturation::None,
            lag: None,
            sampling: None,
            anti_windup: None,
            feedforward: None,
        }
    }

    fn step(n_steps: usize) -> GridReference {
        let s = Signal::new(vec![0.5], vec![0.0], vec![1.0], 0.0).unwrap();
        GridReference::sample(&[s], 0.01, n_steps).0
    }

    /// Bits of a run: its outcome and its finished metrics (NaN compared as bits too).
    pub(super) fn bits(
        result: &Result<RunSummary, CoreError>,
        acc: &MetricsAccumulator,
    ) -> Vec<u64> {
        let summary = result.as_ref().expect("a run");
        let mut m = Metrics::default();
        acc.finish(&mut m);
        let mut flat = vec![0.0; m.outputs.len() * 7 + m.inputs.len() * 2];
        m.flatten(&mut flat);
        let mut out = vec![summary.samples as u64, summary.diverged as u64];
        out.extend(flat.iter().map(|v| v.to_bits()));
        out
    }

    /// Each loop of `loops` through the lanes on `backend`, as bits.
    fn flown_on(
        backend: Backend,
        loops: &[ClosedLoop],
        refs: &GridReference,
        limit: f64,
    ) -> Vec<Vec<u64>> {
        let x0 = vec![0.0; loops[0].n];
        let opts = RunOptions {
            x0: &x0,
            divergence_limit: limit,
        };
        let refs_of: Vec<&ClosedLoop> = loops.iter().collect();
        let mut accs = vec![MetricsAccumulator::default(); loops.len()];
        let mut results = Vec::new();
        Lanes::new().simulate_on(backend, &refs_of, refs, &opts, &mut accs, &mut results);
        results.iter().zip(&accs).map(|(r, a)| bits(r, a)).collect()
    }

    /// Each loop alone through `simulate`, as bits.
    fn alone(loops: &[ClosedLoop], refs: &GridReference, limit: f64) -> Vec<Vec<u64>> {
        let x0 = vec![0.0; loops[0].n];
        let opts = RunOptions {
            x0: &x0,
            divergence_limit: limit,
        };
        loops
            .iter()
            .map(|cl| {
                let mut acc = MetricsAccumulator::default();
                let r = simulate(cl, refs, &opts, None, &mut acc);
                bits(&r, &acc)
            })
            .collect()
    }

    #[test]
    fn every_lane_is_simulate_bit_for_bit() {
        let refs = slope();
        // 11 loops: a full group and a padded one of 3; each feedforward law.
        for ff in [
            None,
            Some(FeedforwardKind::Full),
            Some(FeedforwardKind::Ramp),
        ] {
            let loops: Vec<_> = (0..11).map(|i| mares_loop(i, ff)).collect();
            let want = alone(&loops, &refs, 1e10);
            assert_eq!(flown_on(Backend::detected(), &loops, &refs, 1e10), want);
            // The runs are real: settled, finite metrics.
            assert!(want.iter().all(|w| w[1] == 0), "{ff:?}: a run diverged");
        }
        // Products `K z`, `E z` in every form nalgebra's dot takes: 2, 3 and 4 states, the
        // general one below 8 and with its eight accumulators from 8 on, fixed and dynamic.
        // On every backend: the fixed sizes take parts of the lanes, the others all lanes.
        for n in [1, 2, 3, 4, 5, 8, 11, 17] {
            let loops: Vec<_> = (0..9).map(|i| chain_loop(n, i)).collect();
            let want = alone(&loops, &step(600), 1e10);
            for backend in Backend::available() {
                assert_eq!(
                    flown_on(backend, &loops, &step(600), 1e10),
                    want,
                    "n = {n}, {backend:?}"
                );
            }
        }
    }

    #[test]
    fn a_reused_group_on_grids_of_a_few_steps_is_simulate() {
        // The full law's `F1 r'` reads the rate at every sample; a longer ramp first leaves a
        // nonzero last rate behind (a reused group once started a grid without steps from it).
        let ramp = |n_steps| {
            let pitch = Signal::new(vec![0.0, 50.0], vec![0.1, 3.0], vec![0.1, 3.0], 0.7);
            let depth = Signal::new(vec![0.0, 30.0], vec![-0.2, 1.0], vec![-0.2, 1.0], -0.3);
            GridReference::sample(&[pitch.unwrap(), depth.unwrap()], 0.01, n_steps).0
        };
        let loops: Vec<_> = (0..9)
            .map(|i| mares_loop(i, Some(FeedforwardKind::Full)))
            .collect();
        let refs_of: Vec<&ClosedLoop> = loops.iter().collect();
        let x0 = [0.01; 7];
        let opts = RunOptions {
            x0: &x0,
            divergence_limit: 1e10,
        };
        for backend in Backend::available() {
            let mut lanes = Lanes::new();
            for refs in [ramp(300), ramp(0), ramp(1), ramp(2)] {
                let mut accs = vec![MetricsAccumulator::default(); loops.len()];
                let mut results = Vec::new();
                lanes.simulate_on(backend, &refs_of, &refs, &opts, &mut accs, &mut results);
                for (cl, (r, acc)) in loops.iter().zip(results.iter().zip(&accs)) {
                    let mut alone = MetricsAccumulator::default();
                    let want = simulate(cl, &refs, &opts, None, &mut alone);
                    let steps = refs.n_steps;
                    assert_eq!(
                        bits(r, acc),
                        bits(&want, &alone),
                        "{backend:?}, {steps} steps"
                    );
                }
            }
        }
    }

    /// MARES's four thrusters through the allocation, each limited to `limit` newtons.
    fn thrusters(limit: f64) -> Saturation {
        let mut p = vec![0.0; 12];
        mares::allocation(0.45, &mut p);
        Saturation::allocation(3, p, vec![-limit; 4], vec![limit; 4]).unwrap()
    }

    /// `loops` (of 3 inputs) through the lanes on every backend equal each alone through
    /// `simulate`, and some input saturates without every one saturating all the time (so
    /// both branches of the limits run); the runs' bits.
    fn lanes_equal_alone(loops: &[ClosedLoop], refs: &GridReference, what: &str) -> Vec<Vec<u64>> {
        let want = alone(loops, refs, 1e10);
        let fractions: Vec<f64> = want
            .iter()
            .flat_map(|r| (0..3).map(|j| f64::from_bits(r[r.len() - 6 + 2 * j + 1])))
            .collect();
        assert!(
            fractions.iter().any(|&f| f > 0.0),
            "{what}: never saturated"
        );
        assert!(
            fractions.iter().any(|&f| f < 1.0),
            "{what}: always saturated"
        );
        for backend in Backend::available() {
            assert_eq!(
                flown_on(backend, loops, refs, 1e10),
                want,
                "{what}, {backend:?}"
            );
        }
        want
    }

    #[test]
    fn saturated_lanes_are_simulate_bit_for_bit() {
        let refs = slope();
        // The thrusters at 10 N (saturated much of the time) and at 12 N (less), and box
        // limits on the inputs; 11 loops: a full group and a padded one.
        // Some also with back-calculation anti-windup (the default gain, and a strong one).
        let back_calculation = |gain| AntiWindup {
            law: Law::BackCalculation { gain },
            measured: 5,
        };
        let conditioning = AntiWindup {
            law: Law::Conditioning,
            measured: 5,
        };
        let boxed = Saturation::boxed(vec![-10.0, -12.0, -4.0], vec![10.0, 12.0, 4.0]).unwrap();
        let mut wants = Vec::new();
        // And with each feedforward law, alone and with back-calculation.
        let (full, ramp) = (Some(FeedforwardKind::Full), Some(FeedforwardKind::Ramp));
        for (limits, windup, ff) in [
            (thrusters(10.0), None, None),
            (thrusters(12.0), None, None),
            (boxed.clone(), None, None),
            (thrusters(10.0), Some(back_calculation(2.0)), None),
            (boxed.clone(), Some(back_calculation(20.0)), None),
            (thrusters(10.0), None, full),
            (thrusters(10.0), None, ramp),
            (boxed, Some(back_calculation(2.0)), ramp),
            // Continuous conditioning through the feedforward's feedthrough: a rate too.
            (thrusters(10.0), Some(conditioning.clone()), ramp),
        ] {
            let loops: Vec<_> = (0..11)
                .map(|i| {
                    let mut cl = mares_loop(i, ff);
                    cl.saturation = limits.clone();
                    cl.anti_windup = windup.clone();
                    cl
                })
                .collect();
            assert!(loops.iter().all(Lanes::accepts));
            wants.push(lanes_equal_alone(&loops, &refs, &format!("{limits:?}")));
        }
        // The anti-windup changes the runs (so the lanes' correction is tested).
        assert_ne!(wants[3], wants[0]);
        assert_ne!(wants[4], wants[2]);
        assert_ne!(wants[5], wants[0]);
        assert_ne!(wants[6], wants[5]);
        assert_ne!(wants[8], wants[6]);
        // Every state dimension's form, fixed and dynamic (the scalar kernel's too, above 16),
        // under box limits.
        for n in [1, 3, 7, 11, 17] {
            let loops: Vec<_> = (0..9)
                .map(|i| {
                    let mut cl = chain_loop(n, i);
                    cl.saturation = Saturation::boxed(vec![-0.02; 3], vec![0.02; 3]).unwrap();
                    cl
                })
                .collect();
            lanes_equal_alone(&loops, &step(600), &format!("n = {n}"));
        }
    }

    #[test]
    fn sampled_lanes_are_simulate_bit_for_bit() {
        let refs = slope();
        let sampling = |period, delay| crate::sampled::Sampling {
            period,
            delay,
            measured: 5,
        };
        let back = AntiWindup {
            law: Law::BackCalculation { gain: 2.0 },
            measured: 5,
        };
        let cond = AntiWindup {
            law: Law::Conditioning,
            measured: 5,
        };
        let boxed = Saturation::boxed(vec![-10.0, -12.0, -4.0], vec![10.0, 12.0, 4.0]).unwrap();
        let (full, ramp) = (Some(FeedforwardKind::Full), Some(FeedforwardKind::Ramp));
        let mut wants = Vec::new();
        // Unlimited and limited, each anti-windup law, each feedforward law, delays; 11
        // loops: a full group and a padded one.
        for (limits, windup, ff, period, delay) in [
            (Saturation::None, None, None, 0.1, 0),
            (Saturation::None, None, ramp, 0.05, 2),
            (thrusters(10.0), Some(back.clone()), None, 0.1, 0),
            (thrusters(10.0), Some(cond.clone()), ramp, 0.1, 1),
            (boxed, Some(cond), full, 0.2, 0),
            (thrusters(10.0), None, None, 0.1, 0),
            (thrusters(12.0), Some(back), full, 0.1, 3),
        ] {
            let loops: Vec<_> = (0..11)
                .map(|i| {
                    let mut cl = mares_loop(i, ff);
                    cl.saturation = limits.clone();
                    // Back-calculation gains differ per lane: one group, each lane's map.
                    cl.anti_windup = windup.clone().map(|aw| match aw.law {
                        Law::BackCalculation { gain } => AntiWindup {
                            law: Law::BackCalculation {
                                gain: gain + 0.5 * i as f64,
                            },
                            ..aw
                        },
                        Law::Conditioning => aw,
                    });
                    cl.sampling = Some(sampling(period, delay));
                    cl
                })
                .collect();
            assert!(loops.iter().all(Lanes::accepts));
            let want = alone(&loops, &refs, 1e10);
            for backend in Backend::available() {
                assert_eq!(
                    flown_on(backend, &loops, &refs, 1e10),
                    want,
                    "{limits:?}, {windup:?}, {ff:?}, {backend:?}"
                );
            }
            wants.push(want);
        }
        // The anti-windup and the limits change the runs (so the lanes' are tested).
        assert_ne!(wants[2], wants[5]);
        assert_ne!(wants[5], wants[0]);
    }

    #[test]
    fn a_saturated_diverging_lane_stops_where_simulate_stops() {
        let refs = slope();
        let mut loops: Vec<_> = (0..8)
            .map(|i| {
                let mut cl = mares_loop(i, None);
                cl.saturation = thrusters(10.0);
                cl
            })
            .collect();
        let n = loops[6].n;
        for i in 0..5 {
            loops[6].a[i + i * n] += 2.0;
        }
        let want = alone(&loops, &refs, 50.0);
        assert_eq!(want[6][1], 1, "the unstable plant diverges");
        assert!(want.iter().filter(|w| w[1] == 0).count() == 7);
        for backend in Backend::available() {
            assert_eq!(flown_on(backend, &loops, &refs, 50.0), want, "{backend:?}");
        }
        // Sampled, the same lane diverges among the others (whose periods go on).
        for cl in loops.iter_mut() {
            cl.sampling = Some(crate::sampled::Sampling {
                period: 0.1,
                delay: 1,
                measured: 5,
            });
        }
        let want = alone(&loops, &refs, 50.0);
        assert_eq!(want[6][1], 1, "the unstable plant diverges");
        assert!(want.iter().filter(|w| w[1] == 0).count() == 7);
        for backend in Backend::available() {
            assert_eq!(flown_on(backend, &loops, &refs, 50.0), want, "{backend:?}");
        }
    }

    #[test]
    fn a_loop_does_not_depend_on_its_lane_its_group_or_padding() {
        let refs = slope();
        let loops: Vec<_> = (0..8).map(|i| mares_loop(i, None)).collect();
        let full = flown_on(Backend::detected(), &loops, &refs, 1e10);
        // Loop 5 alone (lane 0, padded with copies of itself), and first in a group of others.
        let five = flown_on(Backend::detected(), &loops[5..6], &refs, 1e10);
        assert_eq!(five[0], full[5]);
        let mut moved = loops.clone();
        moved.swap(0, 5);
        assert_eq!(
            flown_on(Backend::detected(), &moved, &refs, 1e10)[0],
            full[5]
        );
    }

    #[test]
    fn a_diverging_lane_stops_where_simulate_stops_and_spares_the_others() {
        let refs = slope();
        let mut loops: Vec<_> = (0..8).map(|i| mares_loop(i, None)).collect();
        for v in loops[3].k.iter_mut() {
            *v = -*v;
        }
        let limit = 50.0;
        let want = alone(&loops, &refs, limit);
        assert_eq!(want[3][1], 1, "the flipped gain diverges");
        assert!(want[3][0] < 2501);
        assert_eq!(flown_on(Backend::detected(), &loops, &refs, limit), want);
    }

    #[test]
    fn backends_agree_bit_for_bit() {
        let refs = slope();
        let loops: Vec<_> = (0..8)
            .map(|i| mares_loop(i, Some(FeedforwardKind::Ramp)))
            .collect();
        let base = flown_on(Backend::Baseline, &loops, &refs, 1e10);
        let available = Backend::available();
        assert_eq!(available[0], Backend::Baseline);
        for backend in available {
            assert_eq!(flown_on(backend, &loops, &refs, 1e10), base, "{backend:?}");
        }
    }

    #[test]
    fn loops_the_lanes_do_not_take_fly_alone_and_bad_loops_keep_their_error() {
        let refs = slope();
        let mut loops: Vec<_> = (0..4).map(|i| mares_loop(i, None)).collect();
        // Limits with an actuator lag: the four-stage step, but not the lanes'.
        loops[1].saturation = thrusters(10.0);
        loops[1].lag = Some(vec![0.2; loops[1].m]);
        // Another feedforward law: a shape of its own.
        loops[2] = mares_loop(2, Some(FeedforwardKind::Full));
        // The model law: alone (its reference model is not linear inside a step).
        loops.push(mares_loop(4, Some(FeedforwardKind::Model { tau: 0.05 })));
        assert!(!Lanes::accepts(&loops[4]));
        // Limits alone: a saturated group of its own beside the unsaturated one.
        loops[3].saturation = thrusters(10.0);
        assert!(!Lanes::accepts(&loops[1]));
        assert!(Lanes::accepts(&loops[3]));
        // A control period with a lag flies alone too; without one it has lanes of its own.
        let mut sampled = loops[3].clone();
        sampled.sampling = Some(crate::sampled::Sampling {
            period: 0.1,
            delay: 0,
            measured: 5,
        });
        assert!(Lanes::accepts(&sampled));
        sampled.lag = Some(vec![0.2; sampled.m]);
        assert!(!Lanes::accepts(&sampled));
        assert_eq!(
            flown_on(Backend::detected(), &loops, &refs, 1e10),
            alone(&loops, &refs, 1e10)
        );
        loops[0].k[0] = f64::NAN;
        let x0 = [0.0; 7];
        let opts = RunOptions {
            x0: &x0,
            divergence_limit: 1e10,
        };
        let mut accs = vec![MetricsAccumulator::default(); loops.len()];
        let mut results = Vec::new();
        let loops_of: Vec<&ClosedLoop> = loops.iter().collect();
        Lanes::new().simulate(&loops_of, &refs, &opts, &mut accs, &mut results);
        let e = results[0].as_ref().unwrap_err();
        assert!(e.message.contains("K"), "{}", e.message);
        assert!(results[1..].iter().all(|r| r.is_ok()));
    }
}
