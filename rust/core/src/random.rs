//! Random numbers shared by the sweeps, the terrain and the sensor models: uniforms from
//! ChaCha8 and normal variates through inverse CDFs (one uniform per draw, so a stream's use
//! is easy to reason about and reproduce).
//!
//! # Key scheme
//!
//! Every stream in the crate comes from [`stream`], keyed by a user seed, the [`Purpose`] of
//! its consumer and an index under that seed ([`StreamKey`]):
//!
//! | consumer | purpose | index |
//! |---|---|---|
//! | sweep sample `i`: its parameter draws | [`Purpose::SweepParameters`] | `i` |
//! | random terrain (`Profile::Random`) | [`Purpose::Terrain`] | 0; `i` for sweep sample `i` |
//! | altimeter noise, dropouts, outliers of a run | [`Purpose::Sensor`] | 0; `i` for sweep sample `i` |
//!
//! A sweep with seed `s` gives sample `i` the three streams `(s, purpose, i)`; with
//! `vary_terrain` off, its terrain keeps the profile's own key. The ChaCha8 key is the seed
//! and the purpose's tag (little-endian, the rest zero) and the ChaCha stream id is the index,
//! so distinct `(seed, purpose, index)` never share a stream: the terrain and the sensor noise
//! of the same seed are unrelated, and a sweep sample's numbers depend only on `(seed, i)`.

use std::f64::consts::SQRT_2;

use rand_chacha::rand_core::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// What a random stream is for; part of its key, so consumers never share numbers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Purpose {
    /// The parameter draws of one sweep sample.
    SweepParameters = 1,
    /// The components of random terrain.
    Terrain = 2,
    /// The altimeter's noise, dropouts and outliers over one run.
    Sensor = 3,
}

/// A user seed and an index under it (0 for a single run, the sample index in a sweep).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct StreamKey {
    pub seed: u64,
    pub index: u64,
}

impl From<u64> for StreamKey {
    fn from(seed: u64) -> Self {
        StreamKey { seed, index: 0 }
    }
}

/// The stream of `purpose` under `key` (see the module docs). The tags are part of every
/// stream: renumbering a [`Purpose`] changes all results.
pub fn stream(key: StreamKey, purpose: Purpose) -> ChaCha8Rng {
    let mut bytes = [0u8; 32];
    bytes[..8].copy_from_slice(&key.seed.to_le_bytes());
    bytes[8..16].copy_from_slice(&(purpose as u64).to_le_bytes());
    let mut rng = ChaCha8Rng::from_seed(bytes);
    rng.set_stream(key.index);
    rng
}

/// `ln sqrt(2 pi)`.
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;

/// Probabilities below this go through [`tail_offset`]: the Halley step of [`norm_ppf`]
/// multiplies by `exp(x^2 / 2)`, which overflows below about 1e-309.
const TINY: f64 = 1e-300;

pub(crate) fn norm_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / SQRT_2)
}

/// `ln R(x)` for `x >= 0`, with `R(x) = Q(x) / phi(x)` the Mills ratio of the upper tail
/// `Q(x) = 1 - Phi(x)`. Finite wherever `x` is (`Q` itself underflows beyond 38.5).
fn ln_mills(x: f64) -> f64 {
    if x < 5.0 {
        (0.5 * libm::erfc(x / SQRT_2)).ln() + 0.5 * x * x + LN_SQRT_2PI
    } else {
        // Laplace's continued fraction R = 1/(x + 1/(x + 2/(x + 3/(x + ...)))): 40 terms
        // reach full precision from x = 5 on (checked against scipy's erfcx).
        let mut f = x;
        for k in (1..=40).rev() {
            f = x + k as f64 / f;
        }
        -f.ln()
    }
}

/// `ln(Q(a + t) / Q(a))` for `a, t >= 0`, from the Mills ratio so that nothing underflows:
/// `phi(a + t) / phi(a) = exp(-t (a + t / 2))`.
fn ln_tail_ratio(a: f64, t: f64, ln_mills_a: f64) -> f64 {
    -t * (a + 0.5 * t) + ln_mills(a + t) - ln_mills_a
}

/// The offset `t` in `[0, width]` with `ln(Q(a + t) / Q(a)) = level`, for `a >= 0` and
/// `level` between that ratio at `width` and 0.
fn tail_offset(a: f64, width: f64, level: f64) -> f64 {
    if level >= 0.0 {
        return 0.0;
    }
    let ln_mills_a = ln_mills(a);
    // Without the Mills-ratio terms (which only lower it) the ratio is exp(-t (a + t/2)):
    // its root lies above the true one, and from above Newton on the concave ln Q descends
    // monotonically to the root, so iterating until it stops descending is safe.
    let s = (-2.0 * level).sqrt();
    let mut t = (s * s / (a + a.hypot(s))).min(width);
    for _ in 0..100 {
        let ln_mills_x = ln_mills(a + t);
        let g = -t * (a + 0.5 * t) + ln_mills_x - ln_mills_a;
        // d/dt ln Q(a + t) = -1 / R(a + t).
        let next = (t + (g - level) * ln_mills_x.exp()).max(0.0);
        // Also stops on NaN (a NaN probability).
        if next.partial_cmp(&t) != Some(std::cmp::Ordering::Less) {
            break;
        }
        t = next;
    }
    t
}

/// Inverse standard normal CDF: Acklam's rational approximation refined by one Halley step
/// on `erfc`, accurate to about 1e-15 relative; below [`TINY`], Newton on the log tail, and
/// above 1/2 by symmetry.
pub(crate) fn norm_ppf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    if p > 0.5 {
        // 1 - p is exact here; erfc is accurate relative to the smaller tail only.
        return -norm_ppf(1.0 - p);
    }
    if p < TINY {
        // Q(0) = 1/2, so Q(t) = p at ln(Q(t) / Q(0)) = ln 2p (2p is exact, even subnormal).
        return -tail_offset(0.0, f64::INFINITY, (2.0 * p).ln());
    }
    let low = 0.02425;
    let x = if p < low {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    };
    let e = norm_cdf(x) - p;
    let u = e * (2.0 * std::f64::consts::PI).sqrt() * (0.5 * x * x).exp();
    x - u / (1.0 + 0.5 * x * u)
}

/// The offset from `a` of quantile `u` of the standard normal restricted to `[a, b]`,
/// `0 <= a < b`, given `uc = 1 - u` as well (whichever of the two is below 1/2 must be exact).
fn upper_window(a: f64, b: f64, u: f64, uc: f64) -> f64 {
    if a == f64::INFINITY {
        // The window lies beyond f64 range in sigmas: all its mass at the near bound.
        return 0.0;
    }
    let width = b - a;
    let d = ln_tail_ratio(a, width, ln_mills(a));
    // Q(x) / Q(a) = 1 - u (1 - Q(b) / Q(a)) = uc + u Q(b) / Q(a), formed from the exact one.
    let level = if uc >= 0.5 {
        (u * d.exp_m1()).ln_1p()
    } else {
        (uc + u * d.exp()).ln()
    };
    tail_offset(a, width, level)
}

/// Quantile `u` in (0, 1) of Normal(`mean`, `sigma`) restricted to `[low, high]` (`sigma > 0`,
/// `low < high`, either may be infinite): finite and inside the window for every window, also
/// thousands of sigmas out. A window on one side of the mean is inverted through the ratio of
/// tail probabilities to its near bound (it never forms a probability that could underflow)
/// and the draw is that bound plus an offset, so even a window far out keeps its spread.
pub(crate) fn truncated_normal_ppf(u: f64, mean: f64, sigma: f64, low: f64, high: f64) -> f64 {
    let (a, b) = ((low - mean) / sigma, (high - mean) / sigma);
    let x = if a >= 0.0 {
        low + sigma * upper_window(a, b, u, 1.0 - u)
    } else if b <= 0.0 {
        // The mirror image: quantile 1 - u of the window [-b, -a], measured down from high.
        high - sigma * upper_window(-b, -a, 1.0 - u, u)
    } else {
        // Around the mean both CDF values are well away from 0; invert in the smaller tail.
        let (pa, pb) = (norm_cdf(a), norm_cdf(b));
        let p = pa + u * (pb - pa);
        let z = if p <= 0.5 {
            norm_ppf(p)
        } else {
            let (qa, qb) = (norm_cdf(-a), norm_cdf(-b));
            -norm_ppf(qb + (1.0 - u) * (qa - qb))
        };
        mean + sigma * z
    };
    // Rounding of the bounds in sigmas must not push a draw outside the window.
    x.clamp(low, high)
}

/// Uniform in the open interval (0, 1) from 53 random bits.
pub(crate) fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    ((rng.next_u64() >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64)
}

/// A standard normal draw.
pub(crate) fn normal(rng: &mut ChaCha8Rng) -> f64 {
    norm_ppf(uniform(rng))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_quantile_is_accurate() {
        for (p, z) in [
            (0.5, 0.0),
            (0.975, 1.959963984540054),
            (0.001, -3.090232306167813),
        ] {
            assert!((norm_ppf(p) - z).abs() < 1e-12, "{p}");
        }
    }

    /// scipy.special.ndtri; below 1e-308 the probabilities are subnormal.
    #[test]
    fn normal_quantile_is_accurate_in_the_far_tail() {
        for (p, z) in [
            (1e-290, -36.420731673207996),
            (1e-300, -37.0470962993612),
            (1e-310, -37.663060331949524),
            (1e-320, -38.26912534303265),
            (5e-324, -38.467405617144344),
        ] {
            let x = norm_ppf(p);
            assert!((x - z).abs() < 1e-13 * z.abs(), "{p}: {x} vs {z}");
        }
    }

    /// ln(sqrt(pi / 2) erfcx(x / sqrt 2)) from scipy, on both sides of the switch at 5.
    #[test]
    fn mills_ratio_is_accurate_in_both_forms() {
        for (x, r) in [
            (0.0, 0.22579135264472733),
            (1.0, -0.4220831118045908),
            (4.999, -1.6458733404669053),
            (5.0, -1.646059860784053),
            (10.0, -2.312346617307798),
            (30.0, -3.4023054231385244),
            (1e3, -6.907756278979637),
        ] {
            assert!(
                (ln_mills(x) - r).abs() < 5e-15,
                "{x}: {} vs {r}",
                ln_mills(x)
            );
        }
    }

    #[test]
    fn truncated_draws_are_finite_and_inside_every_window() {
        let inf = f64::INFINITY;
        let windows = [
            (37.7, 38.5),
            (38.0, 39.0),
            (40.0, inf),
            (-39.0, -38.0),
            (-1e3, -999.0),
            (-inf, -1e3),
            (1e8, 1e8 + 1.0),
            (1e300, inf),
            (-inf, inf),
            (-inf, 0.0),
            (0.0, inf),
            (-1e-300, 1e-300),
            (5.0, 5.0 + 1e-12),
            (-2.0, 30.0),
        ];
        for (a, b) in windows {
            for u in [
                1e-300,
                1e-16,
                1e-9,
                0.25,
                0.5,
                0.75,
                1.0 - 1e-9,
                1.0 - 1e-16,
            ] {
                let x = truncated_normal_ppf(u, 0.0, 1.0, a, b);
                assert!(x.is_finite() && a <= x && x <= b, "[{a}, {b}] at {u}: {x}");
            }
        }
    }

    #[test]
    fn a_far_window_keeps_its_exponential_spread() {
        // Beyond 40 sigma the truncated normal is a + Exp(1) / a to 1/a^2 relative.
        let a = 1e3;
        for u in [0.1, 0.5, 0.9] {
            let t = truncated_normal_ppf(u, 0.0, 1.0, a, f64::INFINITY) - a;
            let e = -(-u).ln_1p() / a;
            assert!((t - e).abs() < 10.0 / (a * a * a), "{u}: {t} vs {e}");
        }
        // The same window seen from a mean 1e9 sigmas away: the offset survives.
        let x = truncated_normal_ppf(0.5, -1e9, 1.0, 0.0, f64::INFINITY);
        assert!((x - 2f64.ln() / 1e9).abs() < 1e-22, "{x}");
    }

    #[test]
    fn truncated_quantile_is_monotone_across_its_branches() {
        for (a, b) in [(-3.0, 2.0), (0.0, 40.0), (-40.0, -1.0), (36.0, 40.0)] {
            let mut last = f64::NEG_INFINITY;
            for k in 1..1000 {
                let x = truncated_normal_ppf(k as f64 / 1000.0, 0.0, 1.0, a, b);
                assert!(x >= last, "[{a}, {b}] at {k}");
                last = x;
            }
        }
    }

    #[test]
    fn consumers_of_one_seed_get_unrelated_streams() {
        let purposes = [Purpose::SweepParameters, Purpose::Terrain, Purpose::Sensor];
        let first = |key: StreamKey, p: Purpose| {
            let mut rng = stream(key, p);
            (0..8).map(|_| normal(&mut rng)).collect::<Vec<_>>()
        };
        for seed in [0, 1, u64::MAX] {
            let mut seen = Vec::new();
            for &p in &purposes {
                for index in [0, 1, 2] {
                    seen.push(first(StreamKey { seed, index }, p));
                }
            }
            for i in 0..seen.len() {
                for j in 0..i {
                    assert_ne!(seen[i], seen[j], "seed {seed}: streams {i} and {j}");
                }
            }
        }
    }
}
