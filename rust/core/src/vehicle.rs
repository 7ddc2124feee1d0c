//! The nonlinear longitudinal (surge, heave, pitch) model of an AUV: the truth model the
//! linear designs are checked against.
//!
//! Fossen's matrix form, `M nu' + C(nu) nu + D(nu) nu + g(eta) = tau`, with `nu = [u, w, q]`
//! (body-frame surge and heave velocity, pitch rate) and `eta = [x, z, theta]` (NED: `z`
//! down, `theta` positive nose up), origin at the centre of buoyancy, centre of gravity at
//! `(x_g, z_g)`. The state vector is `[u, w, q, theta, z, x]`:
//!
//! * `M = M_RB + M_A`: rigid-body mass and inertia with the `m z_g`, `m x_g` couplings, plus
//!   added mass `-X_udot`, `-Z_wdot`, `-M_qdot` and the heave-pitch couplings `-Z_qdot`,
//!   `-M_wdot`;
//! * `C(nu) nu`: rigid-body Coriolis `m [w q - x_g q^2, -u q - z_g q^2, z_g w q + x_g u q]`
//!   and added-mass Coriolis `[-(Z_wdot w + Z_qdot q) q, X_udot u q, (Z_wdot - X_udot) u w +
//!   Z_qdot u q]` (Fossen's `C_A` restricted to the vertical plane; its pitch entry holds the
//!   Munk moment `(Z_wdot - X_udot) u w`);
//! * `D(nu) nu`: linear (`X_u`, `X_q`, `Z_w`, `Z_q`, `M_u`, `M_w`, `M_q`), quadratic
//!   (`X_uu |u|u`, `Z_ww |w|w`, `Z_qq |q|q`, `M_ww |w|w`, `M_qq |q|q`) and Prestero's
//!   speed-dependent cross terms (`X_wq w q`, `X_qq q^2`, `Z_uw u w`, `Z_uq u q`, `M_uw u w`,
//!   `M_uq u q`). The cross terms here are what is left after the added-mass Coriolis, which
//!   the model computes from the added masses: Prestero's published totals include it, so the
//!   REMUS values below subtract it (each says so);
//! * `g(eta)`: weight `W` at the centre of gravity and buoyancy `B` at the origin,
//!   `[(W - B) sin th, -(W - B) cos th, z_g W sin th + x_g W cos th]`, plus a heave force
//!   `Z_theta sin th` that only the MARES paper's model has (see [`mares`]);
//! * exact kinematics `x' = u cos th + w sin th`, `z' = -u sin th + w cos th`, `th' = q`.
//!
//! Ocean current: a constant NED velocity `(V_cx, V_cz)` (last two parameters, default 0),
//! body components `u_c = V_cx cos th - V_cz sin th`, `w_c = V_cx sin th + V_cz cos th`.
//! The hydrodynamic terms (added mass and its Coriolis, damping, lift, the stern planes) act
//! on the relative velocity `nu_r = nu - nu_c`, the rigid body on `nu`: Fossen's
//! `M_RB nu' + C_RB(nu) nu + M_A nu_r' + C_A(nu_r) nu_r + D(nu_r) nu_r + g = tau`. For a
//! constant, irrotational current `M_RB nu' + C_RB(nu) nu = M_RB nu_r' + C_RB(nu_r) nu_r`
//! (Fossen 2011, Property 8.1; it holds for this `C_RB`), so `M nu_r' = f(nu_r, th) + tau`
//! and the state keeps the velocity over ground, `nu' = nu_r' + nu_c'` with
//! `nu_c' = [-q w_c, q u_c, 0]`; the kinematics use `nu`.
//!
//! Inputs depend on the vehicle: MARES takes the generalised forces `[X, Z, M]` (its four
//! thrusters sit behind the allocation of [`crate::mares::allocation`] in the simulation);
//! REMUS 100 takes `[thrust, delta_s]` with the stern-plane force `Z_uu_ds u|u| delta_s` and
//! moment `M_uu_ds u|u| delta_s`.
//!
//! The derivative is one generic body ([`Real`]) for one vehicle and for a lane-batched run's
//! vehicles, one per lane ([`crate::lanes`]); its sine and cosine of `theta` are therefore
//! the crate's own (module `real`), within two ulps of the C library's, not the library's.
//!
//! Each vehicle is a flat, named parameter vector (SI units, radians) so that a Monte Carlo
//! sweep can perturb any coefficient by name or index: [`HULL_PARAMETERS`] followed by the
//! vehicle's actuator parameters ([`Model::parameter_names`]).

use nalgebra::{Matrix3, Matrix3x4, Vector3};

use crate::dynamics::Dynamics;
use crate::error::CoreError;
use crate::lanes::{LANES, V};
use crate::mares;
use crate::real::{sin_cos, Real};
use crate::simulate::Saturation;

/// Number of states `[u, w, q, theta, z, x]`.
pub const N_STATES: usize = 6;
/// Number of states of the linearisation `[u, w, q, theta, z]` (`x` dropped: nothing depends
/// on it).
pub const N_LINEAR_STATES: usize = 5;
/// State names in order.
pub const STATE_NAMES: [&str; N_STATES] = ["u", "w", "q", "theta", "z", "x"];

/// Standard gravity, m/s^2.
const GRAVITY: f64 = 9.81;

/// The rigid-body, added-mass, damping and restoring coefficients every vehicle has, in the
/// order of its parameter vector (kg, m, N, s, rad).
pub const HULL_PARAMETERS: [&str; 30] = [
    "m", "I_yy", "x_g", "z_g", "W", "B", "X_udot", "Z_wdot", "Z_qdot", "M_wdot", "M_qdot", "X_u",
    "X_uu", "X_q", "X_wq", "X_qq", "Z_w", "Z_ww", "Z_q", "Z_qq", "Z_uw", "Z_uq", "Z_theta", "M_u",
    "M_w", "M_ww", "M_q", "M_qq", "M_uw", "M_uq",
];

/// MARES actuator parameters: box limits of the generalised forces (used by [`Vehicle::trim`]
/// and [`Vehicle::saturation`]).
pub const MARES_ACTUATION: [&str; 3] = ["X_max", "Z_max", "M_max"];
/// REMUS 100 actuator parameters: stern-plane derivatives and the actuator limits.
pub const REMUS100_ACTUATION: [&str; 4] = ["Z_uu_ds", "M_uu_ds", "ds_max", "thrust_max"];
/// The constant NED ocean current `(north, down)`, m/s: the last two parameters of every
/// vehicle.
pub const CURRENT_PARAMETERS: [&str; 2] = ["V_cx", "V_cz"];

/// The vehicles the library knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Model {
    /// MARES (generalised-force inputs `[X, Z, M]`), matched to the reference paper's `A`.
    Mares,
    /// REMUS 100 (inputs `[thrust, delta_s]`), Prestero's (2001) coefficients.
    Remus100,
}

/// One named coefficient of a vehicle: its nominal value (SI) and where it comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Parameter {
    /// Name, as in [`Model::parameter_names`].
    pub name: &'static str,
    /// Nominal value, SI units or radians.
    pub value: f64,
    /// Where the value comes from (publication, estimate and formula, or assumption).
    pub provenance: &'static str,
}

const fn p(name: &'static str, value: f64, provenance: &'static str) -> Parameter {
    Parameter {
        name,
        value,
        provenance,
    }
}

impl Model {
    /// The model of a name (`"mares"`, `"remus100"`).
    pub fn from_name(name: &str) -> Result<Self, CoreError> {
        match name {
            "mares" => Ok(Model::Mares),
            "remus100" => Ok(Model::Remus100),
            other => Err(CoreError::simulation(format!(
                "unknown vehicle {other:?}; use \"mares\" or \"remus100\""
            ))),
        }
    }

    /// The name [`Model::from_name`] takes.
    pub fn name(self) -> &'static str {
        match self {
            Model::Mares => "mares",
            Model::Remus100 => "remus100",
        }
    }

    /// Input names in order.
    pub fn input_names(self) -> &'static [&'static str] {
        match self {
            Model::Mares => &["X", "Z", "M"],
            Model::Remus100 => &["thrust", "delta_s"],
        }
    }

    /// The speed the vehicle's design point is at, m/s (MARES: the paper's `u0`; REMUS 100:
    /// Prestero's 1.54 m/s at 1500 rpm).
    pub fn nominal_speed(self) -> f64 {
        match self {
            Model::Mares => 1.0,
            Model::Remus100 => 1.54,
        }
    }

    /// Parameter names: [`HULL_PARAMETERS`], the actuator parameters, then
    /// [`CURRENT_PARAMETERS`].
    pub fn parameter_names(self) -> Vec<&'static str> {
        let actuation: &[&str] = match self {
            Model::Mares => &MARES_ACTUATION,
            Model::Remus100 => &REMUS100_ACTUATION,
        };
        HULL_PARAMETERS
            .iter()
            .chain(actuation)
            .chain(&CURRENT_PARAMETERS)
            .copied()
            .collect()
    }

    /// Every coefficient with its nominal value and provenance, in parameter order.
    pub fn parameters(self) -> Vec<Parameter> {
        let mut params = match self {
            Model::Mares => mares(),
            Model::Remus100 => remus100(),
        };
        params.push(p("V_cx", 0.0, "no current (NED north component, m/s)"));
        params.push(p("V_cz", 0.0, "no current (NED down component, m/s)"));
        params
    }

    /// Nominal parameter vector.
    pub fn nominal(self) -> Vec<f64> {
        self.parameters().iter().map(|p| p.value).collect()
    }
}

/// MARES: the package's mass estimates, hull-based drag, and linear derivatives that make
/// the linearisation at `u0 = 1 m/s` the paper's eq. (21) in the `u`, `w` and `q` rows.
///
/// * Masses: `m = 32 kg`; `m11 = 33.04`, `m33 = 62.25`, `m55 = 6.68` are the package's
///   estimates (`MaresParameters`: Lamb's k-factors of a 1.5 m x 0.2 m prolate spheroid give
///   `X_udot = -1.04`, `Z_wdot = -30.25`), split here as `X_udot = m - m11`, `Z_wdot = m -
///   m33`, `I_yy` of a uniform 32 kg spheroid `m (a^2 + b^2) / 5` and `M_qdot = I_yy - m55`
///   (Lamb's `k' = 0.824` gives -3.04, within 1 %). Fore-aft symmetric hull: `Z_qdot = M_wdot =
///   0`, so `M` is diagonal and `B` the paper's diagonal.
/// * Restoring: `W = B = m g`, `x_g = z_g = 0` (the paper's `A` has no pitch-restoring term).
/// * `X_uu = -rho A_f C_D / 2`, `A_f = pi D^2 / 4`, Hoerner's drag of a streamlined body of
///   revolution on frontal area `C_D = C_f (3 L/D + 4.5 (D/L)^0.5 + 21 (D/L)^2)` with the
///   ITTC-1957 line `C_f = 0.075 / (log10 Re - 2)^2` at `Re = u0 L / nu`.
/// * Cross-flow drag of the 1.5 m x 0.2 m cylinder with `C_dc = 1.1` (Hoerner, circular
///   cylinder, subcritical): `Z_ww = -rho C_dc D L / 2`, `M_qq = -rho C_dc D L^4 / 64`
///   (strip integral of `x^2 |x|`); `Z_qq = M_ww = 0` by fore-aft symmetry.
/// * Cross terms `Z_uw = Z_uq = M_uw = M_uq = X_wq = X_qq = 0`: MARES is finless and slender-
///   body theory gives a closed body of revolution no net lift, only the Munk moment, which
///   `C_A` carries.
/// * Linear derivatives from the paper's entries: `X_u = -0.12 m11 - 2 X_uu u0`, `X_q =
///   0.0006 m11`, `Z_w = -1.5483 m33 - Z_uw u0`, `Z_q = -(m - X_udot + Z_uq) u0` (cancels the
///   heave Coriolis, the paper's `A[w,q] = 0`), `M_u = 0.0032 m55`,
///   `M_w = (Z_wdot - X_udot - M_uw) u0` (cancels the Munk moment, `A[q,w] = 0`),
///   `M_q = -1.5858 m55 - (M_uq - Z_qdot - m x_g) u0`. The paper's `A[w,theta] = -0.9782`
///   becomes `Z_theta sin(theta)` with
///   `Z_theta = -0.9782 m33`: the paper gives no physical origin for it (with `W = B` there is
///   no hydrostatic heave force per pitch), so this term is a fit, not physics.
/// * Limits: `|X|, |Z| <= 20 N`, `|M| <= 9 N m`, the box the four 10 N thrusters span
///   (`2 x 10 N`, `2 l_v 10 N` with `l_v = 0.45 m`); the simulation should use the thruster
///   allocation itself, which is tighter when `Z` and `M` are both asked for.
fn mares() -> Vec<Parameter> {
    let (m11, m33, m55, u0) = (33.04, 62.25, 6.68, 1.0);
    let (length, diameter, rho, viscosity) = (1.5, 0.2, 1025.0, 1.19e-6);
    let m = 32.0;
    let (a, b) = (length / 2.0, diameter / 2.0);
    let i_yy = m * (a * a + b * b) / 5.0;
    let (x_udot, z_wdot, z_qdot, m_qdot) = (m - m11, m - m33, 0.0, i_yy - m55);
    let reynolds: f64 = u0 * length / viscosity;
    let c_f = 0.075 / (reynolds.log10() - 2.0).powi(2);
    let ratio: f64 = diameter / length;
    let c_d = c_f * (3.0 / ratio + 4.5 * ratio.sqrt() + 21.0 * ratio * ratio);
    let x_uu = -0.5 * rho * std::f64::consts::PI * diameter * diameter / 4.0 * c_d;
    let c_dc = 1.1;
    let z_ww = -0.5 * rho * c_dc * diameter * length;
    let m_qq = -rho * c_dc * diameter * length.powi(4) / 64.0;
    let (z_uw, z_uq, m_uw, m_uq, x_g) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let thruster = 10.0;
    let l_v = 0.45;
    vec![
        p("m", m, "estimate: about 32 kg (BRIEF section 4; m11 - X_udot of the package's estimates)"),
        p("I_yy", i_yy, "estimate: uniform 32 kg prolate spheroid 1.5 m x 0.2 m, m (a^2 + b^2) / 5"),
        p("x_g", x_g, "assumed: centre of gravity on the vertical through the centre of buoyancy"),
        p("z_g", 0.0, "paper eq. (21): no pitch-restoring term in the q row"),
        p("W", m * GRAVITY, "assumed neutral: m g"),
        p("B", m * GRAVITY, "assumed neutral: W"),
        p("X_udot", x_udot, "m - m11, m11 = 33.04 kg (package estimate, Lamb's k1 = 0.032)"),
        p("Z_wdot", z_wdot, "m - m33, m33 = 62.25 kg (package estimate, Lamb's k2 = 0.94)"),
        p("Z_qdot", z_qdot, "fore-aft symmetric hull"),
        p("M_wdot", 0.0, "fore-aft symmetric hull"),
        p("M_qdot", m_qdot, "I_yy - m55, m55 = 6.68 kg m^2 (package estimate)"),
        p("X_u", -0.12 * m11 - 2.0 * x_uu * u0, "paper A[u,u] = -0.12: -0.12 m11 - 2 X_uu u0"),
        p("X_uu", x_uu, "Hoerner streamlined-body drag with ITTC-1957 friction at Re = u0 L / nu, nu = 1.19e-6 m^2/s"),
        p("X_q", 0.0006 * m11, "paper A[u,q] = 0.0006: 0.0006 m11"),
        p("X_wq", 0.0, "finless hull: no lift beyond the added-mass Coriolis"),
        p("X_qq", 0.0, "finless hull: no lift beyond the added-mass Coriolis"),
        p("Z_w", -1.5483 * m33 - z_uw * u0, "paper A[w,w] = -1.5483: -1.5483 m33 - Z_uw u0"),
        p("Z_ww", z_ww, "cross-flow drag of a 1.5 m x 0.2 m cylinder, C_dc = 1.1: -rho C_dc D L / 2"),
        p("Z_q", -(m - x_udot + z_uq) * u0, "paper A[w,q] = 0: -(m - X_udot + Z_uq) u0 cancels the heave Coriolis"),
        p("Z_qq", 0.0, "fore-aft symmetric hull: the cross-flow integral of x |x| vanishes"),
        p("Z_uw", z_uw, "finless body of revolution: no linear lift (slender-body theory)"),
        p("Z_uq", z_uq, "finless body of revolution: no lift beyond the added-mass Coriolis"),
        p("Z_theta", -0.9782 * m33, "paper A[w,theta] = -0.9782: -0.9782 m33 (no physical origin given in the paper)"),
        p("M_u", 0.0032 * m55, "paper A[q,u] = 0.0032: 0.0032 m55"),
        p("M_w", (z_wdot - x_udot - m_uw) * u0, "paper A[q,w] = 0: (Z_wdot - X_udot - M_uw) u0 cancels the Munk moment"),
        p("M_ww", 0.0, "fore-aft symmetric hull: the cross-flow integral of x vanishes"),
        p("M_q", -1.5858 * m55 - (m_uq - z_qdot - m * x_g) * u0, "paper A[q,q] = -1.5858: -1.5858 m55 - (M_uq - Z_qdot - m x_g) u0"),
        p("M_qq", m_qq, "cross-flow drag of the cylinder, C_dc = 1.1: -rho C_dc D L^4 / 64"),
        p("M_uw", m_uw, "finless body of revolution: Munk moment only (in C_A)"),
        p("M_uq", m_uq, "finless body of revolution: no lift beyond the added-mass Coriolis"),
        p("X_max", 2.0 * thruster, "two 10 N horizontal thrusters (estimate)"),
        p("Z_max", 2.0 * thruster, "two 10 N vertical thrusters (estimate)"),
        p("M_max", 2.0 * l_v * thruster, "10 N vertical thrusters at l_v = 0.45 m fore and aft (estimate)"),
    ]
}

/// REMUS 100: Prestero (2001, MIT thesis) coefficients as collected in BRIEF section 8
/// (his summary tables of the non-linear manoeuvring coefficients; the table numbers were not
/// re-checked against the thesis here). Every value is used unscaled: none of the thesis'
/// validation adjustments (its scaled `Z_ww`, `M_qq` and others) is applied.
///
/// Prestero's cross terms are totals that include the added-mass Coriolis (`X_wq = Z_wdot`,
/// `X_qq = Z_qdot`, `Z_uq` contains `-X_udot`, `M_uw` the Munk term `-(Z_wdot - X_udot)`,
/// `M_uq` contains `-Z_qdot`). This model computes `C_A` from the added masses, so it takes
/// Prestero's totals minus those parts; the lift-only remainders are what a sweep perturbs.
/// Prestero has no linear damping terms; they are zero.
fn remus100() -> Vec<Parameter> {
    let (weight, buoyancy) = (299.0, 306.0);
    let (x_udot, z_wdot, z_qdot) = (-0.930, -35.5, -1.93);
    // Fossen's remus100.py propeller (D = 0.14 m, K_T0 = 0.4566) at its 1525 rpm limit.
    let bollard = 1026.0 * 0.14f64.powi(4) * 0.4566 * (1525.0f64 / 60.0).powi(2);
    vec![
        p("m", weight / GRAVITY, "Prestero: W / g"),
        p("I_yy", 3.45, "Prestero: I_yy = 3.45 kg m^2"),
        p(
            "x_g",
            0.0,
            "Prestero: origin at the centre of buoyancy, x_cg = 0",
        ),
        p(
            "z_g",
            0.0196,
            "Prestero: z_cg = 0.0196 m below the centre of buoyancy",
        ),
        p("W", weight, "Prestero Table 2.3: W = 299 N"),
        p(
            "B",
            buoyancy,
            "Prestero Table 2.3: B = 306 N (308 N in Table A.1)",
        ),
        p("X_udot", x_udot, "Prestero: X_udot = -0.930 kg"),
        p("Z_wdot", z_wdot, "Prestero: Z_wdot = -35.5 kg"),
        p("Z_qdot", z_qdot, "Prestero: Z_qdot = -1.93 kg m/rad"),
        p("M_wdot", -1.93, "Prestero: M_wdot = -1.93 kg m"),
        p("M_qdot", -4.88, "Prestero: M_qdot = -4.88 kg m^2/rad"),
        p("X_u", 0.0, "Prestero: no linear damping"),
        p("X_uu", -1.62, "Prestero: X_uu = -1.62 kg/m (axial drag)"),
        p("X_q", 0.0, "Prestero: no linear damping"),
        p(
            "X_wq",
            -35.5 - z_wdot,
            "Prestero X_wq = -35.5 minus the added-mass part Z_wdot (all of it)",
        ),
        p(
            "X_qq",
            -1.93 - z_qdot,
            "Prestero X_qq = -1.93 minus the added-mass part Z_qdot (all of it)",
        ),
        p("Z_w", 0.0, "Prestero: no linear damping"),
        p(
            "Z_ww",
            -131.0,
            "Prestero: Z_ww = -131 kg/m (cross-flow drag, unscaled)",
        ),
        p("Z_q", 0.0, "Prestero: no linear damping"),
        p(
            "Z_qq",
            -0.632,
            "Prestero: Z_qq = -0.632 kg m/rad^2 (cross-flow drag)",
        ),
        p(
            "Z_uw",
            -28.6,
            "Prestero: Z_uw = -28.6 kg/m (body and fin lift)",
        ),
        p(
            "Z_uq",
            -5.22 + x_udot,
            "Prestero Z_uq = -5.22 minus the added-mass part -X_udot",
        ),
        p("Z_theta", 0.0, "not in Prestero's model"),
        p("M_u", 0.0, "Prestero: no linear damping"),
        p("M_w", 0.0, "Prestero: no linear damping"),
        p("M_ww", 3.18, "Prestero: M_ww = 3.18 kg (cross-flow drag)"),
        p("M_q", 0.0, "Prestero: no linear damping"),
        p(
            "M_qq",
            -9.40,
            "Prestero: M_qq = -9.40 kg m^2/rad^2 (cross-flow drag, unscaled)",
        ),
        p(
            "M_uw",
            24.0 + (z_wdot - x_udot),
            "Prestero M_uw = 24.0 minus the Munk part -(Z_wdot - X_udot)",
        ),
        p(
            "M_uq",
            -2.00 + z_qdot,
            "Prestero M_uq = -2.00 minus the added-mass part -Z_qdot",
        ),
        p(
            "Z_uu_ds",
            -9.64,
            "Prestero: Z_uu_ds = -9.64 kg/(m rad) (stern-plane lift)",
        ),
        p(
            "M_uu_ds",
            -6.15,
            "Prestero: M_uu_ds = -6.15 kg/rad (stern-plane moment)",
        ),
        p(
            "ds_max",
            15f64.to_radians(),
            "Fossen's remus100.py: stern-plane limit 15 deg",
        ),
        p(
            "thrust_max",
            bollard,
            "bollard thrust of Fossen's remus100.py propeller model at 1525 rpm",
        ),
    ]
}

/// The hull's coefficients (`Hull<f64>`, one vehicle's) and, for lane-batched runs, their
/// lane-wise form (`Hull<V>`, one vehicle per lane) with what fills its lanes.
macro_rules! hull {
    ($($field:ident),* $(,)?) => {
        /// Hull coefficients in [`HULL_PARAMETERS`] order (see the module docs for each term;
        /// the inertia and added masses are in the mass matrix).
        #[derive(Clone, Copy, Debug, Default)]
        struct Hull<T = f64> {
            $($field: T,)*
        }

        impl Hull<V> {
            /// Lane `l`'s coefficients from `h`.
            fn set_lane(&mut self, l: usize, h: &Hull) {
                $(self.$field.0[l] = h.$field;)*
            }
        }
    };
}

hull!(
    m, x_g, z_g, weight, buoyancy, x_udot, z_wdot, z_qdot, x_u, x_uu, x_q, x_wq, x_qq, z_w, z_ww,
    z_q, z_qq, z_uw, z_uq, z_theta, m_u, m_w, m_ww, m_q, m_qq, m_uw, m_uq,
);

impl<T: Real> Hull<T> {
    /// `-(C(nu) nu + D(nu) nu + g(eta))`: every generalised force but the actuators', so that
    /// `M nu' = force + tau`, at pitch `theta` with `s = sin theta`, `c = cos theta`.
    #[inline(always)]
    fn force(&self, u: T, w: T, q: T, s: T, c: T) -> [T; 3] {
        let h = self;
        let net = h.weight - h.buoyancy;
        let a3 = h.z_wdot * w + h.z_qdot * q;
        let surge = h.x_u * u + h.x_uu * u.abs() * u + h.x_q * q + h.x_wq * w * q + h.x_qq * q * q
            - h.m * (w * q - h.x_g * q * q)
            + a3 * q
            - net * s;
        let heave = h.z_w * w
            + h.z_ww * w.abs() * w
            + h.z_q * q
            + h.z_qq * q.abs() * q
            + h.z_uw * u * w
            + h.z_uq * u * q
            + h.z_theta * s
            + h.m * (u * q + h.z_g * q * q)
            - h.x_udot * u * q
            + net * c;
        let pitch = h.m_u * u
            + h.m_w * w
            + h.m_ww * w.abs() * w
            + h.m_q * q
            + h.m_qq * q.abs() * q
            + h.m_uw * u * w
            + h.m_uq * u * q
            - h.m * (h.z_g * w * q + h.x_g * u * q)
            - (h.z_wdot - h.x_udot) * u * w
            - h.z_qdot * u * q
            - h.weight * (h.z_g * s + h.x_g * c);
        [surge, heave, pitch]
    }
}

impl Hull {
    /// The hull and the mass matrix `M_RB + M_A` from the first 30 parameters.
    fn new(p: &[f64; 30]) -> (Self, Matrix3<f64>) {
        let [m, i_yy, x_g, z_g, weight, buoyancy, x_udot, z_wdot, z_qdot, m_wdot, m_qdot, x_u, x_uu, x_q, x_wq, x_qq, z_w, z_ww, z_q, z_qq, z_uw, z_uq, z_theta, m_u, m_w, m_ww, m_q, m_qq, m_uw, m_uq] =
            *p;
        let mass = Matrix3::new(
            m - x_udot,
            0.0,
            m * z_g,
            0.0,
            m - z_wdot,
            -m * x_g - z_qdot,
            m * z_g,
            -m * x_g - m_wdot,
            i_yy - m_qdot,
        );
        let hull = Hull {
            m,
            x_g,
            z_g,
            weight,
            buoyancy,
            x_udot,
            z_wdot,
            z_qdot,
            x_u,
            x_uu,
            x_q,
            x_wq,
            x_qq,
            z_w,
            z_ww,
            z_q,
            z_qq,
            z_uw,
            z_uq,
            z_theta,
            m_u,
            m_w,
            m_ww,
            m_q,
            m_qq,
            m_uw,
            m_uq,
        };
        (hull, mass)
    }

    /// Jacobian of [`Hull::force`] with respect to `(u, w, q, theta)`.
    fn force_jacobian(&self, u: f64, w: f64, q: f64, th: f64) -> Matrix3x4<f64> {
        let h = self;
        let (s, c) = sin_cos(th);
        let net = h.weight - h.buoyancy;
        let munk = h.z_wdot - h.x_udot;
        Matrix3x4::new(
            // surge
            h.x_u + 2.0 * h.x_uu * u.abs(),
            (h.x_wq - h.m + h.z_wdot) * q,
            h.x_q + (h.x_wq - h.m + h.z_wdot) * w + 2.0 * (h.x_qq + h.m * h.x_g + h.z_qdot) * q,
            -net * c,
            // heave
            h.z_uw * w + (h.z_uq + h.m - h.x_udot) * q,
            h.z_w + 2.0 * h.z_ww * w.abs() + h.z_uw * u,
            h.z_q + 2.0 * h.z_qq * q.abs() + (h.z_uq + h.m - h.x_udot) * u + 2.0 * h.m * h.z_g * q,
            h.z_theta * c - net * s,
            // pitch
            h.m_u + (h.m_uw - munk) * w + (h.m_uq - h.m * h.x_g - h.z_qdot) * q,
            h.m_w + 2.0 * h.m_ww * w.abs() + (h.m_uw - munk) * u - h.m * h.z_g * q,
            h.m_q + 2.0 * h.m_qq * q.abs() + (h.m_uq - h.m * h.x_g - h.z_qdot) * u
                - h.m * h.z_g * w,
            -h.weight * (h.z_g * c - h.x_g * s),
        )
    }
}

/// How the inputs act on the vehicle.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Actuation {
    /// Generalised forces `[X, Z, M]` applied directly, `|tau_j| <= limits[j]`.
    Generalised { limits: [f64; 3] },
    /// `[thrust, delta_s]`: thrust along the body x axis, stern-plane force and moment
    /// `(Z_uu_ds, M_uu_ds) u|u| delta_s`.
    SternPlane {
        z_uu_ds: f64,
        m_uu_ds: f64,
        ds_max: f64,
        thrust_max: f64,
    },
}

impl Actuation {
    fn n_inputs(&self) -> usize {
        match self {
            Actuation::Generalised { .. } => 3,
            Actuation::SternPlane { .. } => 2,
        }
    }

    /// Symmetric bound of each input (`|input_j| <= bound_j`).
    fn limits(&self) -> Vec<f64> {
        match *self {
            Actuation::Generalised { limits } => limits.to_vec(),
            Actuation::SternPlane {
                ds_max, thrust_max, ..
            } => vec![thrust_max, ds_max],
        }
    }

    /// `(d tau / d u, d tau / d inputs)`; only the first [`Actuation::n_inputs`] columns of
    /// the second are used.
    fn jacobian(&self, u: f64, inputs: &[f64]) -> (Vector3<f64>, Matrix3<f64>) {
        match *self {
            Actuation::Generalised { .. } => (Vector3::zeros(), Matrix3::identity()),
            Actuation::SternPlane {
                z_uu_ds, m_uu_ds, ..
            } => {
                let (du, dds) = (2.0 * u.abs() * inputs[1], u * u.abs());
                (
                    Vector3::new(0.0, z_uu_ds * du, m_uu_ds * du),
                    Matrix3::new(
                        1.0,
                        0.0,
                        0.0,
                        0.0,
                        z_uu_ds * dds,
                        0.0,
                        0.0,
                        m_uu_ds * dds,
                        0.0,
                    ),
                )
            }
        }
    }
}

/// A level-flight equilibrium: constant surge `u0`, `q = 0`, `z' = 0`.
#[derive(Clone, Debug, PartialEq)]
pub struct Trim {
    /// Surge speed, m/s.
    pub u0: f64,
    /// The state `[u0, w, 0, theta, 0, 0]` (depth and along-track position are arbitrary
    /// and set to 0).
    pub state: [f64; N_STATES],
    /// The inputs that hold it.
    pub inputs: Vec<f64>,
}

/// A vehicle: its model, its parameter vector and what is derived from it.
#[derive(Clone, Debug)]
pub struct Vehicle {
    model: Model,
    params: Vec<f64>,
    body: Body,
    actuation: Actuation,
}

/// What a vehicle's derivative needs, in numbers `T` ([`Real`]): one vehicle's (`f64`), or
/// one vehicle's per lane (`V`, [`crate::lanes`]), for the same operations either way.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Body<T = f64> {
    hull: Hull<T>,
    /// `(M_RB + M_A)^-1`, row by row.
    mass_inverse: [[T; 3]; 3],
    /// The current `(V_cx, V_cz)`, NED.
    current: [T; 2],
    /// `(Z_uu_ds, M_uu_ds)` of a stern plane, whose inputs are `[thrust, delta_s]`; `None`
    /// for the generalised forces `[X, Z, M]`.
    stern: Option<[T; 2]>,
}

impl<T: Real> Body<T> {
    /// The current in body axes, `(u_c, w_c)`, at the pitch whose sine and cosine are `s`,
    /// `c`.
    #[inline(always)]
    fn body_current(&self, s: T, c: T) -> (T, T) {
        let [north, down] = self.current;
        (north * c - down * s, north * s + down * c)
    }

    /// `dx = f(x, u)` ([`Dynamics::deriv`]).
    #[inline(always)]
    pub(crate) fn deriv(&self, x: &[T], u: &[T], dx: &mut [T]) {
        let [surge, w, q, th] = [x[0], x[1], x[2], x[3]];
        // The crate's own sine and cosine (`real`), not the C library's: the same in lanes.
        let (s, c) = th.sin_cos();
        let (u_c, w_c) = self.body_current(s, c);
        let (u_r, w_r) = (surge - u_c, w - w_c);
        let hull = self.hull.force(u_r, w_r, q, s, c);
        let tau = match self.stern {
            None => [u[0], u[1], u[2]],
            Some([z_uu_ds, m_uu_ds]) => {
                let lift = u_r * u_r.abs() * u[1];
                [u[0], z_uu_ds * lift, m_uu_ds * lift]
            }
        };
        let force = [hull[0] + tau[0], hull[1] + tau[1], hull[2] + tau[2]];
        let nu_dot = self
            .mass_inverse
            .map(|row| row[0] * force[0] + row[1] * force[1] + row[2] * force[2]);
        dx[0] = nu_dot[0] - q * w_c;
        dx[1] = nu_dot[1] + q * u_c;
        dx[2] = nu_dot[2];
        dx[3] = q;
        dx[4] = -surge * s + w * c;
        dx[5] = surge * c + w * s;
    }
}

impl Body<V> {
    /// Put `body` in lane `l`; `false` if its inputs are not this one's kind.
    pub(crate) fn set_lane(&mut self, l: usize, body: &Body) -> bool {
        match (&mut self.stern, &body.stern) {
            (Some(to), Some(from)) => to.iter_mut().zip(from).for_each(|(t, v)| t.0[l] = *v),
            (None, None) => {}
            _ => return false,
        }
        self.hull.set_lane(l, &body.hull);
        for (to, from) in self.mass_inverse.iter_mut().zip(&body.mass_inverse) {
            to.iter_mut().zip(from).for_each(|(t, v)| t.0[l] = *v);
        }
        self.current
            .iter_mut()
            .zip(&body.current)
            .for_each(|(t, v)| t.0[l] = *v);
        true
    }

    /// Lanes for bodies of `body`'s kind, every lane `body`.
    pub(crate) fn like(body: &Body) -> Body<V> {
        let mut lanes = Body::<V> {
            stern: body.stern.map(|_| [V::splat(0.0); 2]),
            ..Body::default()
        };
        for l in 0..LANES {
            lanes.set_lane(l, body);
        }
        lanes
    }
}

impl Vehicle {
    /// The vehicle of `model` with the parameter vector `params` ([`Model::parameter_names`]
    /// order).
    ///
    /// Fails on a wrong length, a non-finite value, a non-positive mass, inertia, weight,
    /// buoyancy or actuator limit, a stern-plane limit of 90 degrees or more, or a mass matrix
    /// `M_RB + M_A` that is not positive definite (singular or unphysical added mass).
    pub fn new(model: Model, params: &[f64]) -> Result<Self, CoreError> {
        let names = model.parameter_names();
        if params.len() != names.len() {
            return Err(CoreError::simulation(format!(
                "{} takes {} parameters ({}), got {}",
                model.name(),
                names.len(),
                names.join(", "),
                params.len()
            )));
        }
        for (name, v) in names.iter().zip(params) {
            if !v.is_finite() {
                return Err(CoreError::simulation(format!(
                    "vehicle parameter {name} is {v}; pass a finite value"
                )));
            }
        }
        let positive: &[&str] = match model {
            Model::Mares => &["m", "I_yy", "W", "B", "X_max", "Z_max", "M_max"],
            Model::Remus100 => &["m", "I_yy", "W", "B", "ds_max", "thrust_max"],
        };
        for (name, v) in names.iter().zip(params) {
            if positive.contains(name) && *v <= 0.0 {
                return Err(CoreError::simulation(format!(
                    "vehicle parameter {name} must be positive, got {v}"
                )));
            }
        }
        let hull_params: &[f64; 30] = params[..30].try_into().expect("length checked above");
        let (hull, mass) = Hull::new(hull_params);
        let actuation = match model {
            Model::Mares => Actuation::Generalised {
                limits: [params[30], params[31], params[32]],
            },
            Model::Remus100 => {
                let ds_max = params[32];
                if ds_max >= std::f64::consts::FRAC_PI_2 {
                    return Err(CoreError::simulation(format!(
                        "vehicle parameter ds_max must be below pi/2 rad (90 deg), got {ds_max}"
                    )));
                }
                Actuation::SternPlane {
                    z_uu_ds: params[30],
                    m_uu_ds: params[31],
                    ds_max,
                    thrust_max: params[33],
                }
            }
        };
        // A physical mass matrix is positive definite (kinetic energy); its symmetric part
        // being so also makes M invertible. Cholesky is direct, so no input makes it iterate
        // without end (a symmetric eigensolver would, on an overflowed entry).
        let symmetric = (mass + mass.transpose()) * 0.5;
        let scale = symmetric.diagonal().abs().max();
        let pivot = symmetric
            .cholesky()
            .map(|c| c.l().diagonal().min().powi(2))
            .unwrap_or(0.0);
        if pivot.partial_cmp(&(1e-10 * scale)) != Some(std::cmp::Ordering::Greater) {
            return Err(CoreError::simulation(format!(
                "the mass matrix M_RB + M_A is singular or not positive definite (smallest \
                 Cholesky pivot of its symmetric part {pivot:.6e}); check m, I_yy, x_g, z_g \
                 and the added masses X_udot, Z_wdot, Z_qdot, M_wdot, M_qdot"
            )));
        }
        let mass_inverse = mass.try_inverse().ok_or_else(|| {
            CoreError::simulation("the mass matrix M_RB + M_A is singular; check the masses")
        })?;
        let current = [params[params.len() - 2], params[params.len() - 1]];
        let stern = match actuation {
            Actuation::Generalised { .. } => None,
            Actuation::SternPlane {
                z_uu_ds, m_uu_ds, ..
            } => Some([z_uu_ds, m_uu_ds]),
        };
        let body = Body {
            hull,
            mass_inverse: std::array::from_fn(|i| std::array::from_fn(|j| mass_inverse[(i, j)])),
            current,
            stern,
        };
        Ok(Vehicle {
            model,
            params: params.to_vec(),
            body,
            actuation,
        })
    }

    /// The vehicle at its nominal parameters.
    pub fn nominal(model: Model) -> Self {
        Self::new(model, &model.nominal()).expect("nominal parameters are valid")
    }

    /// Which vehicle this is.
    pub fn model(&self) -> Model {
        self.model
    }

    /// The parameter vector it was built from.
    pub fn params(&self) -> &[f64] {
        &self.params
    }

    /// What its derivative needs.
    pub(crate) fn body(&self) -> &Body {
        &self.body
    }

    /// Symmetric input bounds `|input_j| <= limit_j` (MARES: the generalised-force box of its
    /// thrusters; REMUS 100: thrust, N, and stern-plane angle, rad).
    pub fn input_limits(&self) -> Vec<f64> {
        self.actuation.limits()
    }

    /// The vehicle's own actuator limits. REMUS 100: the box of [`Vehicle::input_limits`].
    /// MARES: its four thrusters behind the allocation of [`crate::mares::allocation`], each
    /// horizontal one limited to `X_max / 2`, each vertical one to `Z_max / 2`, at the lever
    /// arm `M_max / Z_max` (how the three limits were made from 10 N thrusters at 0.45 m): a
    /// heave force and a pitch moment share the vertical thrusters, which the box would not
    /// tell.
    pub fn saturation(&self) -> Saturation {
        let hi = self.input_limits();
        match self.actuation {
            Actuation::Generalised { limits: [x, z, m] } => {
                let mut p = [0.0; mares::N_INPUTS * mares::N_THRUSTERS];
                mares::allocation(m / z, &mut p);
                let f = [x / 2.0, x / 2.0, z / 2.0, z / 2.0];
                Saturation::allocation(
                    mares::N_INPUTS,
                    p.to_vec(),
                    f.map(|v| -v).to_vec(),
                    f.to_vec(),
                )
                .expect("the thruster layout has full row rank and positive limits")
            }
            Actuation::SternPlane { .. } => {
                let lo = hi.iter().map(|v| -v).collect();
                Saturation::boxed(lo, hi).expect("limits are positive (checked in Vehicle::new)")
            }
        }
    }

    /// The analytic Jacobian `(df/dx, df/du)` at `(x, u)`, column-major `6 x 6` and `6 x m`.
    pub fn jacobian(&self, x: &[f64], inputs: &[f64], a: &mut [f64], b: &mut [f64]) {
        let n = N_STATES;
        let m = self.actuation.n_inputs();
        let [u, w, q, th] = [x[0], x[1], x[2], x[3]];
        let (u_c, w_c) = self.body_current(th);
        let (u_r, w_r) = (u - u_c, w - w_c);
        let mut fx = self.body.hull.force_jacobian(u_r, w_r, q, th);
        let (dtau_du, dtau_dinput) = self.actuation.jacobian(u_r, inputs);
        for i in 0..3 {
            fx[(i, 0)] += dtau_du[i];
        }
        // d nu_r / d theta = -d nu_c / d theta = [w_c, -u_c, 0].
        for i in 0..3 {
            fx[(i, 3)] += fx[(i, 0)] * w_c - fx[(i, 1)] * u_c;
        }
        let mass_inverse = Matrix3::from_fn(|i, j| self.body.mass_inverse[i][j]);
        let mut velocity = mass_inverse * fx;
        // nu_c' = [-q w_c, q u_c, 0].
        velocity[(0, 2)] -= w_c;
        velocity[(1, 2)] += u_c;
        velocity[(0, 3)] -= q * u_c;
        velocity[(1, 3)] -= q * w_c;
        let input = mass_inverse * dtau_dinput;
        a.iter_mut().for_each(|v| *v = 0.0);
        for j in 0..4 {
            for i in 0..3 {
                a[i + j * n] = velocity[(i, j)];
            }
        }
        let (s, c) = sin_cos(th);
        a[3 + 2 * n] = 1.0;
        // z' = -u sin th + w cos th, x' = u cos th + w sin th.
        a[4] = -s;
        a[4 + n] = c;
        a[4 + 3 * n] = -u * c - w * s;
        a[5] = c;
        a[5 + n] = s;
        a[5 + 3 * n] = -u * s + w * c;
        b.iter_mut().for_each(|v| *v = 0.0);
        for j in 0..m {
            for i in 0..3 {
                b[i + j * n] = input[(i, j)];
            }
        }
    }

    /// Level-flight trim at surge speed `u0` (m/s), solved by Newton's method with the
    /// analytic Jacobian.
    ///
    /// A fully actuated vehicle (MARES, `[X, Z, M]`) can hold any attitude; its trim is the
    /// level one, `theta = w = 0`, and the unknowns are the three inputs. An underactuated
    /// one (REMUS 100) also solves for `w` and `theta` with `z' = 0`: unknowns `thrust,
    /// delta_s, w, theta`; the iteration starts from the level attitude, and where the
    /// equations have several roots (at low speed a steep nose-down attitude can also hold
    /// the buoyancy with hull lift) it returns the one it reaches. Fails when the
    /// iteration does not converge, when the trim pitch leaves (-90, 90) degrees, or when an
    /// input exceeds its limit (naming it).
    pub fn trim(&self, u0: f64) -> Result<Trim, CoreError> {
        if !u0.is_finite() {
            return Err(CoreError::simulation(format!(
                "trim speed u0 is {u0}; pass a finite speed in m/s"
            )));
        }
        let m = self.actuation.n_inputs();
        // Unknown y_k moves input k (k < m) or state FREE[k - m]; residual rows are the
        // velocity rows and, when w and theta are free, the depth rate.
        let free: &[usize] = if m == 3 { &[] } else { &[1, 3] };
        let rows: &[usize] = if m == 3 { &[0, 1, 2] } else { &[0, 1, 2, 4] };
        let k = m + free.len();
        debug_assert_eq!(k, rows.len());
        let mut x = [u0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut inputs = vec![0.0; m];
        let mut dx = [0.0; N_STATES];
        let mut a = [0.0; N_STATES * N_STATES];
        let mut b = vec![0.0; N_STATES * m];
        let residual = |x: &[f64; N_STATES], inputs: &[f64], dx: &mut [f64; N_STATES]| {
            self.deriv(x, inputs, dx);
            rows.iter().map(|&r| dx[r] * dx[r]).sum::<f64>().sqrt()
        };
        let mut norm = residual(&x, &inputs, &mut dx);
        if !norm.is_finite() {
            return Err(CoreError::simulation(format!(
                "no trim of {} at u0 = {u0} m/s: the dynamics overflow there; pass a speed \
                 of the order of the nominal {} m/s",
                self.model.name(),
                self.model.nominal_speed()
            )));
        }
        for _ in 0..100 {
            if norm <= 1e-13 {
                return self.checked_trim(u0, x, inputs);
            }
            self.jacobian(&x, &inputs, &mut a, &mut b);
            let jac = nalgebra::DMatrix::from_fn(k, k, |i, j| {
                let r = rows[i];
                if j < m {
                    b[r + j * N_STATES]
                } else {
                    a[r + free[j - m] * N_STATES]
                }
            });
            let rhs = nalgebra::DVector::from_iterator(k, rows.iter().map(|&r| -dx[r]));
            let step = jac
                .lu()
                .solve(&rhs)
                .filter(|s| s.iter().all(|v| v.is_finite()));
            let Some(step) = step else {
                return Err(CoreError::simulation(format!(
                    "no trim of {} at u0 = {u0} m/s: the trim equations are singular there \
                     (stern planes need forward speed)",
                    self.model.name()
                )));
            };
            // Backtracking keeps Newton from overshooting where the drag and lift terms are
            // strongly nonlinear.
            let mut scale = 1.0;
            loop {
                let mut xt = x;
                let mut it = inputs.clone();
                for j in 0..k {
                    if j < m {
                        it[j] += scale * step[j];
                    } else {
                        xt[free[j - m]] += scale * step[j];
                    }
                }
                let nt = residual(&xt, &it, &mut dx);
                if nt < norm || scale < 1e-4 {
                    (x, inputs, norm) = (xt, it, nt);
                    break;
                }
                scale *= 0.5;
            }
            if x[3].abs() >= std::f64::consts::FRAC_PI_2 {
                break;
            }
        }
        // A heavier or faster vehicle's rounding floor can sit above the early exit: Newton
        // then stalls converged, which is a trim, not a failure.
        if norm <= 1e-9 {
            return self.checked_trim(u0, x, inputs);
        }
        Err(CoreError::simulation(format!(
            "no level trim of {} at u0 = {u0} m/s: Newton's method did not converge \
             (residual {norm:.3e}); try a speed nearer the nominal {} m/s",
            self.model.name(),
            self.model.nominal_speed()
        )))
    }

    fn checked_trim(&self, u0: f64, x: [f64; 6], inputs: Vec<f64>) -> Result<Trim, CoreError> {
        if x[3].abs() >= std::f64::consts::FRAC_PI_2 {
            return Err(CoreError::simulation(format!(
                "no level trim of {} at u0 = {u0} m/s: the solution has pitch {} rad",
                self.model.name(),
                x[3]
            )));
        }
        let names = self.model.input_names();
        for ((name, v), limit) in names.iter().zip(&inputs).zip(self.input_limits()) {
            if v.abs() > limit {
                return Err(CoreError::simulation(format!(
                    "the level trim of {} at u0 = {u0} m/s that Newton's method reaches from \
                     the level attitude needs {name} = {v:.6}, beyond the limit {limit:.6}; \
                     try another speed (a stern plane loses authority as u0^2)",
                    self.model.name()
                )));
            }
        }
        Ok(Trim {
            u0,
            state: x,
            inputs,
        })
    }

    /// The current in body axes, `(u_c, w_c)`, at pitch `th`.
    fn body_current(&self, th: f64) -> (f64, f64) {
        let (s, c) = sin_cos(th);
        self.body.body_current(s, c)
    }

    /// The linearisation about `trim`: `(A, B)` column-major, `5 x 5` and `5 x m`, in the
    /// deviations of `u, w, q, theta, z` (`x` dropped: nothing depends on it).
    pub fn linearize(&self, trim: &Trim) -> (Vec<f64>, Vec<f64>) {
        let (n, r) = (N_STATES, N_LINEAR_STATES);
        let m = self.actuation.n_inputs();
        let mut a6 = [0.0; N_STATES * N_STATES];
        let mut b6 = vec![0.0; N_STATES * m];
        self.jacobian(&trim.state, &trim.inputs, &mut a6, &mut b6);
        let a = (0..r * r).map(|k| a6[k % r + (k / r) * n]).collect();
        let b = (0..r * m).map(|k| b6[k % r + (k / r) * n]).collect();
        (a, b)
    }
}

impl Dynamics for Vehicle {
    fn n_states(&self) -> usize {
        N_STATES
    }

    fn n_inputs(&self) -> usize {
        self.actuation.n_inputs()
    }

    fn deriv(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
        self.body.deriv(x, u, dx);
    }

    fn along_track(&self) -> Option<usize> {
        Some(N_STATES - 1)
    }

    fn vehicle(&self) -> Option<&Vehicle> {
        Some(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::uniform;
    use rand_chacha::rand_core::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    const MODELS: [Model; 2] = [Model::Mares, Model::Remus100];

    /// A state and inputs around the trim, far enough from it that every nonlinear term
    /// (signs of |u|, |w|, |q| included) matters.
    fn random_point(v: &Vehicle, rng: &mut ChaCha8Rng) -> ([f64; 6], Vec<f64>) {
        let mut r = |lo: f64, hi: f64| lo + (hi - lo) * uniform(rng);
        let x = [
            r(0.3, 2.0),
            r(-0.5, 0.5),
            r(-0.5, 0.5),
            r(-0.8, 0.8),
            r(-5.0, 5.0),
            r(-10.0, 10.0),
        ];
        let inputs = v.input_limits().iter().map(|l| r(-l, *l)).collect();
        (x, inputs)
    }

    #[test]
    fn parameter_tables_follow_the_names() {
        for model in MODELS {
            let names: Vec<_> = model.parameters().iter().map(|p| p.name).collect();
            assert_eq!(names, model.parameter_names(), "{model:?}");
        }
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for model in MODELS {
            let mut p = model.nominal();
            let k = p.len();
            (p[k - 2], p[k - 1]) = (0.4, -0.15);
            for v in [Vehicle::nominal(model), Vehicle::new(model, &p).unwrap()] {
                let m = v.n_inputs();
                for _ in 0..20 {
                    let (x, inputs) = random_point(&v, &mut rng);
                    let mut a = [0.0; 36];
                    let mut b = vec![0.0; 6 * m];
                    v.jacobian(&x, &inputs, &mut a, &mut b);
                    let column = |plus: &[f64; 6], minus: &[f64; 6], up: &[f64], um: &[f64], h| {
                        let (mut fp, mut fm) = ([0.0; 6], [0.0; 6]);
                        v.deriv(plus, up, &mut fp);
                        v.deriv(minus, um, &mut fm);
                        (0..6)
                            .map(|i| (fp[i] - fm[i]) / (2.0 * h))
                            .collect::<Vec<_>>()
                    };
                    let check = |analytic: &[f64], numeric: &[f64], what: String| {
                        let scale = numeric.iter().fold(1.0f64, |s, v| s.max(v.abs()));
                        for i in 0..6 {
                            let err = (analytic[i] - numeric[i]).abs() / scale;
                            assert!(
                                err < 1e-6,
                                "{model:?} {what} row {i}: {analytic:?} vs {numeric:?}"
                            );
                        }
                    };
                    for j in 0..6 {
                        let h = 1e-6 * x[j].abs().max(1.0);
                        let (mut xp, mut xm) = (x, x);
                        xp[j] += h;
                        xm[j] -= h;
                        check(
                            &a[6 * j..6 * j + 6],
                            &column(&xp, &xm, &inputs, &inputs, h),
                            format!("dx{j}"),
                        );
                    }
                    for j in 0..m {
                        let h = 1e-6 * inputs[j].abs().max(1.0);
                        let (mut up, mut um) = (inputs.clone(), inputs.clone());
                        up[j] += h;
                        um[j] -= h;
                        check(
                            &b[6 * j..6 * j + 6],
                            &column(&x, &x, &up, &um, h),
                            format!("du{j}"),
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn trim_is_an_equilibrium() {
        for model in MODELS {
            let v = Vehicle::nominal(model);
            for u0 in [0.5, model.nominal_speed(), 2.0] {
                let trim = v.trim(u0).unwrap();
                let mut dx = [0.0; 6];
                v.deriv(&trim.state, &trim.inputs, &mut dx);
                for i in 0..5 {
                    assert!(dx[i].abs() < 1e-10, "{model:?} u0 {u0}: dx = {dx:?}");
                }
                assert!(
                    (dx[5] - u0 * trim.state[3].cos() - trim.state[1] * trim.state[3].sin()).abs()
                        < 1e-12
                );
                assert_eq!(trim.state[0], u0);
            }
        }
    }

    #[test]
    fn mares_linearisation_is_the_paper_matrix_with_fossen_kinematics() {
        let v = Vehicle::nominal(Model::Mares);
        let trim = v.trim(1.0).unwrap();
        let (a, b) = v.linearize(&trim);
        let mut paper_a = [0.0; 25];
        let mut paper_b = [0.0; 15];
        crate::mares::diving_model(&crate::mares::nominal(), &mut paper_a, &mut paper_b);
        for j in 0..5 {
            for i in 0..3 {
                let (got, want) = (a[i + 5 * j], paper_a[i + 5 * j]);
                assert!(
                    (got - want).abs() < 1e-12,
                    "A[{i},{j}] = {got}, paper {want}"
                );
            }
        }
        for k in 0..15 {
            assert!((b[k] - paper_b[k]).abs() < 1e-15, "B entry {k}");
        }
        // Fossen's kinematic row z' = w - u0 theta, not the paper's + theta.
        let z_row: Vec<f64> = (0..5).map(|j| a[4 + 5 * j]).collect();
        assert_eq!(z_row, [0.0, 1.0, 0.0, -1.0, 0.0]);
        assert_eq!(trim.state[1], 0.0);
        assert_eq!(trim.state[3], 0.0);
    }

    #[test]
    fn remus_trim_holds_the_net_buoyancy_with_lift() {
        let nominal = Model::Remus100.nominal();
        let (w_index, b_index, x_uu) = (4, 5, nominal[12]);
        let u0 = Model::Remus100.nominal_speed();
        let trim_with = |weight: f64, buoyancy: f64| {
            let mut p = nominal.clone();
            (p[w_index], p[b_index]) = (weight, buoyancy);
            Vehicle::new(Model::Remus100, &p).unwrap().trim(u0).unwrap()
        };
        // Neutral: level, planes at zero, thrust equal to the axial drag.
        let level = trim_with(nominal[b_index], nominal[b_index]);
        assert_eq!([level.state[1], level.state[3], level.inputs[1]], [0.0; 3]);
        assert!((level.inputs[0] + x_uu * u0 * u0).abs() < 1e-12);
        // Positively buoyant (Prestero's W < B): the stern plane pushes down (Z_uu_ds ds > 0)
        // and the flight path stays horizontal; heavy, it pushes up.
        let z_uu_ds = nominal[30];
        for (weight, buoyancy, down) in [
            (nominal[4], nominal[5], true),
            (nominal[5], nominal[4], false),
        ] {
            let trim = trim_with(weight, buoyancy);
            let ds = trim.inputs[1];
            assert_eq!(
                z_uu_ds * ds > 0.0,
                down,
                "W {weight}, B {buoyancy}: ds {ds}"
            );
            assert!((trim.state[1] - u0 * trim.state[3].tan()).abs() < 1e-12);
            assert!((trim.inputs[0] + x_uu * u0 * u0).abs() < 0.1 * level.inputs[0]);
        }
    }

    #[test]
    fn a_trim_carried_by_a_horizontal_current_stays_an_equilibrium() {
        for model in MODELS {
            let still = Vehicle::nominal(model);
            let trim = still.trim(model.nominal_speed()).unwrap();
            let mut p = model.nominal();
            let k = p.len();
            let drift = 0.35;
            p[k - 2] = drift;
            let v = Vehicle::new(model, &p).unwrap();
            // The same motion relative to the water: nu = nu_r + nu_c(theta).
            let (u_c, w_c) = v.body_current(trim.state[3]);
            let mut x = trim.state;
            x[0] += u_c;
            x[1] += w_c;
            let mut dx = [0.0; 6];
            v.deriv(&x, &trim.inputs, &mut dx);
            for i in 0..5 {
                assert!(dx[i].abs() < 1e-10, "{model:?}: {dx:?}");
            }
            let mut still_dx = [0.0; 6];
            still.deriv(&trim.state, &trim.inputs, &mut still_dx);
            assert!((dx[5] - still_dx[5] - drift).abs() < 1e-12, "ground speed");
        }
    }

    /// Without added mass or damping the water exerts no force, so the current cannot change
    /// the motion over ground (at any pitch rate, where `nu_c'` matters).
    #[test]
    fn a_body_without_hydrodynamics_ignores_the_current() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for model in MODELS {
            let mut p = model.nominal();
            for (k, name) in HULL_PARAMETERS.iter().enumerate() {
                if !["m", "I_yy", "x_g", "z_g", "W", "B"].contains(name) {
                    p[k] = 0.0;
                }
            }
            p[4] = p[5]; // W = B
            p[2] = 0.05; // x_g, so that every rigid-body Coriolis term acts
            let dry = Vehicle::new(model, &p).unwrap();
            let k = p.len();
            (p[k - 2], p[k - 1]) = (0.6, -0.2);
            let wet = Vehicle::new(model, &p).unwrap();
            for _ in 0..10 {
                let (x, _) = random_point(&dry, &mut rng);
                // Planes at zero: they act on the relative flow (a control surface is
                // hydrodynamics too).
                let thrust = &[1.0, 0.0, 0.5][..dry.n_inputs()];
                let (mut a, mut b) = ([0.0; 6], [0.0; 6]);
                dry.deriv(&x, thrust, &mut a);
                wet.deriv(&x, thrust, &mut b);
                for i in 0..6 {
                    assert!((a[i] - b[i]).abs() < 1e-12, "{model:?} {i}: {a:?} vs {b:?}");
                }
            }
        }
    }

    #[test]
    fn own_actuators_are_the_remus_box_and_the_mares_thrusters() {
        let v = Vehicle::nominal(Model::Remus100);
        let hi = v.input_limits();
        let lo = hi.iter().map(|h| -h).collect();
        assert_eq!(v.saturation(), Saturation::Box { lo, hi });
        // MARES: the same four 10 N thrusters as the paper model's thruster saturation, so a
        // full heave force leaves no pitch moment (the box would allow both at once).
        let sat = Vehicle::nominal(Model::Mares).saturation();
        let mut p = [0.0; 12];
        mares::allocation(0.45, &mut p);
        let limit = mares::THRUSTER_LIMIT;
        let thrusters =
            Saturation::allocation(3, p.to_vec(), vec![-limit; 4], vec![limit; 4]).unwrap();
        let (mut u, mut flags, mut scratch) = ([0.0; 3], [false; 3], [0.0; 4]);
        let (mut u2, mut flags2, mut scratch2) = ([0.0; 3], [false; 3], [0.0; 4]);
        for cmd in [[30.0, 20.0, 9.0], [1.0, -3.0, 0.5], [-25.0, 15.0, -8.0]] {
            sat.apply(&cmd, &mut u, &mut flags, &mut scratch);
            thrusters.apply(&cmd, &mut u2, &mut flags2, &mut scratch2);
            for j in 0..3 {
                assert!((u[j] - u2[j]).abs() < 1e-12, "{cmd:?}: {u:?} vs {u2:?}");
            }
        }
        sat.apply(&[0.0, 20.0, 9.0], &mut u, &mut flags, &mut scratch);
        assert!(u[2].abs() < 9.0 - 1.0, "{u:?}");
    }

    #[test]
    fn trim_beyond_the_limits_names_the_input() {
        let mut p = Model::Remus100.nominal();
        p[32] = 1e-3; // ds_max
        let err = Vehicle::new(Model::Remus100, &p)
            .unwrap()
            .trim(1.54)
            .unwrap_err();
        assert!(err.message.contains("delta_s"), "{}", err.message);
        let err = Vehicle::nominal(Model::Remus100).trim(0.0).unwrap_err();
        assert!(err.message.contains("singular"), "{}", err.message);
    }

    #[test]
    fn bad_parameters_are_typed_errors() {
        let base = Model::Remus100.nominal();
        let with = |k: usize, v: f64| {
            let mut p = base.clone();
            p[k] = v;
            Vehicle::new(Model::Remus100, &p).unwrap_err()
        };
        assert!(with(0, f64::NAN).message.contains("m is NaN"));
        assert!(with(1, -1.0).message.contains("I_yy must be positive"));
        assert!(with(7, 40.0).message.contains("mass matrix"));
        let count = Model::Mares.parameter_names().len().to_string();
        let err = Vehicle::new(Model::Mares, &base).unwrap_err();
        assert!(err.message.contains(&count), "{}", err.message);
        assert!(Model::from_name("nautilus").is_err());
    }
}
