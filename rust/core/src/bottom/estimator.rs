//! Bottom estimator: a Kalman filter on the seabed depth `h` below the vehicle and the local
//! slope `s = dh/dx`, updated from altimeter ranges.
//!
//! The bottom is locally a plane. Moving `dx` along track propagates `h <- h + s dx`, with a
//! random walk on both (so the covariance grows while no echo is accepted). An echo is the
//! nearest point of that plane inside the beam cone: along the plane's normal when the normal
//! is inside the cone, else along the cone edge nearest to it. The measurement function is
//! therefore exact for a planar bottom whatever the pitch and tilt (an extended Kalman filter
//! with its analytic Jacobian), so without range noise a constant slope is estimated exactly.
//! With noise it is not unbiased: the range is a strongly nonlinear function of the slope
//! while the slope's uncertainty is of the order of the beam's half-width, and when a beam
//! looks near the bottom's normal the linearised update pulls the slope towards "deeper
//! ahead" along the direction of travel (a 15 degree descent is estimated about 3 degrees
//! steeper with one 6 degree beam and 3 cm noise; see docs/bottom-following.md, "The slope
//! bias of one beam").
//!
//! Innovations beyond `gate` standard deviations are rejected; after `reset_after`
//! consecutive rejections the filter trusts the new echoes (a cliff, not an outlier) and
//! restarts from the latest one. With no accepted echo for `lost_after` seconds the bottom is
//! reported lost.

use crate::error::CoreError;

#[derive(Clone, Debug, PartialEq)]
pub struct EstimatorConfig {
    /// Range noise standard deviation assumed by the filter (m).
    pub range_std: f64,
    /// Random walk of the depth, per square-root metre travelled (m / sqrt(m)).
    pub depth_walk: f64,
    /// Random walk of the slope, per square-root metre travelled (1 / sqrt(m)).
    pub slope_walk: f64,
    /// Standard deviation of the slope when the filter (re)starts.
    pub initial_slope_std: f64,
    /// Innovation gate in standard deviations.
    pub gate: f64,
    /// Consecutive rejections after which the filter restarts from the latest echo.
    pub reset_after: u32,
    /// Seconds without an accepted echo after which the bottom is lost.
    pub lost_after: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            range_std: 0.03,
            depth_walk: 0.05,
            slope_walk: 0.2,
            initial_slope_std: 0.5,
            gate: 3.0,
            reset_after: 10,
            lost_after: 1.0,
        }
    }
}

impl EstimatorConfig {
    pub fn validate(&self) -> Result<(), CoreError> {
        for (name, v) in [
            ("range_std", self.range_std),
            ("gate", self.gate),
            ("lost_after", self.lost_after),
            ("initial_slope_std", self.initial_slope_std),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(CoreError::bottom(format!(
                    "estimator {name} must be positive, got {v}"
                )));
            }
        }
        for (name, v) in [
            ("depth_walk", self.depth_walk),
            ("slope_walk", self.slope_walk),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CoreError::bottom(format!(
                    "estimator {name} must be >= 0, got {v}"
                )));
            }
        }
        if self.reset_after == 0 {
            return Err(CoreError::bottom(
                "estimator reset_after must be at least 1 rejection",
            ));
        }
        Ok(())
    }
}

/// What the filter did with an echo.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    Accepted,
    Rejected,
    /// Started (first echo) or restarted (after `reset_after` rejections) from this echo.
    Restarted,
}

#[derive(Clone, Debug)]
pub struct BottomEstimator {
    cfg: EstimatorConfig,
    /// `[h, s]` at along-track position `x`.
    state: [f64; 2],
    cov: [[f64; 2]; 2],
    x: f64,
    started: bool,
    rejections: u32,
    last_accepted: f64,
}

/// The nearest point of the plane `z = h + s (x' - x)` seen within `[lo, hi]` (angles from the
/// vertical): the range and its gradient with respect to `(h, s)`, from vertical distance `d`.
fn plane_range(d: f64, s: f64, lo: f64, hi: f64) -> (f64, [f64; 2]) {
    let normal = (-s).atan();
    let phi = normal.clamp(lo, hi);
    let c = phi.cos() - s * phi.sin();
    let r = d / c;
    let dr_ds = if phi == normal {
        -d * s / (1.0 + s * s).powf(1.5)
    } else {
        d * phi.sin() / (c * c)
    };
    (r, [1.0 / c, dr_ds])
}

impl BottomEstimator {
    pub fn new(cfg: EstimatorConfig) -> Self {
        Self {
            cfg,
            state: [0.0; 2],
            cov: [[0.0; 2]; 2],
            x: 0.0,
            started: false,
            rejections: 0,
            last_accepted: f64::NEG_INFINITY,
        }
    }

    /// Propagate to along-track position `x`.
    pub fn predict(&mut self, x: f64) {
        let dx = x - self.x;
        self.x = x;
        if !self.started || dx == 0.0 {
            return;
        }
        let [h, s] = self.state;
        self.state = [h + s * dx, s];
        let p = self.cov;
        // F P F' with F = [[1, dx], [0, 1]], plus the integrated random walks.
        let p00 = p[0][0] + dx * (p[0][1] + p[1][0]) + dx * dx * p[1][1];
        let p01 = p[0][1] + dx * p[1][1];
        let (qs, qh, a) = (
            self.cfg.slope_walk.powi(2),
            self.cfg.depth_walk.powi(2),
            dx.abs(),
        );
        // The slope walk's depth-slope covariance has the sign of the motion.
        let q01 = qs * dx * a / 2.0;
        self.cov = [
            [p00 + qs * a.powi(3) / 3.0 + qh * a, p01 + q01],
            [p01 + q01, p[1][1] + qs * a],
        ];
    }

    /// Fuse an echo of range `range` from depth `depth`, on a beam whose world axis is `axis`
    /// (from the vertical, > 0 forward: [`Echo::axis`](super::altimeter::Echo::axis), so the
    /// filter never applies the pitch itself) with half-width `half_width`, at time `t`.
    pub fn update(
        &mut self,
        t: f64,
        depth: f64,
        axis: f64,
        half_width: f64,
        range: f64,
    ) -> Verdict {
        let (lo, hi) = (axis - half_width, axis + half_width);
        let r_var = self.cfg.range_std.powi(2);
        if self.started {
            let [h, s] = self.state;
            let (pred, g) = plane_range(h - depth, s, lo, hi);
            let p = self.cov;
            let pg = [
                p[0][0] * g[0] + p[0][1] * g[1],
                p[1][0] * g[0] + p[1][1] * g[1],
            ];
            let var = g[0] * pg[0] + g[1] * pg[1] + r_var;
            let nu = range - pred;
            if nu * nu <= self.cfg.gate.powi(2) * var {
                let k = [pg[0] / var, pg[1] / var];
                self.state = [h + k[0] * nu, s + k[1] * nu];
                // Joseph form keeps the covariance symmetric and positive.
                let a = [
                    [1.0 - k[0] * g[0], -k[0] * g[1]],
                    [-k[1] * g[0], 1.0 - k[1] * g[1]],
                ];
                let mut c = [[0.0; 2]; 2];
                for i in 0..2 {
                    for j in 0..2 {
                        let apa: f64 = (0..2)
                            .map(|u| (0..2).map(|v| a[i][u] * p[u][v] * a[j][v]).sum::<f64>())
                            .sum();
                        c[i][j] = apa + k[i] * k[j] * r_var;
                    }
                }
                self.cov = c;
                self.rejections = 0;
                self.last_accepted = t;
                return Verdict::Accepted;
            }
            self.rejections += 1;
            if self.rejections < self.cfg.reset_after {
                return Verdict::Rejected;
            }
        }
        // (Re)start on a level bottom through this echo: `h = depth + range cos(phi)`, with
        // the unknown slope (variance `vs`) adding `-s * offset` for an echo `offset` ahead.
        let phi = 0f64.clamp(lo, hi);
        let (c, offset) = (phi.cos(), range * phi.sin());
        let vs = self.cfg.initial_slope_std.powi(2);
        self.state = [depth + range * c, 0.0];
        self.cov = [
            [r_var * c * c + offset * offset * vs, -offset * vs],
            [-offset * vs, vs],
        ];
        self.started = true;
        self.rejections = 0;
        self.last_accepted = t;
        Verdict::Restarted
    }

    /// Whether the bottom is lost at time `t`.
    pub fn lost(&self, t: f64) -> bool {
        !self.started || t - self.last_accepted > self.cfg.lost_after
    }

    /// Estimated bottom depth at along-track `x` (extrapolated along the slope) and slope.
    pub fn bottom_at(&self, x: f64) -> (f64, f64) {
        let [h, s] = self.state;
        (h + s * (x - self.x), s)
    }

    /// Covariance of `[h, dh/dx]` at the last update or prediction.
    pub fn covariance(&self) -> [[f64; 2]; 2] {
        self.cov
    }

    pub fn started(&self) -> bool {
        self.started
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> EstimatorConfig {
        EstimatorConfig {
            range_std: 0.05,
            depth_walk: 0.02,
            slope_walk: 0.02,
            initial_slope_std: 0.5,
            gate: 3.0,
            reset_after: 5,
            lost_after: 1.0,
        }
    }

    #[test]
    fn plane_range_gradient_matches_finite_differences() {
        // The first case has the plane's normal (atan(0.1)) inside the cone, the others not.
        for &(s, lo, hi) in &[
            (-0.1, -0.2, 0.3),
            (-0.3, -0.1, 0.1),
            (0.2, 0.3, 0.5),
            (-0.5, -0.2, 0.0),
        ] {
            let (_, g) = plane_range(2.0, s, lo, hi);
            let e = 1e-6;
            let r = |d: f64, s: f64| plane_range(d, s, lo, hi).0;
            let fd_h = (r(2.0 + e, s) - r(2.0 - e, s)) / (2.0 * e);
            let fd_s = (r(2.0, s + e) - r(2.0, s - e)) / (2.0 * e);
            assert!(
                (g[0] - fd_h).abs() < 1e-6 && (g[1] - fd_s).abs() < 1e-6,
                "{s} {g:?} {fd_h} {fd_s}"
            );
        }
        // Inside the cone the echo is the perpendicular distance.
        assert!((plane_range(2.0, -0.1, -0.2, 0.3).0 - 2.0 / 1.01f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn a_restart_from_a_tilted_beam_carries_the_slope_uncertainty() {
        let mut f = BottomEstimator::new(cfg());
        let axis = 45f64.to_radians();
        let hw = 2f64.to_radians();
        assert_eq!(f.update(0.0, 8.0, axis, hw, 3.0), Verdict::Restarted);
        let phi = axis - hw;
        let (h, s) = f.bottom_at(0.0);
        assert!((h - (8.0 + 3.0 * phi.cos())).abs() < 1e-12 && s == 0.0);
        let [[vh, _], [_, vs]] = f.covariance();
        let offset = 3.0 * phi.sin();
        let want = (0.05 * phi.cos()).powi(2) + offset * offset * 0.25;
        assert!((vh - want).abs() < 1e-12 && vs == 0.25, "{vh} {want}");
    }

    #[test]
    fn moving_back_and_forth_keeps_the_covariance_consistent() {
        // Forward then back by the same distance: the slope-walk cross terms cancel in sign,
        // so the depth variance grows by the same amount both ways.
        let mut f = BottomEstimator::new(cfg());
        f.update(0.0, 8.0, 0.0, 0.1, 2.0);
        let v0 = f.covariance()[0][0];
        f.predict(1.0);
        let v1 = f.covariance()[0][0];
        let mut g = BottomEstimator::new(cfg());
        g.update(0.0, 8.0, 0.0, 0.1, 2.0);
        g.predict(-1.0);
        let v2 = g.covariance()[0][0];
        assert!(v1 > v0 && (v1 - v2).abs() < 1e-15, "{v0} {v1} {v2}");
        assert!(f.cov[0][1] > 0.0 && g.cov[0][1] < 0.0);
    }

    /// Mean slope estimate over the second half of 200 m flown at `speed` (m per ping) 2 m
    /// above the plane `h = 20 + s x` with one 6 degree beam at world axis `axis`, exact
    /// ranges plus `noise` (m), the default configuration but for `slope_walk`.
    fn mean_slope(slope_walk: f64, s: f64, axis: f64, speed: f64, noise: f64) -> f64 {
        use crate::random::{normal, stream, Purpose};
        let mut rng = stream(7.into(), Purpose::Sensor);
        let mut f = BottomEstimator::new(EstimatorConfig {
            slope_walk,
            ..EstimatorConfig::default()
        });
        let hw = 3f64.to_radians();
        let (n, mut sum) = (2000, 0.0);
        for k in 0..n {
            let x = speed * k as f64;
            let depth = 18.0 + s * x;
            let (range, _) = plane_range(2.0, s, axis - hw, axis + hw);
            f.predict(x);
            f.update(
                0.1 * k as f64,
                depth,
                axis,
                hw,
                range + noise * normal(&mut rng),
            );
            if k >= n / 2 {
                sum += f.bottom_at(x).1;
            }
        }
        sum / (n - n / 2) as f64
    }

    #[test]
    fn range_noise_biases_the_slope_towards_deeper_ahead_when_the_beam_sees_the_normal() {
        // A 15 degree descent (dh/dx > 0), the beam on its normal (15 degrees back).
        let s = 15f64.to_radians().tan();
        let normal = (-s).atan();
        let angle = |s: f64| s.atan().to_degrees();
        assert!((mean_slope(0.2, s, normal, 0.1, 0.0) - s).abs() < 1e-9);
        let descent = mean_slope(0.2, s, normal, 0.1, 0.03);
        // No sign convention hides in the filter: the mirror image (a climb flown backwards,
        // beam and normal mirrored, the same noise) is the same run with every slope negated.
        let mirrored = mean_slope(0.2, -s, -normal, -0.1, 0.03);
        assert!((descent + mirrored).abs() < 1e-9, "{descent} {mirrored}");
        // Deeper ahead along the travel: steeper going down, flatter climbing, a fall ahead
        // over a flat bottom.
        assert!(angle(descent) - angle(s) > 2.0, "{}", angle(descent));
        let climb = mean_slope(0.2, -s, -normal, 0.1, 0.03);
        assert!(
            (-0.8..0.0).contains(&(angle(-s) - angle(climb))),
            "{}",
            angle(climb)
        );
        assert!(angle(mean_slope(0.2, 0.0, 0.0, 0.1, 0.03)) > 0.5);
        // A vertical beam, 12 degrees off the normal: the bias is gone.
        assert!((angle(mean_slope(0.2, s, 0.0, 0.1, 0.03)) - angle(s)).abs() < 0.3);
        // It grows with the slope's uncertainty: a slower slope walk, a smaller bias.
        let slow = mean_slope(0.05, s, normal, 0.1, 0.03);
        assert!(
            (0.0..1.0).contains(&(angle(slow) - angle(s))),
            "{}",
            angle(slow)
        );
    }

    #[test]
    fn slope_is_learned_from_motion_with_one_beam() {
        // Bottom h = 10 - 0.2 x seen by a vertical beam from depth 8 - 0.2 x.
        let mut f = BottomEstimator::new(cfg());
        // 11.5 degree half-width: the plane's normal (11.3 degrees back) stays in the cone.
        let hw = 0.2;
        for k in 0..400 {
            let x = 0.1 * k as f64;
            let depth = 8.0 - 0.2 * x;
            f.predict(x);
            let range = 2.0 / (1.0f64 + 0.04).sqrt();
            f.update(0.1 * k as f64, depth, 0.0, hw, range);
        }
        let (h, s) = f.bottom_at(39.9);
        assert!((s + 0.2).abs() < 1e-3, "{s}");
        assert!((h - (10.0 - 0.2 * 39.9)).abs() < 1e-3, "{h}");
    }
}
