//! The MARES AUV diving model of the reference paper, in physical parameters.
//!
//! `A = M^-1 D` row by row: each hydrodynamic derivative divided by the mass (or inertia,
//! including added mass) of its degree of freedom, so that mass uncertainty scales a whole
//! row as it does physically. At the nominal parameters this reproduces the paper's eq. (21)
//! exactly (every nominal derivative is the paper's entry times its mass, and the division
//! rounds back to the entry). The kinematic rows are the paper's: `theta' = q` and
//! `z' = w + u0 * theta` (the paper's sign convention).
//!
//! The inputs are the generalised forces `tau = [X, Z, M]` (surge force N, heave force N,
//! pitch moment N m); `B = diag(1/m11, 1/m33, 1/m55)` on the velocity rows.

/// Number of states `[u, w, q, theta, z]` and inputs `[X, Z, M]`.
pub const N_STATES: usize = 5;
pub const N_INPUTS: usize = 3;
/// Number of thrusters `[F1, F2, F3, F4]` (horizontal left, right; vertical rear, front).
pub const N_THRUSTERS: usize = 4;

/// Names of the diving model's states and inputs, in matrix order.
pub const STATE_NAMES: [&str; N_STATES] = ["u", "w", "q", "theta", "z"];
pub const INPUT_NAMES: [&str; N_INPUTS] = ["X", "Z", "M"];

/// Saturation of each thruster, N (estimate).
pub const THRUSTER_LIMIT: f64 = 10.0;

/// Parameter order of [`diving_model`] and of the Monte Carlo sweeps.
pub const PARAMETER_NAMES: [&str; 11] = [
    "m11", "m33", "m55", "X_u", "X_q", "Z_w", "Z_theta", "M_u", "M_q", "u0", "l_v",
];

/// Nominal values (see the Python `MaresParameters` for units and provenance).
pub fn nominal() -> [f64; 11] {
    let (m11, m33, m55) = (33.04, 62.25, 6.68);
    [
        m11,
        m33,
        m55,
        -0.12 * m11,
        0.0006 * m11,
        -1.5483 * m33,
        -0.9782 * m33,
        0.0032 * m55,
        -1.5858 * m55,
        1.0,
        0.45,
    ]
}

/// `(A, B)` column-major, `5 x 5` and `5 x 3`.
pub fn diving_model(p: &[f64; 11], a: &mut [f64], b: &mut [f64]) {
    let [m11, m33, m55, x_u, x_q, z_w, z_theta, m_u, m_q, u0, _l_v] = *p;
    let n = N_STATES;
    a.iter_mut().for_each(|v| *v = 0.0);
    b.iter_mut().for_each(|v| *v = 0.0);
    let mut set = |i: usize, j: usize, v: f64| a[i + j * n] = v;
    set(0, 0, x_u / m11);
    set(0, 2, x_q / m11);
    set(1, 1, z_w / m33);
    set(1, 3, z_theta / m33);
    set(2, 0, m_u / m55);
    set(2, 2, m_q / m55);
    set(3, 2, 1.0);
    set(4, 1, 1.0);
    set(4, 3, u0);
    b[0] = 1.0 / m11;
    b[1 + n] = 1.0 / m33;
    b[2 + 2 * n] = 1.0 / m55;
}

/// Thruster allocation `tau = P f` (`3 x 4`, column-major): `X = F1 + F2`, `Z = F3 + F4`,
/// `M = l_v (F3 - F4)`.
pub fn allocation(l_v: f64, p: &mut [f64]) {
    p.iter_mut().for_each(|v| *v = 0.0);
    let r = N_INPUTS;
    p[0] = 1.0; // X <- F1
    p[r] = 1.0; // X <- F2
    p[1 + 2 * r] = 1.0; // Z <- F3
    p[1 + 3 * r] = 1.0; // Z <- F4
    p[2 + 2 * r] = l_v; // M <- F3 (rear)
    p[2 + 3 * r] = -l_v; // M <- F4 (front)
}

/// The paper's Table 2 "Desired" eigenvalues of the 7-state tracking loop.
pub const PAPER_EIGENVALUES: [f64; 7] = [-2.0, -5.0, -3.0, -2.5, -3.5, -1.5, -1.7];

/// The paper's Table 3 desired eigenvectors, column-major 7 x 7 (rows `u, w, q, theta, z,
/// xi_theta, xi_z`), NaN = free.
pub fn paper_eigenvectors() -> Vec<crate::Complex> {
    let x = f64::NAN;
    let rows = [
        [x, 1.0, 0.0, x, 1.0, 0.0, 0.0],
        [x, x, x, 0.0, x, x, x],
        [x, x, x, x, x, x, x],
        [0.0, x, x, 1.0, x, 0.0, x],
        [x, 0.0, x, x, x, x, 0.0],
        [1.0, x, 1.0, x, x, 1.0, x],
        [x, 1.0, 1.0, x, x, 0.0, 1.0],
    ];
    (0..49)
        .map(|k| crate::Complex::new(rows[k % 7][k / 7], 0.0))
        .collect()
}

/// The paper's 7-state tracking plant at nominal parameters: the diving model with
/// `xi_theta' = r_theta - theta` and `xi_z' = r_z - z`. Returns column-major `(A, B, G, E)`.
pub fn paper_plant() -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut a5 = [0.0; N_STATES * N_STATES];
    let mut b5 = [0.0; N_STATES * N_INPUTS];
    diving_model(&nominal(), &mut a5, &mut b5);
    tracking_plant(&a5, &b5, N_INPUTS)
}

/// The paper's tracking plant of any pitch-depth model: `(A, B)` of the states `u, w, q,
/// theta, z` (column-major, `5 x 5` and `5 x m`) with the integrators `xi_theta' = r_theta -
/// theta` and `xi_z' = r_z - z`. Returns column-major `(A, B, G, E)`, 7 states, tracking
/// `theta` and `z`.
pub(crate) fn tracking_plant(
    a5: &[f64],
    b5: &[f64],
    m: usize,
) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let (n, np) = (7, N_STATES);
    let mut a = vec![0.0; n * n];
    let mut b = vec![0.0; n * m];
    for j in 0..np {
        a[j * n..j * n + np].copy_from_slice(&a5[j * np..(j + 1) * np]);
    }
    for j in 0..m {
        b[j * n..j * n + np].copy_from_slice(&b5[j * np..(j + 1) * np]);
    }
    a[5 + 3 * n] = -1.0;
    a[6 + 4 * n] = -1.0;
    let mut g = vec![0.0; n * 2];
    g[5] = 1.0;
    g[6 + n] = 1.0;
    let mut e = vec![0.0; 2 * n];
    e[3 * 2] = 1.0;
    e[1 + 4 * 2] = 1.0;
    (a, b, g, e)
}

/// The paper's Table 2/3 design (CLS) on the nominal 7-state plant as a closed loop, `u = -K x`.
pub fn paper_closed_loop(saturation: crate::simulate::Saturation) -> crate::simulate::ClosedLoop {
    let (a, b, g, e) = paper_plant();
    let eigenvalues = PAPER_EIGENVALUES.map(|r| crate::Complex::new(r, 0.0));
    let desired = paper_eigenvectors();
    let design = crate::Designer::new()
        .design(&crate::Problem {
            n: 7,
            m: N_INPUTS,
            a: &a,
            b: &b,
            eigenvalues: &eigenvalues,
            desired: Some(&desired),
            weights: None,
            method: crate::Method::Cls,
            // The paper's own method: least squares, no conditioning step.
            free: crate::Free::MinNorm,
            state_names: &[],
        })
        .expect("the paper's design is achievable");
    crate::simulate::ClosedLoop {
        n: 7,
        m: N_INPUTS,
        p: 2,
        a,
        b,
        g,
        e,
        k: design.k,
        saturation,
        lag: None,
        sampling: None,
        anti_windup: None,
        feedforward: None,
    }
}

/// Parameters that must be positive for the model to be physical (masses, inertia, lever).
pub const POSITIVE_PARAMETERS: [&str; 4] = ["m11", "m33", "m55", "l_v"];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nominal_reproduces_paper_matrix_exactly() {
        let mut a = [0.0; 25];
        let mut b = [0.0; 15];
        diving_model(&nominal(), &mut a, &mut b);
        let paper = [
            [-0.12, 0.0, 0.0006, 0.0, 0.0],
            [0.0, -1.5483, 0.0, -0.9782, 0.0],
            [0.0032, 0.0, -1.5858, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 1.0, 0.0],
        ];
        for i in 0..5 {
            for j in 0..5 {
                assert_eq!(a[i + j * 5], paper[i][j], "A[{i},{j}]");
            }
        }
        assert_eq!(b[0], 1.0 / 33.04);
    }
}
