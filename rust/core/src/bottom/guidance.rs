//! Reference generator: depth and pitch references for the tracking controller from the
//! bottom estimate.
//!
//! Targets: depth = estimated bottom depth `look_ahead` metres ahead minus the desired
//! altitude; pitch = the estimated slope angle `atan(-dh/dx)`, positive nose up (NED: positive
//! for a rising bottom, as in the paper's slope scenario), limited to `max_pitch`. Each target
//! passes through a first-order reference model (`time_constant`) and a rate limit, so the
//! controller never sees a step. Safety: when the estimated altitude falls below
//! `min_altitude` or the bottom is lost, the depth reference climbs at the rate limit and the
//! pitch reference levels, until the altitude is back above halfway between the minimum and
//! the desired altitude.

use crate::error::CoreError;

#[derive(Clone, Debug, PartialEq)]
pub struct GuidanceConfig {
    /// Desired altitude above the bottom (m).
    pub altitude: f64,
    /// Altitude below which the safety climb starts (m).
    pub min_altitude: f64,
    /// Distance ahead at which the bottom estimate is taken (m).
    pub look_ahead: f64,
    /// Pitch reference limit (rad).
    pub max_pitch: f64,
    /// Rate limits of the pitch (rad/s) and depth (m/s) references.
    pub max_pitch_rate: f64,
    pub max_depth_rate: f64,
    /// Time constant of the first-order reference model (s); 0 disables it.
    pub time_constant: f64,
    /// Update rate (Hz).
    pub rate: f64,
}

impl Default for GuidanceConfig {
    /// 2 m altitude, 1 m minimum, no look-ahead, +/-30 degrees at 10 deg/s, 0.5 m/s, 1 s, 10 Hz.
    fn default() -> Self {
        Self {
            altitude: 2.0,
            min_altitude: 1.0,
            look_ahead: 0.0,
            max_pitch: 30f64.to_radians(),
            max_pitch_rate: 10f64.to_radians(),
            max_depth_rate: 0.5,
            time_constant: 1.0,
            rate: 10.0,
        }
    }
}

impl GuidanceConfig {
    pub fn validate(&self) -> Result<(), CoreError> {
        let bad = |m: String| Err(CoreError::bottom(m));
        if !(self.min_altitude.is_finite() && self.min_altitude >= 0.0) {
            return bad(format!(
                "min_altitude must be >= 0 m, got {}",
                self.min_altitude
            ));
        }
        if !(self.altitude.is_finite() && self.altitude > self.min_altitude) {
            return bad(format!(
                "the desired altitude ({} m) must be above the minimum altitude ({} m)",
                self.altitude, self.min_altitude
            ));
        }
        if !(self.look_ahead.is_finite() && self.look_ahead >= 0.0) {
            return bad(format!(
                "look_ahead must be >= 0 m, got {}",
                self.look_ahead
            ));
        }
        if !(self.max_pitch > 0.0 && self.max_pitch < std::f64::consts::FRAC_PI_2) {
            return bad(format!(
                "max_pitch must be in (0, 90) degrees, got {} degrees",
                self.max_pitch.to_degrees()
            ));
        }
        for (name, v) in [
            ("max_pitch_rate", self.max_pitch_rate),
            ("max_depth_rate", self.max_depth_rate),
            ("rate", self.rate),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("guidance {name} must be positive, got {v}"));
            }
        }
        if !(self.time_constant.is_finite() && self.time_constant >= 0.0) {
            return bad(format!(
                "time_constant must be >= 0 s, got {}",
                self.time_constant
            ));
        }
        Ok(())
    }
}

/// What the estimator tells the generator at an update.
#[derive(Clone, Copy, Debug)]
pub struct BottomView {
    /// Estimated bottom depth `look_ahead` ahead, and the estimated slope.
    pub depth_ahead: f64,
    pub slope: f64,
    /// Estimated altitude below the vehicle.
    pub altitude: f64,
    pub lost: bool,
}

#[derive(Clone, Debug)]
pub struct ReferenceGenerator {
    cfg: GuidanceConfig,
    depth: f64,
    pitch: f64,
    /// Change of the references over the last update per second (the rate the held
    /// references stand for, for the controller's feedforward).
    rates: [f64; 2],
    safety: bool,
}

impl ReferenceGenerator {
    /// Start from the vehicle's depth and level pitch.
    pub fn new(cfg: GuidanceConfig, depth: f64) -> Self {
        Self {
            cfg,
            depth,
            pitch: 0.0,
            rates: [0.0; 2],
            safety: false,
        }
    }

    /// One update of period `period` (s).
    pub fn update(&mut self, period: f64, view: &BottomView) {
        let c = &self.cfg;
        let recovered = 0.5 * (c.min_altitude + c.altitude);
        self.safety = if self.safety {
            view.lost || view.altitude < recovered
        } else {
            view.lost || view.altitude < c.min_altitude
        };
        let (depth_target, pitch_target) = if self.safety {
            (f64::NEG_INFINITY, 0.0)
        } else {
            (
                view.depth_ahead - c.altitude,
                (-view.slope).atan().clamp(-c.max_pitch, c.max_pitch),
            )
        };
        let blend = if c.time_constant > 0.0 {
            1.0 - (-period / c.time_constant).exp()
        } else {
            1.0
        };
        let follow = |value: f64, target: f64, rate: f64| {
            let step = rate * period;
            let wanted = if target.is_finite() {
                (target - value) * blend
            } else {
                -step
            };
            value + wanted.clamp(-step, step)
        };
        // The surface bounds the depth reference.
        let (depth, pitch) = (self.depth, self.pitch);
        self.depth = follow(self.depth, depth_target, c.max_depth_rate).max(0.0);
        self.pitch = follow(self.pitch, pitch_target, c.max_pitch_rate);
        self.rates = [(self.depth - depth) / period, (self.pitch - pitch) / period];
    }

    /// Rates of the depth (m/s) and pitch (rad/s) references over the last update.
    pub fn rates(&self) -> [f64; 2] {
        self.rates
    }

    pub fn depth(&self) -> f64 {
        self.depth
    }

    pub fn pitch(&self) -> f64 {
        self.pitch
    }

    pub fn safety(&self) -> bool {
        self.safety
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(altitude: f64, lost: bool) -> BottomView {
        BottomView {
            depth_ahead: 20.0,
            slope: 0.0,
            altitude,
            lost,
        }
    }

    #[test]
    fn safety_climbs_until_halfway_back_and_the_bottom_is_seen() {
        let mut g = ReferenceGenerator::new(GuidanceConfig::default(), 18.0);
        g.update(0.1, &view(2.0, false));
        assert!(!g.safety());
        // Below the 1 m minimum: climb at the rate limit (0.5 m/s).
        g.update(0.1, &view(0.9, false));
        assert!(g.safety());
        let d = g.depth();
        g.update(0.1, &view(1.2, false));
        assert!(g.safety(), "still below halfway (1.5 m)");
        assert!((d - g.depth() - 0.05).abs() < 1e-12);
        g.update(0.1, &view(1.6, true));
        assert!(g.safety(), "bottom lost");
        g.update(0.1, &view(1.6, false));
        assert!(!g.safety());
    }

    #[test]
    fn references_follow_the_estimate_within_their_limits() {
        let cfg = GuidanceConfig::default();
        let mut g = ReferenceGenerator::new(cfg.clone(), 18.0);
        let steep = BottomView {
            depth_ahead: 10.0,
            slope: -1.0, // 45 degrees, above the 30 degree limit
            altitude: 10.0,
            lost: false,
        };
        for _ in 0..1000 {
            let (d, p) = (g.depth(), g.pitch());
            g.update(0.1, &steep);
            assert!((g.depth() - d).abs() <= cfg.max_depth_rate * 0.1 + 1e-12);
            assert!((g.pitch() - p).abs() <= cfg.max_pitch_rate * 0.1 + 1e-12);
            // The rates are the last update's changes per second.
            let [dr, pr] = g.rates();
            assert!((dr * 0.1 - (g.depth() - d)).abs() < 1e-12);
            assert!((pr * 0.1 - (g.pitch() - p)).abs() < 1e-12);
        }
        assert!((g.depth() - 8.0).abs() < 1e-9);
        assert!((g.pitch() - cfg.max_pitch).abs() < 1e-9);
    }
}
