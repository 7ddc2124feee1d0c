//! One value per lane: `[f64; LANES]` with lane-wise arithmetic, compares and blends.
//!
//! Every operation is written as a plain loop over the lanes so that LLVM turns it into vector
//! instructions of whatever width the function it is inlined into was compiled for (see the
//! backends in [`super`]); each lane does exactly the IEEE operation the scalar code does.
//! There is deliberately no fused multiply-add: the scalar kernels have none either, and a
//! fused product would round differently.

use std::ops::{Add, Mul, Neg, Sub};

use super::LANES;
use crate::real::{reduced_sin_cos, Real, REDUCED_UP_TO};

// `V::larger` works on pairs of lanes.
const _: () = assert!(LANES % 2 == 0);

/// A value per lane, aligned for 512-bit loads.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub(crate) struct V(pub(crate) [f64; LANES]);

/// A flag per lane, all ones or all zeros in 64 bits: what a vector compare gives, so that
/// masks stay in vector registers (a `[bool; LANES]` would be packed to bytes and back).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub(crate) struct Mask([u64; LANES]);

impl Mask {
    #[inline(always)]
    pub(crate) fn splat(v: bool) -> Mask {
        Mask([if v { !0 } else { 0 }; LANES])
    }

    #[inline(always)]
    fn from_fn(f: impl Fn(usize) -> bool) -> Mask {
        Mask(std::array::from_fn(|l| if f(l) { !0 } else { 0 }))
    }

    #[inline(always)]
    pub(crate) fn get(self, lane: usize) -> bool {
        self.0[lane] != 0
    }

    #[inline(always)]
    pub(crate) fn set(&mut self, lane: usize, v: bool) {
        self.0[lane] = if v { !0 } else { 0 };
    }

    #[inline(always)]
    pub(crate) fn and(self, b: Mask) -> Mask {
        let mut r = self;
        for l in 0..LANES {
            r.0[l] &= b.0[l];
        }
        r
    }

    /// `self` and not `b`.
    #[inline(always)]
    pub(crate) fn and_not(self, b: Mask) -> Mask {
        let mut r = self;
        for l in 0..LANES {
            r.0[l] &= !b.0[l];
        }
        r
    }

    #[inline(always)]
    pub(crate) fn or(self, b: Mask) -> Mask {
        let mut r = self;
        for l in 0..LANES {
            r.0[l] |= b.0[l];
        }
        r
    }

    #[inline(always)]
    pub(crate) fn not(self) -> Mask {
        let mut r = self;
        for v in &mut r.0 {
            *v = !*v;
        }
        r
    }

    #[inline(always)]
    pub(crate) fn any(self) -> bool {
        self.0.iter().fold(0, |acc, &v| acc | v) != 0
    }
}

/// Lanes `OFF..OFF + W` of a [`V`]: a product over a part of the lanes at a time keeps its
/// running sums in registers where those of all lanes would spill (`by_parts!`).
#[derive(Clone, Copy)]
pub(crate) struct Part<const OFF: usize, const W: usize>;

impl<const OFF: usize, const W: usize> Part<OFF, W> {
    const IN_BOUNDS: () = assert!(OFF + W <= LANES && W > 0);

    /// The part's lanes of `v`, as a value (one vector register for the backend's own part
    /// width on x86).
    #[inline(always)]
    pub(crate) fn get(self, v: &V) -> [f64; W] {
        let () = Self::IN_BOUNDS;
        std::array::from_fn(|l| v.0[OFF + l])
    }

    /// Set the part's lanes of `v` to `r`.
    #[inline(always)]
    pub(crate) fn put(self, v: &mut V, r: [f64; W]) {
        let () = Self::IN_BOUNDS;
        for (l, x) in r.into_iter().enumerate() {
            v.0[OFF + l] = x;
        }
    }
}

/// A coefficient of a product in lanes: a lane's own ([`V`]) or shared by every lane (`f64`).
pub(crate) trait Coefficient: Copy {
    /// Its value on the lanes of `part`.
    fn on<const OFF: usize, const W: usize>(&self, part: Part<OFF, W>) -> [f64; W];
}

impl Coefficient for V {
    #[inline(always)]
    fn on<const OFF: usize, const W: usize>(&self, part: Part<OFF, W>) -> [f64; W] {
        part.get(self)
    }
}

impl Coefficient for f64 {
    #[inline(always)]
    fn on<const OFF: usize, const W: usize>(&self, _: Part<OFF, W>) -> [f64; W] {
        [*self; W]
    }
}

impl Default for V {
    fn default() -> V {
        V::splat(0.0)
    }
}

impl V {
    #[inline(always)]
    pub(crate) fn splat(v: f64) -> V {
        V([v; LANES])
    }

    #[inline(always)]
    pub(crate) fn abs(self) -> V {
        let mut r = self;
        for v in &mut r.0 {
            *v = v.abs();
        }
        r
    }

    /// The lane-wise running maximum of [`crate::metrics`]: `b` where `b > self`, else
    /// `self` (so a NaN `b` keeps `self`).
    #[inline(always)]
    pub(crate) fn larger(self, b: V) -> V {
        // x86's `maxpd(b, self)` is exactly this, NaN and signed zeros included. The generic
        // select below is the same value, but where the result goes back to where `self` was
        // loaded from (every running maximum) LLVM turns it into a masked store, which is slow
        // on AMD and stalls the next step's load of the value.
        #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
        {
            use std::arch::x86_64::{_mm_loadu_pd, _mm_max_pd, _mm_storeu_pd};
            let mut r = self;
            for l in (0..LANES).step_by(2) {
                // SAFETY: the build has SSE2 (the `cfg`), and `l + 1 < LANES`.
                unsafe {
                    let (pb, ps) = (b.0.as_ptr().add(l), self.0.as_ptr().add(l));
                    _mm_storeu_pd(
                        r.0.as_mut_ptr().add(l),
                        _mm_max_pd(_mm_loadu_pd(pb), _mm_loadu_pd(ps)),
                    );
                }
            }
            r
        }
        #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
        V(std::array::from_fn(|l| {
            if b.0[l] > self.0[l] {
                b.0[l]
            } else {
                self.0[l]
            }
        }))
    }

    #[inline(always)]
    pub(crate) fn gt(self, b: V) -> Mask {
        Mask::from_fn(|l| self.0[l] > b.0[l])
    }

    #[inline(always)]
    pub(crate) fn ge(self, b: V) -> Mask {
        Mask::from_fn(|l| self.0[l] >= b.0[l])
    }

    #[inline(always)]
    pub(crate) fn lt(self, b: V) -> Mask {
        Mask::from_fn(|l| self.0[l] < b.0[l])
    }

    /// Lanes where `self != b` (true for NaN).
    #[inline(always)]
    pub(crate) fn ne(self, b: V) -> Mask {
        Mask::from_fn(|l| self.0[l] != b.0[l])
    }

    /// `f64::clamp` lane-wise (a NaN stays NaN).
    #[inline(always)]
    pub(crate) fn clamp(self, lo: V, hi: V) -> V {
        V(std::array::from_fn(|l| {
            let mut x = self.0[l];
            if x < lo.0[l] {
                x = lo.0[l];
            }
            if x > hi.0[l] {
                x = hi.0[l];
            }
            x
        }))
    }

    /// `f64::max(self, v)` lane-wise for a number `v` (not NaN): `v` for a NaN lane.
    #[inline(always)]
    pub(crate) fn at_least(self, v: f64) -> V {
        V(std::array::from_fn(|l| {
            if self.0[l] > v {
                self.0[l]
            } else {
                v
            }
        }))
    }

    /// `a` in the lanes of `mask`, `b` elsewhere.
    #[inline(always)]
    pub(crate) fn select(mask: Mask, a: V, b: V) -> V {
        V(std::array::from_fn(|l| {
            if mask.get(l) {
                a.0[l]
            } else {
                b.0[l]
            }
        }))
    }

    /// Lanes whose `|self| <= limit` (false for NaN).
    #[inline(always)]
    pub(crate) fn within(self, limit: f64) -> Mask {
        Mask::from_fn(|l| self.0[l].abs() <= limit)
    }
}

impl Add for V {
    type Output = V;
    #[inline(always)]
    fn add(self, b: V) -> V {
        let mut r = self;
        for l in 0..LANES {
            r.0[l] += b.0[l];
        }
        r
    }
}

impl Sub for V {
    type Output = V;
    #[inline(always)]
    fn sub(self, b: V) -> V {
        let mut r = self;
        for l in 0..LANES {
            r.0[l] -= b.0[l];
        }
        r
    }
}

impl Mul for V {
    type Output = V;
    #[inline(always)]
    fn mul(self, b: V) -> V {
        let mut r = self;
        for l in 0..LANES {
            r.0[l] *= b.0[l];
        }
        r
    }
}

/// A lane-wise product with a value shared by every lane (a reference, a constant).
impl Mul<f64> for V {
    type Output = V;
    #[inline(always)]
    fn mul(self, b: f64) -> V {
        let mut r = self;
        for v in &mut r.0 {
            *v *= b;
        }
        r
    }
}

impl Neg for V {
    type Output = V;
    #[inline(always)]
    fn neg(self) -> V {
        let mut r = self;
        for v in &mut r.0 {
            *v = -*v;
        }
        r
    }
}

/// A truth model's derivative in lanes ([`crate::real`]).
impl Real for V {
    #[inline(always)]
    fn abs(self) -> V {
        V::abs(self)
    }

    /// [`crate::real::sin_cos`] lane by lane: its branch-free reduction in every lane (a loop
    /// LLVM vectorises), then the standard library's in the rare lane beyond it.
    #[inline(always)]
    fn sin_cos(self) -> (V, V) {
        let mut s = V::splat(0.0);
        let mut c = V::splat(0.0);
        for l in 0..LANES {
            (s.0[l], c.0[l]) = reduced_sin_cos(self.0[l]);
        }
        let beyond = self.within(REDUCED_UP_TO).not();
        if beyond.any() {
            for l in (0..LANES).filter(|&l| beyond.get(l)) {
                (s.0[l], c.0[l]) = self.0[l].sin_cos();
            }
        }
        (s, c)
    }
}
