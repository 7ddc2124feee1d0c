//! The numbers a truth model's derivative computes with: one `f64`, or one per lane of a
//! lane-batched run ([`crate::lanes`]). The operations are the same IEEE ones either way, so
//! a lane's derivative is the scalar one to the bit.
//!
//! That includes the sine and cosine, which is why they are this module's own
//! ([`sin_cos`]) rather than the C library's: there is no vector `sin` to match the
//! library's bits, and one written here is the same function in both.

use std::f64::consts::FRAC_2_PI;
use std::ops::{Add, Mul, Neg, Sub};

/// A real number of a truth model: `f64`, or one `f64` per lane.
pub(crate) trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Neg<Output = Self>
{
    /// `|self|`.
    fn abs(self) -> Self;
    /// `(sin self, cos self)` as [`sin_cos`] gives them.
    fn sin_cos(self) -> (Self, Self);
}

impl Real for f64 {
    #[inline(always)]
    fn abs(self) -> f64 {
        f64::abs(self)
    }

    #[inline(always)]
    fn sin_cos(self) -> (f64, f64) {
        sin_cos(self)
    }
}

/// Beyond this `|x|` [`sin_cos`] is the standard library's: the reduction below keeps its
/// accuracy for `|x| < 2^20 pi / 2`, and no pitch angle of a run that has not diverged
/// comes near.
pub(crate) const REDUCED_UP_TO: f64 = 1e5;

/// `(sin x, cos x)`: for `|x| <= 1e5` a branch-free reduction and series, at most 2 ulps
/// from the standard library's (the C library's; 2.0 is the worst the tests see, on 800,000
/// points, and 240 million random points gave no worse); the standard library's beyond, and
/// for NaN and the infinities.
#[inline]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() <= REDUCED_UP_TO {
        reduced_sin_cos(x)
    } else {
        x.sin_cos()
    }
}

/// `1.5 * 2^52`: added to a number below `2^51` in magnitude it rounds it to an integer
/// (to nearest, ties to even), held in the low bits of the sum's mantissa.
const ROUND: f64 = 6755399441055744.0;

/// `pi / 2` in three parts: the first two of 33 significant bits, so that their products with
/// a quadrant count below `2^20` are exact (Cody and Waite's reduction).
const PIO2_1: f64 = f64::from_bits(0x3FF9_21FB_5440_0000);
const PIO2_2: f64 = f64::from_bits(0x3DD0_B461_1A60_0000);
const PIO2_3: f64 = f64::from_bits(0x3BA3_198A_2E03_7073);

/// The branch-free part of [`sin_cos`], for `|x| <= 1e5`: `x = k pi / 2 + r` with
/// `|r| <= pi / 4` (about), the Taylor series of `sin r` to `r^17` and of `cos r` to `r^16`
/// (their first terms left out are below `1e-19` and `2.1e-18` there, 0.02 ulp of `cos`),
/// and the quadrant `k mod 4` as swaps and sign changes. Only additions, multiplications,
/// bit masks and selects: the lanes' form vectorises it.
#[inline(always)]
pub(crate) fn reduced_sin_cos(x: f64) -> (f64, f64) {
    let t = x * FRAC_2_PI + ROUND;
    // The low bits of `t` are those of `k + 2^51`, and `2^51` is a multiple of 4.
    let quadrant = t.to_bits() & 3;
    let k = t - ROUND;
    let r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3;
    let r2 = r * r;
    const S: [f64; 8] = [
        -1.0 / 6.0,
        1.0 / 120.0,
        -1.0 / 5040.0,
        1.0 / 362880.0,
        -1.0 / 39916800.0,
        1.0 / 6227020800.0,
        -1.0 / 1307674368000.0,
        1.0 / 355687428096000.0,
    ];
    const C: [f64; 8] = [
        -1.0 / 2.0,
        1.0 / 24.0,
        -1.0 / 720.0,
        1.0 / 40320.0,
        -1.0 / 3628800.0,
        1.0 / 479001600.0,
        -1.0 / 87178291200.0,
        1.0 / 20922789888000.0,
    ];
    let mut ps = S[7];
    let mut pc = C[7];
    for i in (0..7).rev() {
        ps = ps * r2 + S[i];
        pc = pc * r2 + C[i];
    }
    // `sin r` has the sign of `r` (`|r| < pi / 2`), `-0.0` too, which the sum would drop.
    let s = (r + r * r2 * ps).copysign(r);
    let c = 1.0 + r2 * pc;
    let (s, c) = if quadrant & 1 == 0 { (s, c) } else { (c, s) };
    let s = if quadrant & 2 == 0 { s } else { -s };
    let c = if (quadrant + 1) & 2 == 0 { c } else { -c };
    (s, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::uniform;
    use rand_chacha::rand_core::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// How many units in the last place of `b` `a` is from it.
    fn ulps(a: f64, b: f64) -> f64 {
        let ulp = f64::from_bits(b.abs().to_bits() + 1) - b.abs();
        (a - b).abs() / ulp
    }

    #[test]
    fn sin_cos_is_within_two_ulps_of_the_standard_library() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut worst = [0.0f64; 2];
        for &range in &[1e-8, 1e-3, 0.5, 1.0, 3.2, 10.0, 1e3, 1e5] {
            for _ in 0..100_000 {
                let x = range * (2.0 * uniform(&mut rng) - 1.0);
                let (s, c) = sin_cos(x);
                let (s0, c0) = x.sin_cos();
                worst[0] = worst[0].max(ulps(s, s0));
                worst[1] = worst[1].max(ulps(c, c0));
            }
        }
        assert!(worst[0] <= 2.0 && worst[1] <= 2.0, "{worst:?}");
    }

    #[test]
    fn sin_cos_keeps_the_special_values() {
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        let (s, c) = sin_cos(-0.0);
        assert!(s == 0.0 && s.is_sign_negative() && c == 1.0);
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (s, c) = sin_cos(x);
            assert!(s.is_nan() && c.is_nan(), "{x}");
        }
        // Beyond the reduction, the standard library's.
        assert_eq!(sin_cos(1e6), 1e6f64.sin_cos());
        // Tiny arguments: sin x = x.
        assert_eq!(sin_cos(1e-300).0, 1e-300);
        // Quadrants: the signs follow the angle.
        for k in -8..8 {
            let x = k as f64 * std::f64::consts::FRAC_PI_2 + 0.3;
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            assert_eq!((s.signum(), c.signum()), (s0.signum(), c0.signum()), "{k}");
        }
    }
}
