//! Reference generator: depth and pitch references for the tracking controller from the
//! bottom estimate.
//!
//! Targets: depth = estimated bottom depth `look_ahead` metres ahead minus the desired
//! altitude; pitch = the estimated slope angle `atan(-dh/dx)`, positive nose up (NED: positive
//! for a rising bottom, as in the paper's slope scenario), limited to `max_pitch`. Each target
//! passes through a first-order reference model (`time_constant`) and a rate limit, so the
//! controller never sees a step; optional acceleration limits make the shaping second order
//! (the reference's rate then changes by at most `max_*_acceleration * period` per update and
//! brakes in time to stop at the target), so that a commanded slope change asks the thrusters
//! for a bounded force instead of a rate step. Safety: when the estimated altitude falls below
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
    /// Acceleration limits of the pitch (rad/s^2) and depth (m/s^2) references;
    /// `f64::INFINITY` (the default) leaves the rate free to jump, as without shaping.
    pub max_pitch_acceleration: f64,
    pub max_depth_acceleration: f64,
}

impl Default for GuidanceConfig {
    /// 2 m altitude, 1 m minimum, no look-ahead, +/-30 degrees at 10 deg/s, 0.5 m/s, 1 s, 10 Hz,
    /// no acceleration limits.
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
            max_pitch_acceleration: f64::INFINITY,
            max_depth_acceleration: f64::INFINITY,
        }
    }
}

impl GuidanceConfig {
    /// Check every field's range; the message names the field and its unit.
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
        for (name, v) in [
            ("max_pitch_acceleration", self.max_pitch_acceleration),
            ("max_depth_acceleration", self.max_depth_acceleration),
        ] {
            // Infinity is the documented "no limit"; NaN fails.
            if v.is_nan() || v <= 0.0 {
                return bad(format!(
                    "guidance {name} must be positive (inf for no limit), got {v}"
                ));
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

/// The depth and pitch references and the safety state, updated by [`Self::update`].
#[derive(Clone, Debug)]
pub struct ReferenceGenerator {
    cfg: GuidanceConfig,
    depth: f64,
    pitch: f64,
    /// Rates (m/s, rad/s) of the last update, which an acceleration limit starts from.
    depth_rate: f64,
    pitch_rate: f64,
    safety: bool,
}

/// One shaped update of a reference `value` by `wanted` (the first-order model's step, already
/// rate limited), from the previous rate `rate` (units/s), with the acceleration limit `accel`
/// over `period`, `distance` (>= 0, may be infinite) away from its target. Returns the new value.
fn shape(value: f64, wanted: f64, distance: f64, rate: f64, accel: f64, period: f64) -> f64 {
    if !accel.is_finite() {
        return value + wanted;
    }
    // Brake so that the rate, falling by `dv = accel * period` per update, stops exactly at the
    // target: from the rate (n + f) dv (integer n, 0 <= f < 1) the updates until rest cover
    // at least period * dv * (n (n + 1) / 2 + (n + 1) f), and flying at the largest rate whose
    // cover fits `distance` leaves the distance of the rate one `dv` lower, so it stays exact.
    let dv = accel * period;
    let brake = if distance.is_finite() {
        let e = distance / (dv * period);
        let n = ((1.0 + 8.0 * e).sqrt() * 0.5 - 0.5).floor();
        (n + (e - 0.5 * n * (n + 1.0)) / (n + 1.0)) * dv
    } else {
        f64::INFINITY
    };
    let target_rate = (wanted / period).clamp(-brake, brake);
    value + (rate + (target_rate - rate).clamp(-dv, dv)) * period
}

impl ReferenceGenerator {
    /// Start from the vehicle's depth and level pitch.
    pub fn new(cfg: GuidanceConfig, depth: f64) -> Self {
        Self {
            cfg,
            depth,
            pitch: 0.0,
            depth_rate: 0.0,
            pitch_rate: 0.0,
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
        let follow = |value: f64, target: f64, max_rate: f64, rate: f64, accel: f64| {
            let step = max_rate * period;
            let (wanted, distance) = if target.is_finite() {
                ((target - value) * blend, (target - value).abs())
            } else {
                (-step, f64::INFINITY)
            };
            shape(
                value,
                wanted.clamp(-step, step),
                distance,
                rate,
                accel,
                period,
            )
        };
        let (depth, pitch) = (self.depth, self.pitch);
        // The surface bounds the depth reference.
        self.depth = follow(
            depth,
            depth_target,
            c.max_depth_rate,
            self.depth_rate,
            c.max_depth_acceleration,
        )
        .max(0.0);
        self.pitch = follow(
            pitch,
            pitch_target,
            c.max_pitch_rate,
            self.pitch_rate,
            c.max_pitch_acceleration,
        );
        // The realised rates (the surface may have stopped the depth) seed the next update.
        self.depth_rate = (self.depth - depth) / period;
        self.pitch_rate = (self.pitch - pitch) / period;
    }

    /// Rates of the depth (m/s) and pitch (rad/s) references over the last update (the rate
    /// the held references stand for, for the controller's feedforward).
    pub fn rates(&self) -> [f64; 2] {
        [self.depth_rate, self.pitch_rate]
    }

    /// Depth reference (m, positive down).
    pub fn depth(&self) -> f64 {
        self.depth
    }

    /// Pitch reference (rad, positive nose up).
    pub fn pitch(&self) -> f64 {
        self.pitch
    }

    /// Whether the safety climb is active.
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

    #[test]
    fn acceleration_limits_bound_the_rate_changes_and_stop_at_the_target() {
        let cfg = GuidanceConfig {
            max_depth_acceleration: 0.05,
            max_pitch_acceleration: 0.1,
            time_constant: 0.0,
            ..GuidanceConfig::default()
        };
        let steep = BottomView {
            depth_ahead: 10.0,
            slope: -1.0,
            altitude: 10.0,
            lost: false,
        };
        let mut g = ReferenceGenerator::new(cfg.clone(), 18.0);
        let (mut dr, mut pr) = (0.0, 0.0);
        let (mut peak_dr, mut peak_pr) = (0.0f64, 0.0f64);
        for _ in 0..2000 {
            let (d, p) = (g.depth(), g.pitch());
            g.update(0.1, &steep);
            let (ndr, npr) = ((g.depth() - d) / 0.1, (g.pitch() - p) / 0.1);
            assert!((ndr - dr).abs() <= cfg.max_depth_acceleration * 0.1 + 1e-12);
            assert!((npr - pr).abs() <= cfg.max_pitch_acceleration * 0.1 + 1e-12);
            assert!(ndr.abs() <= cfg.max_depth_rate + 1e-12);
            assert!(npr.abs() <= cfg.max_pitch_rate + 1e-12);
            // Without the first-order model only the braking keeps the references short of
            // their targets.
            assert!(g.depth() >= 8.0 - 1e-9 && g.pitch() <= cfg.max_pitch + 1e-9);
            (peak_dr, peak_pr) = (peak_dr.max(ndr.abs()), peak_pr.max(npr.abs()));
            (dr, pr) = (ndr, npr);
        }
        assert!((g.depth() - 8.0).abs() < 1e-9);
        assert!((g.pitch() - cfg.max_pitch).abs() < 1e-9);
        // Long moves reach the rate limit.
        assert!((peak_dr - cfg.max_depth_rate).abs() < 1e-9);
        assert!((peak_pr - cfg.max_pitch_rate).abs() < 1e-9);
    }
}
