//! Anti-windup by back-calculation: while the saturation (box or per-actuator allocation)
//! changes the command, the integrators are driven back towards the state that would have
//! commanded what is applied.
//!
//! With `u_cmd = u0 - K_x x - K_xi xi`, moving the integrators by `d` moves the command by
//! `-K_xi d`. The integrator change that best (least squares) turns `u_cmd` into
//! `u_sat = sat(u_cmd)` is `d = -pinv(K_xi) (u_sat - u_cmd)`, so the integrator rows get
//!
//! `xi' = (their rows of A x + B (u - u0) + G r) - Kb pinv(K_xi) (u_sat - u_cmd)`.
//!
//! The correction acts only where the integrators act on the command, is zero whenever
//! nothing is clipped (so a loop that never saturates runs exactly as without it), and pulls
//! the clipped part of the command onto the limit with time constant `1 / Kb`. A sampled
//! controller applies it by the same forward Euler as its integrators, with the sample's
//! `u_cmd` and `u_sat`. The difference is always the saturation's own (`sat(u_cmd) - u_cmd`),
//! also with an actuator lag behind it: the lag is a plant dynamic the controller does not
//! model, not a limit.
//!
//! Default gain: [`DEFAULT_GAIN`].

use nalgebra::DMatrix;

use crate::error::CoreError;
use crate::simulate::ClosedLoop;

/// Default back-calculation gain `Kb`, 1/s: a tracking time constant of 0.5 s, of the order
/// of the slowest closed-loop eigenvalue of the MARES paper design (-1.5 1/s), so the
/// integrators unwind about as fast as the loop settles. Measured with the 10 N thrusters
/// on the 1 m depth step (linear model, continuous): `Kb` = 1 overshoots 5.1 % and settles
/// in 7.3 s, 2 overshoots 0.1 % and settles in 5.6 s, 5 and 20 overshoot at most 0.02 % but
/// settle later (6.2 and 6.1 s): the command then hugs the limit longer than the loop needs.
/// `Kb dt` stays far inside RK4's stability interval for any `dt` up to 1 s.
pub const DEFAULT_GAIN: f64 = 2.0;

/// Back-calculation anti-windup of a closed loop.
#[derive(Clone, Debug, PartialEq)]
pub struct AntiWindup {
    /// Back-calculation gain `Kb`, 1/s (`>= 0`; 0 turns the correction off).
    pub gain: f64,
    /// How many leading controller states are the plant's; the rest are the integrators.
    pub measured: usize,
}

impl AntiWindup {
    /// Check the gain and the split of the loop's `n` states.
    pub(crate) fn validate(&self, n: usize) -> Result<(), CoreError> {
        if !(self.gain >= 0.0 && self.gain.is_finite()) {
            return Err(CoreError::simulation(format!(
                "the anti-windup gain must be finite and >= 0 (1/s), got {}",
                self.gain
            )));
        }
        if self.measured > n {
            return Err(CoreError::simulation(format!(
                "anti-windup: {} plant states for a controller of {n} states",
                self.measured
            )));
        }
        Ok(())
    }
}

/// The correction of one loop's gain: `-Kb pinv(K_xi)` (`ni x m`, column-major).
pub(crate) struct Windup {
    map: Vec<f64>,
    ni: usize,
}

impl Windup {
    /// The correction for `cl`'s anti-windup and gain (`None` without anti-windup). `cl`
    /// must be validated (a finite `K`, so the SVD behind the pseudo-inverse converges).
    pub(crate) fn of(cl: &ClosedLoop) -> Option<Self> {
        let aw = cl.anti_windup.as_ref()?;
        let (m, nb) = (cl.m, aw.measured);
        let ni = cl.n - nb;
        let k_xi = DMatrix::from_fn(m, ni, |r, i| cl.k[r + (nb + i) * m]);
        // Singular values below this are treated as zero: directions of the integrators
        // that do not reach the command cannot unwind it.
        let eps = 1e-12 * k_xi.amax().max(f64::MIN_POSITIVE);
        let pinv = k_xi
            .pseudo_inverse(eps)
            .unwrap_or_else(|_| DMatrix::zeros(ni, m));
        Some(Windup {
            map: pinv.iter().map(|v| -aw.gain * v).collect(),
            ni,
        })
    }

    /// `out[i] += (-Kb pinv(K_xi) (u_sat - u_cmd))_i` for the `ni` integrator rates `out`.
    #[inline]
    pub(crate) fn add(&self, u_cmd: &[f64], u_sat: &[f64], out: &mut [f64]) {
        for (r, (c, s)) in u_cmd.iter().zip(u_sat).enumerate() {
            let d = s - c;
            if d != 0.0 {
                for (i, o) in out.iter_mut().enumerate().take(self.ni) {
                    *o += self.map[i + r * self.ni] * d;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::Saturation;

    fn loop_with(k: Vec<f64>, m: usize, n: usize, measured: usize) -> ClosedLoop {
        ClosedLoop {
            n,
            m,
            p: 0,
            a: vec![0.0; n * n],
            b: vec![0.0; n * m],
            g: vec![],
            e: vec![],
            k,
            saturation: Saturation::None,
            lag: None,
            sampling: None,
            anti_windup: Some(AntiWindup {
                gain: 3.0,
                measured,
            }),
            feedforward: None,
        }
    }

    #[test]
    fn the_correction_moves_the_command_onto_the_limit() {
        // Two inputs, one plant state, two integrators with an invertible K_xi: the
        // correction's effect on the command, -K_xi d, is exactly Kb (u_sat - u_cmd).
        let k = vec![5.0, -1.0, 2.0, 1.0, 0.5, 3.0];
        let cl = loop_with(k.clone(), 2, 3, 1);
        let w = Windup::of(&cl).unwrap();
        let (cmd, sat) = ([4.0, -2.0], [1.0, -1.5]);
        let mut d = [0.0; 2];
        w.add(&cmd, &sat, &mut d);
        for r in 0..2 {
            let du: f64 = -(0..2).map(|i| k[r + (1 + i) * 2] * d[i]).sum::<f64>();
            assert!((du - 3.0 * (sat[r] - cmd[r])).abs() < 1e-12, "{du}");
        }
        // Nothing clipped, nothing added.
        let mut z = [0.0; 2];
        w.add(&cmd, &cmd, &mut z);
        assert_eq!(z, [0.0; 2]);
    }

    #[test]
    fn bad_gains_and_splits_are_errors() {
        for gain in [-1.0, f64::NAN, f64::INFINITY] {
            let aw = AntiWindup { gain, measured: 1 };
            assert!(aw.validate(3).is_err());
        }
        let aw = AntiWindup {
            gain: 0.0,
            measured: 4,
        };
        assert!(aw.validate(3).is_err());
        assert!(AntiWindup {
            gain: 0.0,
            measured: 3
        }
        .validate(3)
        .is_ok());
    }
}
