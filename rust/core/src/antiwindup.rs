//! Anti-windup by back-calculation or conditioning.
//!
//! Back-calculation: while the saturation (box or per-actuator allocation) changes the
//! command, the integrators are driven back towards the state that would have commanded what
//! is applied.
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
//!
//! # Conditioning (realisable reference)
//!
//! Hanus' conditioning replaces the reference by the realisable one, the reference that
//! would have produced the applied command, `r^r = r + D^-1 (u_sat - u_cmd)` with `D` the
//! direct feedthrough from `r` to `u`. This controller has none (`r` enters only the
//! integrators), so the generalised form for strictly proper controllers (Walgama,
//! Ronnback and Sternby 1992) uses the first non-zero Markov parameter from `r` to `u`.
//! For the sampled controller `r_k` first reaches `u_{k+1}`, through
//! `H = -K_xi G_i Ts`. The realisable `r_{k-1}` is the one that would have made the
//! command of sample `k` the applied one: `r^r_{k-1} = r_{k-1} + pinv(H) (u_sat,k -
//! u_cmd,k)`, which moves the integrators at sample `k` by
//!
//! `c_k = Ts G_i (r^r_{k-1} - r_{k-1}) = -G_i pinv(K_xi G_i) (u_sat,k - u_cmd,k)`,
//!
//! so the controller continues from `xi_k + c_k` (its update of the period uses the
//! corrected state). When `K_xi G_i` is invertible, `-K_xi c_k = u_sat,k - u_cmd,k`: the
//! corrected integrators command exactly what was applied (a deadbeat correction, least
//! squares when `m != p`, zero when nothing is clipped). Unlike back-calculation it has no
//! gain and moves the integrators only along `G_i`, the way the reference enters. For the
//! usual integrators (`xi' = r - y`: `G_i = I`, integrators absent from their own rates) it
//! is back-calculation with `Kb = 1 / Ts` for any `m` (up to rounding): both move the
//! integrators by `-pinv(K_xi) (u_sat,k - u_cmd,k)` at sample `k`. They differ when the
//! reference does not drive every integrator alike (`G_i != I`, e.g. a second integrator
//! of the error), and when integrators enter the rates (conditioning's update continues
//! from the corrected state).
//!
//! Without a feedforward a continuous controller has no realisable reference: the
//! correction is a one-period deadbeat, its continuous limit is back-calculation with
//! infinite gain (an algebraic constraint, not an ODE), so conditioning is rejected without
//! a control period. With a feedforward the command has the direct feedthrough `D = F0`
//! (on the reference, its ramp part or the reference model, [`crate::feedforward`]), and
//! Hanus' form applies as it stands: the realisable reference
//! `r^r = r + pinv(F0) (u_sat - u_cmd)` would have commanded the applied input (exactly when
//! `F0` has full row rank, least squares otherwise), and the integrators integrate it
//! instead of `r`, so their rates gain `G_i pinv(F0) (u_sat - u_cmd)`: a rate correction,
//! like back-calculation's, with no gain. A sampled controller keeps the per-sample form
//! above, with or without a feedforward: its update of the integrators is what reaches the
//! next command.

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

/// How the integrators are kept from winding up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Law {
    /// Back-calculation with gain `Kb`, 1/s (`>= 0`; 0 turns the correction off).
    BackCalculation {
        /// `Kb`, 1/s.
        gain: f64,
    },
    /// Conditioning (realisable reference) of a sampled controller, or of a continuous one
    /// with a feedforward: no gain.
    Conditioning,
}

/// Anti-windup of a closed loop.
#[derive(Clone, Debug, PartialEq)]
pub struct AntiWindup {
    /// The law.
    pub law: Law,
    /// How many leading controller states are the plant's; the rest are the integrators.
    pub measured: usize,
}

impl AntiWindup {
    /// Check the law and the split of the loop's `n` states; `sampled` tells whether the
    /// loop has a control period and `feedthrough` whether it has a feedforward
    /// (conditioning needs one of them).
    pub(crate) fn validate(
        &self,
        n: usize,
        sampled: bool,
        feedthrough: bool,
    ) -> Result<(), CoreError> {
        match self.law {
            Law::BackCalculation { gain } if !(gain >= 0.0 && gain.is_finite()) => {
                return Err(CoreError::simulation(format!(
                    "the anti-windup gain must be finite and >= 0 (1/s), got {gain}"
                )));
            }
            Law::Conditioning if !sampled && !feedthrough => {
                return Err(CoreError::simulation(
                    "conditioning anti-windup needs a sampled controller (give a control \
                     period Ts) or a feedforward: without a direct feedthrough from the \
                     reference to the command the realisable reference exists only per \
                     sample; use back-calculation for a continuous controller without one",
                ));
            }
            _ => {}
        }
        if self.measured > n {
            return Err(CoreError::simulation(format!(
                "anti-windup: {} plant states for a controller of {n} states",
                self.measured
            )));
        }
        if self.measured == n {
            return Err(CoreError::simulation(format!(
                "anti-windup acts on the controller's integrators, and this loop has none (all \
                 {n} states are the plant's): drop the anti-windup, or augment the plant with \
                 integrators (augment_integrators)"
            )));
        }
        Ok(())
    }
}

/// The correction of one loop's gain, `ni x m` column-major: back-calculation's rate
/// `-Kb pinv(K_xi)`, conditioning's jump `-G_i pinv(K_xi G_i)` (sampled) or its rate
/// `G_i pinv(F0)` (continuous, with a feedforward).
pub struct Windup {
    map: Vec<f64>,
    ni: usize,
    /// Conditioning: the map moves the sample's integrators instead of adding a rate.
    pub(crate) jump: bool,
}

/// `pinv(a)`, treating singular values below `1e-12 max|a|` as zero: directions that do not
/// reach the command cannot unwind it. `a` must be finite (the SVD then converges).
fn pinv(a: DMatrix<f64>) -> DMatrix<f64> {
    let (r, c) = a.shape();
    let eps = 1e-12 * a.amax().max(f64::MIN_POSITIVE);
    a.pseudo_inverse(eps)
        .unwrap_or_else(|_| DMatrix::zeros(c, r))
}

impl Windup {
    /// The correction for `cl`'s anti-windup (`None` without anti-windup). `cl` must be
    /// validated (finite `K`, `G` and feedforward; a continuous conditioning loop has a
    /// feedforward).
    pub fn of(cl: &ClosedLoop) -> Option<Self> {
        let aw = cl.anti_windup.as_ref()?;
        let (m, nb) = (cl.m, aw.measured);
        let ni = cl.n - nb;
        let k_xi = DMatrix::from_fn(m, ni, |r, i| cl.k[r + (nb + i) * m]);
        let g_i = || DMatrix::from_fn(ni, cl.p, |i, c| cl.g[nb + i + c * cl.n]);
        let jump = aw.law == Law::Conditioning && cl.sampling.is_some();
        let map = match (aw.law, &cl.feedforward) {
            (Law::BackCalculation { gain }, _) => -gain * pinv(k_xi),
            (Law::Conditioning, _) if jump => {
                let g_i = g_i();
                -(&g_i * pinv(&k_xi * &g_i))
            }
            (Law::Conditioning, Some(ff)) => {
                g_i() * pinv(DMatrix::from_column_slice(m, cl.p, &ff.f0))
            }
            (Law::Conditioning, None) => {
                debug_assert!(false, "continuous conditioning without feedforward");
                DMatrix::zeros(ni, m)
            }
        };
        Some(Windup {
            map: map.iter().copied().collect(),
            ni,
            jump,
        })
    }

    /// The map, `ni x m` column-major (an exported controller applies these numbers, so
    /// that it corrects its integrators exactly as the simulation does).
    pub fn map(&self) -> &[f64] {
        &self.map
    }

    /// `out[i] += (map (u_sat - u_cmd))_i` for the `ni` integrator values `out`.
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
                law: Law::BackCalculation { gain: 3.0 },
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
    fn conditioning_makes_the_corrected_integrators_command_the_applied_input() {
        // Two inputs, one plant state, three integrators of which the two references drive
        // combinations (G_i of rank 2), so K_xi G_i is invertible but K_xi is not square.
        let k = vec![5.0, -1.0, 2.0, 1.0, 0.5, 3.0, -1.5, 0.25];
        let mut cl = loop_with(k.clone(), 2, 4, 1);
        cl.p = 2;
        cl.g = vec![0.0, 1.0, 0.0, 2.0, 0.0, -1.0, 1.0, 0.5];
        cl.anti_windup.as_mut().unwrap().law = Law::Conditioning;
        cl.sampling = Some(crate::sampled::Sampling {
            period: 0.1,
            delay: 0,
            measured: 1,
        });
        let w = Windup::of(&cl).unwrap();
        assert!(w.jump);
        let (cmd, sat) = ([4.0, -2.0], [1.0, -1.5]);
        let mut c = [0.0; 3];
        w.add(&cmd, &sat, &mut c);
        for r in 0..2 {
            let du: f64 = -(0..3).map(|i| k[r + (1 + i) * 2] * c[i]).sum::<f64>();
            assert!((du - (sat[r] - cmd[r])).abs() < 1e-12, "{du}");
        }
        // The move lies in the range of G_i: c = G_i v for some v (its component off that
        // plane, along the normal of G_i's columns, is zero).
        let (g1, g2) = ([1.0, 0.0, 2.0], [-1.0, 1.0, 0.5]);
        let normal = [
            g1[1] * g2[2] - g1[2] * g2[1],
            g1[2] * g2[0] - g1[0] * g2[2],
            g1[0] * g2[1] - g1[1] * g2[0],
        ];
        let off: f64 = (0..3).map(|i| normal[i] * c[i]).sum();
        assert!(off.abs() < 1e-12, "{off}");
        let mut z = [0.0; 3];
        w.add(&cmd, &cmd, &mut z);
        assert_eq!(z, [0.0; 3]);
    }

    #[test]
    fn continuous_conditioning_integrates_the_realisable_reference() {
        // Two inputs, two references (one plant state, two integrators), a feedforward with
        // an invertible F0: the integrators' rate correction c = G_i pinv(F0) d is the
        // change of reference that makes F0 r command the applied input, F0 c = d for
        // G_i = I, and along G_i's columns otherwise.
        let k = vec![5.0, -1.0, 2.0, 1.0, 0.5, 3.0];
        let mut cl = loop_with(k, 2, 3, 1);
        cl.p = 2;
        cl.anti_windup.as_mut().unwrap().law = Law::Conditioning;
        let f0 = vec![4.0, 1.0, -2.0, 3.0];
        cl.feedforward = Some(crate::feedforward::Feedforward {
            kind: crate::feedforward::FeedforwardKind::Ramp,
            measured: 1,
            nx0: vec![0.0; 2],
            nx1: vec![0.0; 2],
            nu0: vec![0.0; 4],
            nu1: vec![0.0; 4],
            f0: f0.clone(),
            f1: vec![0.0; 4],
            nu2: vec![0.0; 4],
            rate_unreachable: None,
        });
        let (cmd, sat) = ([4.0, -2.0], [1.0, -1.5]);
        for g in [
            vec![0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            vec![0.0, 1.0, 2.0, 0.0, -1.0, 1.0],
        ] {
            cl.g = g.clone();
            let w = Windup::of(&cl).unwrap();
            assert!(!w.jump, "a rate, not a jump");
            let mut c = [0.0; 2];
            w.add(&cmd, &sat, &mut c);
            // c = G_i v with F0 v = d: solve G_i v = c, then check F0 v.
            let (a, b, cc, dd) = (g[1], g[4], g[2], g[5]);
            let det = a * dd - b * cc;
            let v = [(dd * c[0] - b * c[1]) / det, (a * c[1] - cc * c[0]) / det];
            for r in 0..2 {
                let got = f0[r] * v[0] + f0[r + 2] * v[1];
                assert!((got - (sat[r] - cmd[r])).abs() < 1e-12, "{got}");
            }
        }
        // With a control period the per-sample jump applies, feedforward or not.
        cl.sampling = Some(crate::sampled::Sampling {
            period: 0.1,
            delay: 0,
            measured: 1,
        });
        assert!(Windup::of(&cl).unwrap().jump);
    }

    #[test]
    fn bad_gains_splits_and_continuous_conditioning_without_feedforward_are_errors() {
        let back = |gain| Law::BackCalculation { gain };
        for gain in [-1.0, f64::NAN, f64::INFINITY] {
            let aw = AntiWindup {
                law: back(gain),
                measured: 1,
            };
            assert!(aw.validate(3, true, false).is_err());
        }
        let aw = AntiWindup {
            law: back(0.0),
            measured: 4,
        };
        assert!(aw.validate(3, false, false).is_err());
        // Every state the plant's: no integrators to unwind.
        for sampled in [false, true] {
            let aw = AntiWindup {
                law: back(0.0),
                measured: 3,
            };
            let e = aw.validate(3, sampled, false).unwrap_err();
            assert!(e.message.contains("has none"), "{}", e.message);
            let aw = AntiWindup {
                law: back(0.0),
                measured: 2,
            };
            assert!(aw.validate(3, sampled, false).is_ok());
        }
        let cond = AntiWindup {
            law: Law::Conditioning,
            measured: 1,
        };
        let e = cond.validate(3, false, false).unwrap_err();
        assert!(e.message.contains("Ts"), "{}", e.message);
        assert!(cond.validate(3, true, false).is_ok());
        assert!(
            cond.validate(3, false, true).is_ok(),
            "a feedforward is a feedthrough"
        );
    }
}
