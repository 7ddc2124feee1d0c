//! The nonlinear plant interface the truth-model simulations integrate.

use crate::vehicle::Vehicle;

/// A nonlinear plant `x' = f(x, u)`: the truth model of a closed loop whose controller was
/// designed on a linearisation. Implementations must not allocate in [`Dynamics::deriv`]
/// (it runs four times per RK4 step), nor panic on any values, infinite and NaN ones too:
/// a lane-batched run ([`crate::lanes`]) keeps evaluating a lane whose run has diverged
/// until its group ends.
pub trait Dynamics: Sync {
    /// Number of states of `x`.
    fn n_states(&self) -> usize;
    /// Number of inputs of `u`.
    fn n_inputs(&self) -> usize;
    /// The time derivative `dx = f(x, u)` (`x` and `dx` hold [`Dynamics::n_states`] values,
    /// `u` holds [`Dynamics::n_inputs`]).
    fn deriv(&self, x: &[f64], u: &[f64], dx: &mut [f64]);
    /// The index of the along-track position state, if the model has one: a run over terrain
    /// then reads where the vehicle is from it.
    fn along_track(&self) -> Option<usize> {
        None
    }
    /// The vehicle this model is, if it is one ([`crate::vehicle`]): lane-batched runs then
    /// evaluate [`crate::lanes::LANES`] vehicles' derivatives at once, lane-wise, where any
    /// other model's is evaluated lane by lane. A model that returns a vehicle must have
    /// that vehicle's [`Dynamics::deriv`], to the bit: the lanes fly the vehicle's.
    fn vehicle(&self) -> Option<&Vehicle> {
        None
    }
}
