//! Seabed profiles: the depth of the bottom `h(x)` (m, positive down) against along-track
//! distance `x` (m), as a polyline with strictly increasing `x`, flat beyond its ends.
//!
//! Slope angles are those of the pitch that aligns with them (NED, positive nose up): a
//! positive angle is a bottom that rises ahead (depth decreasing with `x`), the case of the
//! paper's +15 degree slope whose depth reference ramps up at `-u0 sin 15 deg`.

use std::f64::consts::{FRAC_PI_2, PI};

use crate::error::CoreError;
use crate::random::{stream, uniform, Purpose, StreamKey};

/// Sinusoids summed by [`Profile::Random`].
const RANDOM_COMPONENTS: usize = 64;

/// Most points a generated profile may have (16 bytes each).
pub const MAX_POINTS: usize = 4_000_000;

/// How a seabed is generated over the along-track range a run needs.
#[derive(Clone, Debug, PartialEq)]
pub enum Profile {
    Flat {
        depth: f64,
    },
    /// Flat at `depth` until `start`, then a constant slope of `angle` (rad, > 0 rises).
    Slope {
        depth: f64,
        angle: f64,
        start: f64,
    },
    /// Flat at `depth`, rising by `height` (m, > 0 rises) over `width` (m) from `at`.
    Step {
        depth: f64,
        height: f64,
        at: f64,
        width: f64,
    },
    /// `depth + amplitude sin(2 pi x / wavelength + phase)`.
    Sinusoid {
        depth: f64,
        amplitude: f64,
        wavelength: f64,
        phase: f64,
    },
    /// Band-limited random terrain: a sum of sinusoids with wavelengths uniform in
    /// `[wavelength_min, wavelength_max]` and uniform phases, scaled to the RMS height `rms`,
    /// drawn from the [`Purpose::Terrain`] stream of `seed`.
    Random {
        depth: f64,
        rms: f64,
        wavelength_min: f64,
        wavelength_max: f64,
        seed: StreamKey,
    },
    /// A user's sampled profile (strictly increasing `x`).
    Sampled {
        x: Vec<f64>,
        depth: Vec<f64>,
    },
}

impl Profile {
    pub fn validate(&self) -> Result<(), CoreError> {
        let finite = |name: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(CoreError::bottom(format!(
                    "seabed {name} must be finite, got {v}"
                )))
            }
        };
        match self {
            Profile::Flat { depth } => finite("depth", *depth),
            Profile::Slope {
                depth,
                angle,
                start,
            } => {
                finite("depth", *depth)?;
                finite("start", *start)?;
                if angle.is_nan() || angle.abs() >= 80f64.to_radians() {
                    return Err(CoreError::bottom(format!(
                        "seabed slope must be within +/-80 degrees, got {} degrees",
                        angle.to_degrees()
                    )));
                }
                Ok(())
            }
            Profile::Step {
                depth,
                height,
                at,
                width,
            } => {
                finite("depth", *depth)?;
                finite("height", *height)?;
                finite("step position", *at)?;
                if !(width.is_finite() && *width > 0.0) {
                    return Err(CoreError::bottom(format!(
                        "step width must be positive (a vertical cliff is not a function of x), got {width}"
                    )));
                }
                Ok(())
            }
            Profile::Sinusoid {
                depth,
                amplitude,
                wavelength,
                phase,
            } => {
                finite("depth", *depth)?;
                finite("amplitude", *amplitude)?;
                finite("phase", *phase)?;
                positive("wavelength", *wavelength)
            }
            Profile::Random {
                depth,
                rms,
                wavelength_min,
                wavelength_max,
                ..
            } => {
                finite("depth", *depth)?;
                if !(rms.is_finite() && *rms >= 0.0) {
                    return Err(CoreError::bottom(format!(
                        "terrain RMS height must be >= 0, got {rms}"
                    )));
                }
                positive("wavelength_min", *wavelength_min)?;
                if !(wavelength_max.is_finite() && wavelength_max >= wavelength_min) {
                    return Err(CoreError::bottom(format!(
                        "wavelength_max ({wavelength_max}) must be finite and >= wavelength_min ({wavelength_min})"
                    )));
                }
                Ok(())
            }
            Profile::Sampled { x, depth } => check_points(x, depth),
        }
    }

    /// The same profile with another terrain key (only random terrain has one).
    pub fn with_seed(&self, seed: StreamKey) -> Profile {
        match self {
            Profile::Random {
                depth,
                rms,
                wavelength_min,
                wavelength_max,
                ..
            } => Profile::Random {
                depth: *depth,
                rms: *rms,
                wavelength_min: *wavelength_min,
                wavelength_max: *wavelength_max,
                seed,
            },
            other => other.clone(),
        }
    }
}

fn positive(name: &str, v: f64) -> Result<(), CoreError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(CoreError::bottom(format!(
            "seabed {name} must be positive, got {v}"
        )))
    }
}

fn check_points(x: &[f64], depth: &[f64]) -> Result<(), CoreError> {
    if x.len() != depth.len() || x.len() < 2 {
        return Err(CoreError::bottom(format!(
            "a sampled seabed needs at least 2 points and as many depths as x values (got {} x, {} depths)",
            x.len(),
            depth.len()
        )));
    }
    if let Some(i) = x.iter().chain(depth).position(|v| !v.is_finite()) {
        let (what, at) = if i < x.len() {
            ("x", i)
        } else {
            ("depth", i - x.len())
        };
        return Err(CoreError::bottom(format!(
            "seabed {what}[{at}] is NaN or infinite; pass finite values"
        )));
    }
    if let Some(i) = x.windows(2).position(|w| w[1] <= w[0]) {
        return Err(CoreError::bottom(format!(
            "seabed x must be strictly increasing: x[{}] = {} follows x[{i}] = {}",
            i + 1,
            x[i + 1],
            x[i]
        )));
    }
    Ok(())
}

/// A seabed polyline.
#[derive(Clone, Debug, PartialEq)]
pub struct Seabed {
    x: Vec<f64>,
    h: Vec<f64>,
}

impl Seabed {
    /// Generate `profile` over `[x_min, x_max]` (a sampled profile keeps its own points).
    pub fn new(profile: &Profile, x_min: f64, x_max: f64) -> Result<Seabed, CoreError> {
        profile.validate()?;
        if !(x_min.is_finite() && x_max.is_finite() && x_max > x_min) {
            return Err(CoreError::bottom(format!(
                "seabed range [{x_min}, {x_max}] must be finite and non-empty"
            )));
        }
        let mut pts: Vec<(f64, f64)> = Vec::new();
        // Intervals of a uniform grid of about `spacing` over the range, within the cap.
        let intervals = |spacing: f64| -> Result<usize, CoreError> {
            let n = ((x_max - x_min) / spacing).ceil().max(1.0);
            if n >= MAX_POINTS as f64 {
                return Err(CoreError::bottom(format!(
                    "the seabed over [{x_min:.3e}, {x_max:.3e}] m at {spacing:.3e} m spacing would need \
                     {n:.3e} points (limit {MAX_POINTS}); use longer wavelengths or a shorter run"
                )));
            }
            Ok(n as usize)
        };
        let grid = |n: usize, i: usize| x_min + (x_max - x_min) * i as f64 / n as f64;
        match profile {
            Profile::Flat { depth } => pts.extend([(x_min, *depth), (x_max, *depth)]),
            Profile::Slope {
                depth,
                angle,
                start,
            } => {
                let at = |x: f64| depth - angle.tan() * (x - start).max(0.0);
                pts.extend([(x_min, at(x_min)), (*start, *depth), (x_max, at(x_max))]);
            }
            Profile::Step {
                depth,
                height,
                at,
                width,
            } => {
                let f = |x: f64| depth - height * ((x - at) / width).clamp(0.0, 1.0);
                for x in [x_min, *at, at + width, x_max] {
                    pts.push((x, f(x)));
                }
            }
            Profile::Sinusoid {
                depth,
                amplitude,
                wavelength,
                phase,
            } => {
                let k = 2.0 * std::f64::consts::PI / wavelength;
                let n = intervals(wavelength / 64.0)?;
                pts.extend((0..=n).map(|i| {
                    let x = grid(n, i);
                    (x, depth + amplitude * (k * x + phase).sin())
                }));
            }
            Profile::Random {
                depth,
                rms,
                wavelength_min,
                wavelength_max,
                seed,
            } => {
                let mut rng = stream(*seed, Purpose::Terrain);
                let comps: Vec<(f64, f64)> = (0..RANDOM_COMPONENTS)
                    .map(|_| {
                        let lambda =
                            wavelength_min + (wavelength_max - wavelength_min) * uniform(&mut rng);
                        let phase = 2.0 * std::f64::consts::PI * uniform(&mut rng);
                        (2.0 * std::f64::consts::PI / lambda, phase)
                    })
                    .collect();
                // Each unit sinusoid has mean square 1/2, so the sum's RMS is `a sqrt(N / 2)`.
                let a = rms * (2.0 / RANDOM_COMPONENTS as f64).sqrt();
                let n = intervals(wavelength_min / 16.0)?;
                let dx = (x_max - x_min) / n as f64;
                // Each sinusoid advances by a rotation on the uniform grid: one sin/cos per
                // component instead of one per point (the rounding drift grows with the number
                // of points: about 1e-13 m at 10^4, 1e-10 m at the 4 M limit).
                let mut phasors: Vec<[f64; 4]> = comps
                    .iter()
                    .map(|&(k, p)| {
                        let (s, c) = (k * x_min + p).sin_cos();
                        let (sr, cr) = (k * dx).sin_cos();
                        [s, c, sr, cr]
                    })
                    .collect();
                pts.extend((0..=n).map(|i| {
                    let mut sum = 0.0;
                    for ph in phasors.iter_mut() {
                        let [s, c, sr, cr] = *ph;
                        sum += s;
                        *ph = [s * cr + c * sr, c * cr - s * sr, sr, cr];
                    }
                    (grid(n, i), depth + a * sum)
                }));
            }
            Profile::Sampled { x, depth } => {
                return Ok(Seabed {
                    x: x.clone(),
                    h: depth.clone(),
                })
            }
        }
        // Break points outside the range or coinciding with its ends are dropped.
        let mut seabed = Seabed {
            x: Vec::with_capacity(pts.len()),
            h: Vec::with_capacity(pts.len()),
        };
        for (x, h) in pts {
            if x >= x_min && x <= x_max && seabed.x.last().is_none_or(|&l| x > l) {
                seabed.x.push(x);
                seabed.h.push(h);
            }
        }
        Ok(seabed)
    }

    /// Whether `x` is inside the polyline's range (beyond it the bottom is taken as flat).
    pub fn covers(&self, x: f64) -> bool {
        x >= self.x[0] && x <= self.x[self.x.len() - 1]
    }

    pub fn points(&self) -> (&[f64], &[f64]) {
        (&self.x, &self.h)
    }

    /// Index `i` of the segment `[x_i, x_{i+1}]` holding `x` (clamped to the ends).
    fn segment(&self, x: f64) -> usize {
        self.x
            .partition_point(|&xi| xi <= x)
            .saturating_sub(1)
            .min(self.x.len() - 2)
    }

    /// Bottom depth at `x` (flat beyond the ends).
    pub fn depth(&self, x: f64) -> f64 {
        let n = self.x.len();
        if x <= self.x[0] {
            return self.h[0];
        }
        if x >= self.x[n - 1] {
            return self.h[n - 1];
        }
        let i = self.segment(x);
        let t = (x - self.x[i]) / (self.x[i + 1] - self.x[i]);
        self.h[i] + t * (self.h[i + 1] - self.h[i])
    }

    /// Slope angle of the bottom at `x` (rad, > 0 where it rises ahead).
    pub fn angle(&self, x: f64) -> f64 {
        let n = self.x.len();
        if x < self.x[0] || x >= self.x[n - 1] {
            return 0.0;
        }
        let i = self.segment(x);
        (-(self.h[i + 1] - self.h[i]) / (self.x[i + 1] - self.x[i])).atan()
    }

    /// Range of the nearest point of the bottom inside the beam cone from `(px, pz)` whose
    /// axis makes angle `axis` with the downward vertical (> 0 forward) and whose half-width
    /// is `half_width` (both rad, `half_width` below 90 degrees), if it is within `range_max`.
    ///
    /// The nearest point is what an altimeter's first echo measures, and it is never hidden
    /// behind another part of the bottom (anything in front of it would be nearer).
    pub fn first_return(
        &self,
        px: f64,
        pz: f64,
        axis: f64,
        half_width: f64,
        range_max: f64,
    ) -> Option<f64> {
        // A pitch far beyond the linear range can turn the axis past the horizontal.
        let axis = (axis + PI).rem_euclid(2.0 * PI) - PI;
        let (lo_angle, hi_angle) = (axis - half_width, axis + half_width);
        // Inside the cone: angle >= lo (cross(v, d_lo) >= 0) and angle <= hi (cross(d_hi, v) >= 0).
        let (dl, dh) = (
            (lo_angle.sin(), lo_angle.cos()),
            (hi_angle.sin(), hi_angle.cos()),
        );
        let f_lo = |v: (f64, f64)| v.0 * dl.1 - v.1 * dl.0;
        let f_hi = |v: (f64, f64)| dh.0 * v.1 - dh.1 * v.0;
        // Horizontal extent of the cone out to range_max (its edge can pass the horizontal).
        let reach = |a: f64| range_max * a.clamp(-FRAC_PI_2, FRAC_PI_2).sin();
        let x_lo = px + reach(lo_angle).min(0.0);
        let x_hi = px + reach(hi_angle).max(0.0);
        let mut best = f64::INFINITY;
        let mut visit = |a: (f64, f64), b: (f64, f64)| {
            let a = (a.0 - px, a.1 - pz);
            let d = (b.0 - px - a.0, b.1 - pz - a.1);
            let (mut t0, mut t1) = (0.0f64, 1.0f64);
            for f in [&f_lo as &dyn Fn((f64, f64)) -> f64, &f_hi] {
                // f is linear along the segment: f(t) = f(a) + t (f(a + d) - f(a)).
                let (fa, fd) = (f(a), f((a.0 + d.0, a.1 + d.1)) - f(a));
                if fd == 0.0 {
                    if fa < 0.0 {
                        return;
                    }
                } else if fd > 0.0 {
                    t0 = t0.max(-fa / fd);
                } else {
                    t1 = t1.min(-fa / fd);
                }
            }
            if t0 > t1 {
                return;
            }
            let dd = d.0 * d.0 + d.1 * d.1;
            let t = if dd > 0.0 {
                (-(a.0 * d.0 + a.1 * d.1) / dd).clamp(t0, t1)
            } else {
                t0
            };
            let q = (a.0 + t * d.0, a.1 + t * d.1);
            best = best.min(q.0.hypot(q.1));
        };
        let n = self.x.len();
        if x_lo < self.x[0] {
            visit((x_lo, self.h[0]), (self.x[0], self.h[0]));
        }
        let (first, last) = (self.segment(x_lo), self.segment(x_hi));
        for i in first..=last {
            visit((self.x[i], self.h[i]), (self.x[i + 1], self.h[i + 1]));
        }
        if x_hi > self.x[n - 1] {
            visit((self.x[n - 1], self.h[n - 1]), (x_hi, self.h[n - 1]));
        }
        (best <= range_max).then_some(best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_depth_and_angle() {
        let angle = 15f64.to_radians();
        let s = Seabed::new(
            &Profile::Slope {
                depth: 20.0,
                angle,
                start: 10.0,
            },
            -5.0,
            100.0,
        )
        .unwrap();
        assert_eq!(s.depth(0.0), 20.0);
        assert!((s.depth(30.0) - (20.0 - 20.0 * angle.tan())).abs() < 1e-12);
        assert!((s.angle(30.0) - angle).abs() < 1e-12);
        assert_eq!(s.angle(5.0), 0.0);
    }

    #[test]
    fn first_return_on_flat_bottom_is_the_altitude_within_the_cone() {
        let s = Seabed::new(&Profile::Flat { depth: 10.0 }, 0.0, 50.0).unwrap();
        let hw = 5f64.to_radians();
        // Vertical below is inside the cone: the echo is the altitude.
        let r = s
            .first_return(20.0, 8.0, 3f64.to_radians(), hw, 30.0)
            .unwrap();
        assert!((r - 2.0).abs() < 1e-12);
        // Axis tilted 20 degrees: the nearest echo is along the cone edge at 15 degrees.
        let r = s
            .first_return(20.0, 8.0, 20f64.to_radians(), hw, 30.0)
            .unwrap();
        assert!((r - 2.0 / 15f64.to_radians().cos()).abs() < 1e-12);
        assert!(s.first_return(20.0, 8.0, 0.0, hw, 1.5).is_none());
    }

    #[test]
    fn first_return_sees_a_cliff_ahead_with_a_forward_beam() {
        let s = Seabed::new(
            &Profile::Step {
                depth: 10.0,
                height: 3.0,
                at: 5.0,
                width: 0.1,
            },
            0.0,
            50.0,
        )
        .unwrap();
        let hw = 3f64.to_radians();
        let down = s.first_return(0.0, 8.0, 0.0, hw, 30.0).unwrap();
        let fwd = s
            .first_return(0.0, 8.0, 60f64.to_radians(), hw, 30.0)
            .unwrap();
        assert!((down - 2.0).abs() < 1e-12);
        assert!(fwd < 4.0 / 60f64.to_radians().cos(), "{fwd}");
    }

    #[test]
    fn bad_profiles_are_rejected() {
        let bad = Profile::Sampled {
            x: vec![0.0, 1.0, 1.0],
            depth: vec![1.0, 2.0, 3.0],
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .message
            .contains("strictly increasing"));
        let nan = Profile::Sampled {
            x: vec![0.0, 1.0],
            depth: vec![1.0, f64::NAN],
        };
        assert!(nan.validate().unwrap_err().message.contains("depth[1]"));
    }

    #[test]
    fn random_terrain_recurrence_matches_the_analytic_sum() {
        let p = Profile::Random {
            depth: 30.0,
            rms: 0.5,
            wavelength_min: 5.0,
            wavelength_max: 50.0,
            seed: 7.into(),
        };
        let s = Seabed::new(&p, -50.0, 5000.0).unwrap();
        let mut rng = stream(7.into(), Purpose::Terrain);
        let comps: Vec<(f64, f64)> = (0..RANDOM_COMPONENTS)
            .map(|_| {
                let lambda = 5.0 + 45.0 * uniform(&mut rng);
                (
                    2.0 * std::f64::consts::PI / lambda,
                    2.0 * std::f64::consts::PI * uniform(&mut rng),
                )
            })
            .collect();
        let a = 0.5 * (2.0 / RANDOM_COMPONENTS as f64).sqrt();
        let (x, h) = s.points();
        let worst = x.iter().zip(h).fold(0.0f64, |w, (&x, &h)| {
            let exact = 30.0 + a * comps.iter().map(|(k, p)| (k * x + p).sin()).sum::<f64>();
            w.max((h - exact).abs())
        });
        assert!(worst < 1e-9, "{worst}");
    }

    #[test]
    fn random_terrain_is_deterministic_with_the_requested_rms() {
        let p = Profile::Random {
            depth: 30.0,
            rms: 0.5,
            wavelength_min: 5.0,
            wavelength_max: 50.0,
            seed: 7.into(),
        };
        let a = Seabed::new(&p, 0.0, 5000.0).unwrap();
        assert_eq!(a, Seabed::new(&p, 0.0, 5000.0).unwrap());
        assert_ne!(a, Seabed::new(&p.with_seed(8.into()), 0.0, 5000.0).unwrap());
        let (_, h) = a.points();
        let rms = (h.iter().map(|v| (v - 30.0).powi(2)).sum::<f64>() / h.len() as f64).sqrt();
        assert!((rms - 0.5).abs() < 0.1, "{rms}");
    }
}
