//! The altimeter: one or more narrow acoustic beams fixed to the body, each returning the
//! range of the first echo inside its cone, with range limits, noise, dropouts and multipath
//! outliers drawn from a seeded stream.
//!
//! Frames (the package's convention): NED, `x` forward along track, `z` down, pitch `theta`
//! positive nose up. Beam tilts are measured from the body's downward axis, positive forward.
//! A nose-up rotation turns the body's down axis forward, so a beam's axis in the world is
//! `tilt + theta` from the vertical, positive forward ([`beam_axis`]): over a bottom rising
//! at angle `alpha` with `theta = alpha`, a zero-tilt beam looks along the bottom's normal.

use rand_chacha::ChaCha8Rng;

use super::seabed::Seabed;
use crate::error::CoreError;
use crate::random::{normal, uniform};

/// Tilts and half-widths are limited so that every beam looks downward.
const MAX_LOOK_ANGLE: f64 = 80.0 * std::f64::consts::PI / 180.0;

/// World angle from the downward vertical (rad, > 0 forward) of the axis of a beam tilted
/// `tilt` from the body's down axis (rad, > 0 forward) at pitch `pitch` (rad, > 0 nose up).
///
/// The one definition of the beam geometry: the echoes carry this axis, and the estimator's
/// measurement model and the echo log use it from there.
pub fn beam_axis(tilt: f64, pitch: f64) -> f64 {
    tilt + pitch
}

#[derive(Clone, Debug, PartialEq)]
pub struct Altimeter {
    /// Beam tilts from the body's downward axis (rad, > 0 forward).
    pub tilts: Vec<f64>,
    /// Full beam width (rad).
    pub beam_width: f64,
    pub range_min: f64,
    pub range_max: f64,
    /// Standard deviation of the range noise (m).
    pub noise_std: f64,
    /// Ping rate (Hz); every beam pings each time.
    pub rate: f64,
    /// Probability that a ping returns nothing.
    pub dropout: f64,
    /// Probability that a ping returns a multipath outlier, uniform in the range window.
    pub outlier: f64,
}

/// One beam's answer to one ping.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Echo {
    /// World angle of the beam axis from the vertical (rad, > 0 forward): [`beam_axis`].
    pub axis: f64,
    /// Measured range, `None` when nothing came back.
    pub range: Option<f64>,
    /// The true first-return range (`None` out of the range window).
    pub true_range: Option<f64>,
    /// Whether the range was replaced by an outlier.
    pub outlier: bool,
}

impl Default for Altimeter {
    /// A single down-looking 6 degree beam, 0.3..30 m, 3 cm noise, 10 Hz, no faults.
    fn default() -> Self {
        Self {
            tilts: vec![0.0],
            beam_width: 6f64.to_radians(),
            range_min: 0.3,
            range_max: 30.0,
            noise_std: 0.03,
            rate: 10.0,
            dropout: 0.0,
            outlier: 0.0,
        }
    }
}

impl Altimeter {
    pub fn validate(&self) -> Result<(), CoreError> {
        let bad = |m: String| Err(CoreError::bottom(m));
        if self.tilts.is_empty() {
            return bad("the altimeter needs at least one beam".into());
        }
        let half = 0.5 * self.beam_width;
        if !(self.beam_width > 0.0 && half < MAX_LOOK_ANGLE) {
            return bad(format!(
                "beam width must be in (0, 160) degrees, got {} degrees",
                self.beam_width.to_degrees()
            ));
        }
        for (i, t) in self.tilts.iter().enumerate() {
            if t.is_nan() || t.abs() + half > MAX_LOOK_ANGLE {
                return bad(format!(
                    "beam {i}: tilt {} degrees plus half the beam width must stay within 80 degrees of the vertical",
                    t.to_degrees()
                ));
            }
        }
        if !(self.range_min >= 0.0 && self.range_max > self.range_min && self.range_max.is_finite())
        {
            return bad(format!(
                "altimeter range window [{}, {}] m must satisfy 0 <= range_min < range_max < inf",
                self.range_min, self.range_max
            ));
        }
        if !(self.noise_std >= 0.0 && self.noise_std.is_finite()) {
            return bad(format!(
                "range noise must be >= 0 m, got {}",
                self.noise_std
            ));
        }
        if !(self.rate > 0.0 && self.rate.is_finite()) {
            return bad(format!("ping rate must be positive, got {} Hz", self.rate));
        }
        for (name, p) in [("dropout", self.dropout), ("outlier", self.outlier)] {
            if !(0.0..1.0).contains(&p) {
                return bad(format!("{name} probability must be in [0, 1), got {p}"));
            }
        }
        if self.dropout + self.outlier >= 1.0 {
            return bad("dropout + outlier probabilities must be below 1".into());
        }
        Ok(())
    }

    /// Ping every beam from depth `depth` at along-track `x` with pitch `pitch`; one echo per
    /// beam in `out`. Each beam always draws three numbers, so the stream stays aligned.
    pub fn ping(
        &self,
        seabed: &Seabed,
        x: f64,
        depth: f64,
        pitch: f64,
        rng: &mut ChaCha8Rng,
        out: &mut [Echo],
    ) {
        let half = 0.5 * self.beam_width;
        for (echo, tilt) in out.iter_mut().zip(&self.tilts) {
            let axis = beam_axis(*tilt, pitch);
            let true_range = seabed
                .first_return(x, depth, axis, half, self.range_max)
                .filter(|r| *r >= self.range_min);
            let (event, noise, spurious) = (uniform(rng), normal(rng), uniform(rng));
            let outlier = event < self.outlier;
            let range = if outlier {
                Some(self.range_min + (self.range_max - self.range_min) * spurious)
            } else if event < self.outlier + self.dropout {
                None
            } else {
                true_range.map(|r| r + self.noise_std * noise)
            };
            *echo = Echo {
                axis,
                range,
                true_range,
                outlier,
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use rand_chacha::rand_core::SeedableRng;

    use super::*;
    use crate::bottom::Profile;

    #[test]
    fn a_nose_up_pitch_turns_the_beams_forward() {
        // A plane rising at 15 degrees, the vehicle 2 m above it (vertically) at x = 0.
        let alpha = 15f64.to_radians();
        let seabed = Seabed::new(
            &Profile::Slope {
                depth: 20.0,
                angle: alpha,
                start: -50.0,
            },
            -100.0,
            100.0,
        )
        .unwrap();
        let depth = seabed.depth(0.0) - 2.0;
        let perpendicular = 2.0 * alpha.cos();
        let alt = Altimeter {
            tilts: vec![0.0, 10f64.to_radians(), -20f64.to_radians()],
            beam_width: 0.2f64.to_radians(),
            noise_std: 0.0,
            ..Altimeter::default()
        };
        let half = 0.5 * alt.beam_width;
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut echoes = vec![Echo::default(); alt.tilts.len()];
        for pitch in [12.35f64.to_radians(), alpha] {
            alt.ping(&seabed, 0.0, depth, pitch, &mut rng, &mut echoes);
            for (e, tilt) in echoes.iter().zip(&alt.tilts) {
                let axis = tilt + pitch;
                assert!((e.axis - axis).abs() < 1e-15, "{} vs {axis}", e.axis);
                // The plane's normal is `alpha` forward of the vertical; along a direction `phi`
                // the plane is `perpendicular / cos(phi - alpha)` away, and the nearest point
                // inside the cone is on the direction closest to the normal.
                let phi = alpha.clamp(axis - half, axis + half);
                let want = perpendicular / (phi - alpha).cos();
                let along_axis = perpendicular / (axis - alpha).cos();
                let got = e.range.unwrap();
                assert!(
                    (got - want).abs() < 1e-12,
                    "{pitch} {tilt}: {got} vs {want}"
                );
                assert!((got - along_axis).abs() < 1e-3 * along_axis);
                assert_eq!(e.true_range, e.range);
            }
            if pitch == alpha {
                assert!((echoes[0].range.unwrap() - perpendicular).abs() < 1e-12);
            }
        }
    }
}
