//! Binding of the RK4 closed-loop simulator and of reference-signal evaluation.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use mares_ea_core::antiwindup::{AntiWindup, Law, Windup};
use mares_ea_core::dynamics::Dynamics;
use mares_ea_core::feedforward::{Feedforward, FeedforwardKind};
use mares_ea_core::metrics::{
    Metrics, MetricsAccumulator, INPUT_METRIC_NAMES, OUTPUT_METRIC_NAMES,
};
use mares_ea_core::reference::{GridReference, Side, Signal};
use mares_ea_core::sampled::{transition, Sampling};
use mares_ea_core::simulate::{
    recording_bytes, simulate as run, ClosedLoop, Recording, RunOptions, Saturation,
    MAX_RECORDING_BYTES,
};
use mares_ea_core::truth::{simulate_truth, Truth};
use mares_ea_core::ErrorKind;

use crate::convert::{col_major, count, to_numpy, vec_f64};
use crate::vehicle::PyVehicle;
use crate::{to_py_err, SimulationError};

/// One component of a reference: `(times, left, right, tail_slope)`.
pub type Component = (Vec<f64>, Vec<f64>, Vec<f64>, f64);

pub fn signal(parts: Vec<Component>) -> PyResult<Signal> {
    let signals = parts
        .into_iter()
        .map(|(t, l, r, s)| Signal::new(t, l, r, s))
        .collect::<Result<Vec<_>, _>>()
        .map_err(to_py_err)?;
    Ok(if signals.is_empty() {
        Signal::constant(0.0)
    } else {
        Signal::sum(&signals)
    })
}

/// Values of a reference at times `t` (left or right limits at breakpoints).
#[pyfunction]
#[pyo3(signature = (parts, t, side="right"))]
pub fn reference_values<'py>(
    py: Python<'py>,
    parts: Vec<Component>,
    t: PyReadonlyArray1<'py, f64>,
    side: &str,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let side = match side {
        "left" => Side::Left,
        "right" => Side::Right,
        other => {
            return Err(SimulationError::new_err(format!(
                "side must be 'left' or 'right', got {other:?}"
            )))
        }
    };
    let s = signal(parts)?;
    Ok(vec_f64(&t)?
        .iter()
        .map(|&ti| s.value(ti, side))
        .collect::<Vec<f64>>()
        .into_pyarray(py))
}

pub fn saturation_from(
    m: usize,
    bounds: Option<(Vec<f64>, Vec<f64>)>,
    allocation: Option<PyReadonlyArray2<'_, f64>>,
) -> PyResult<Saturation> {
    match (bounds, allocation) {
        (None, _) => Ok(Saturation::None),
        (Some((lo, hi)), None) => {
            if lo.len() != m {
                return Err(SimulationError::new_err(format!(
                    "{} input bounds for {m} inputs",
                    lo.len()
                )));
            }
            Saturation::boxed(lo, hi).map_err(to_py_err)
        }
        (Some((lo, hi)), Some(p)) => {
            let (rows, _, p) = col_major(&p)?;
            if rows != m {
                return Err(SimulationError::new_err(format!(
                    "allocation matrix has {rows} rows for {m} inputs"
                )));
            }
            Saturation::allocation(m, p, lo, hi).map_err(to_py_err)
        }
    }
}

/// A sampled controller's `(Ts, delay, measured states)` as the Python layer passes it.
pub type SamplingSpec = (f64, usize, usize);

/// Anti-windup's `(law, back-calculation gain, plant states)` as the Python layer passes it.
pub type AntiWindupSpec = (String, f64, usize);

/// The law named `name` (`"back_calculation"` with `gain`, or `"conditioning"`, which has
/// none); the Python layer has checked it, so another name is its bug, still typed.
pub fn anti_windup_law(name: &str, gain: f64) -> PyResult<Law> {
    match name {
        "back_calculation" => Ok(Law::BackCalculation { gain }),
        "conditioning" => Ok(Law::Conditioning),
        _ => Err(crate::SimulationError::new_err(format!(
            "anti_windup must be 'back_calculation' or 'conditioning', got {name:?}"
        ))),
    }
}

/// The reference feedforward of a loop `(A, B, E, K)` whose first `measured` states are the
/// plant's (see `mares_ea.feedforward`): `N_x0, N_x1, N_u0, N_u1, N_u2` and the command gains
/// `F0, F1` of `u = -K x + F0 r + F1 r'` (`kind` "full"), `u = -K x + F0 r_s + F1 r'`
/// (`kind` "ramp", `r_s` the reference's ramp part) or the reference model's
/// `u = -K x + F0 r_m + F1 v_f + N_u2 a` (`kind` "model", time constant `tau`).
#[pyclass(frozen, name = "Feedforward", module = "mares_ea._core")]
pub struct PyFeedforward {
    pub inner: Feedforward,
    m: usize,
    p: usize,
}

#[pymethods]
impl PyFeedforward {
    #[new]
    #[pyo3(signature = (a, b, e, k, measured, kind="full", tau=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        a: PyReadonlyArray2<'_, f64>,
        b: PyReadonlyArray2<'_, f64>,
        e: PyReadonlyArray2<'_, f64>,
        k: PyReadonlyArray2<'_, f64>,
        measured: i64,
        kind: &str,
        tau: Option<f64>,
    ) -> PyResult<Self> {
        let law = match (kind, tau) {
            ("full", None) => FeedforwardKind::Full,
            ("ramp", None) => FeedforwardKind::Ramp,
            ("model", Some(tau)) => FeedforwardKind::Model { tau },
            ("model", None) => {
                return Err(SimulationError::new_err(
                    "the 'model' feedforward needs the reference model's time constant tau (s)",
                ))
            }
            ("full" | "ramp", Some(_)) => {
                return Err(SimulationError::new_err(format!(
                    "tau is the 'model' law's time constant; the {kind:?} law has none"
                )))
            }
            _ => {
                return Err(SimulationError::new_err(format!(
                    "the feedforward kind must be 'full', 'ramp' or 'model', got {kind:?}"
                )))
            }
        };
        // Signed, so a negative count is this error rather than an OverflowError.
        let measured = usize::try_from(measured).map_err(|_| {
            SimulationError::new_err(format!(
                "measured must be the number of plant states (>= 0), got {measured}"
            ))
        })?;
        let (n, _, a) = col_major(&a)?;
        let (_, m, b) = col_major(&b)?;
        let (p, _, e) = col_major(&e)?;
        let (_, _, k) = col_major(&k)?;
        let cl = ClosedLoop {
            n,
            m,
            p,
            a,
            b,
            g: vec![0.0; n * p],
            e,
            k,
            saturation: Saturation::None,
            lag: None,
            sampling: None,
            anti_windup: None,
            feedforward: None,
        };
        cl.validate().map_err(to_py_err)?;
        let inner = Feedforward::new(&cl, measured, ErrorKind::Simulation)
            .map_err(to_py_err)?
            .with_kind(law);
        inner.validate(n, m, p).map_err(to_py_err)?;
        Ok(Self { inner, m, p })
    }

    /// The law: "full" (`F0` on the reference), "ramp" (on its ramp part) or "model" (on
    /// the reference model).
    #[getter]
    fn kind(&self) -> &'static str {
        match self.inner.kind {
            FeedforwardKind::Full => "full",
            FeedforwardKind::Ramp => "ramp",
            FeedforwardKind::Model { .. } => "model",
        }
    }

    /// The model law's time constant, s (`None` for the other laws).
    #[getter]
    fn tau(&self) -> Option<f64> {
        match self.inner.kind {
            FeedforwardKind::Model { tau } => Some(tau),
            _ => None,
        }
    }

    #[getter]
    #[allow(non_snake_case)]
    fn N_u2<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.m, self.p, &self.inner.nu2)
    }

    /// Plant states the feedforward holds.
    #[getter]
    fn measured(&self) -> usize {
        self.inner.measured
    }

    #[getter]
    #[allow(non_snake_case)]
    fn N_x0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.inner.measured, self.p, &self.inner.nx0)
    }

    #[getter]
    #[allow(non_snake_case)]
    fn N_x1<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.inner.measured, self.p, &self.inner.nx1)
    }

    #[getter]
    #[allow(non_snake_case)]
    fn N_u0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.m, self.p, &self.inner.nu0)
    }

    #[getter]
    #[allow(non_snake_case)]
    fn N_u1<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.m, self.p, &self.inner.nu1)
    }

    #[getter]
    #[allow(non_snake_case)]
    fn F0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.m, self.p, &self.inner.f0)
    }

    #[getter]
    #[allow(non_snake_case)]
    fn F1<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_numpy(py, self.m, self.p, &self.inner.f1)
    }
}

/// The closed loop of `[A, B, G, E, K]` with its saturation, lag, sampling, anti-windup and
/// feedforward (shapes checked by [`ClosedLoop::validate`] where it runs).
#[allow(clippy::too_many_arguments)]
pub fn closed_loop(
    matrices: [&PyReadonlyArray2<'_, f64>; 5],
    bounds: Option<(Vec<f64>, Vec<f64>)>,
    allocation: Option<PyReadonlyArray2<'_, f64>>,
    lag: Option<Vec<f64>>,
    sampling: Option<SamplingSpec>,
    anti_windup: Option<AntiWindupSpec>,
    feedforward: Option<Bound<'_, PyFeedforward>>,
) -> PyResult<ClosedLoop> {
    let [a, b, g, e, k] = matrices;
    let (n, _, a) = col_major(a)?;
    let (_, m, b) = col_major(b)?;
    let (_, p, g) = col_major(g)?;
    let (_, _, e) = col_major(e)?;
    let (_, _, k) = col_major(k)?;
    Ok(ClosedLoop {
        n,
        m,
        p,
        a,
        b,
        g,
        e,
        k,
        saturation: saturation_from(m, bounds, allocation)?,
        lag,
        sampling: sampling.map(|(period, delay, measured)| Sampling {
            period,
            delay,
            measured,
        }),
        anti_windup: anti_windup
            .map(|(law, gain, measured)| {
                anti_windup_law(&law, gain).map(|law| AntiWindup { law, measured })
            })
            .transpose()?,
        feedforward: feedforward.map(|f| f.get().inner.clone()),
    })
}

pub fn metrics_dict<'py>(py: Python<'py>, m: &Metrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let mut flat = vec![
        0.0;
        m.outputs.len() * OUTPUT_METRIC_NAMES.len()
            + m.inputs.len() * INPUT_METRIC_NAMES.len()
    ];
    m.flatten(&mut flat);
    d.set_item("values", flat)?;
    d.set_item("output_names", OUTPUT_METRIC_NAMES.to_vec())?;
    d.set_item("input_names", INPUT_METRIC_NAMES.to_vec())?;
    Ok(d)
}

/// A truth model for a run: the vehicle, its trim state and input, and the vehicle state
/// index of each of the controller's plant states.
pub type TruthSpec<'py> = (Bound<'py, PyVehicle>, Vec<f64>, Vec<f64>, Vec<usize>);

/// The core's view of a run's truth model (borrowed from the Python objects, so that the
/// run can go on without the GIL).
pub fn truth_view<'a>(spec: &'a Option<TruthSpec<'_>>) -> Option<Truth<'a>> {
    spec.as_ref().map(|(v, x_trim, u_trim, states)| Truth {
        plant: v.get().core(),
        x_trim,
        u_trim,
        states,
    })
}

/// The one-period transition matrix of the sampled loop `(A, B, K)` with `sampling`
/// ([`mares_ea_core::sampled::transition`]).
#[pyfunction]
pub fn sampled_transition<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    k: PyReadonlyArray2<'py, f64>,
    sampling: SamplingSpec,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (n, na, a) = col_major(&a)?;
    let (nb, m, b) = col_major(&b)?;
    let (mk, nk, k) = col_major(&k)?;
    if na != n || nb != n || mk != m || nk != n {
        return Err(SimulationError::new_err(format!(
            "A is {n} x {na}, B {nb} x {m} and K {mk} x {nk}: need n x n, n x m and m x n"
        )));
    }
    if a.iter().chain(&b).chain(&k).any(|v| !v.is_finite()) {
        return Err(SimulationError::new_err("A, B and K must be finite"));
    }
    let (period, delay, measured) = sampling;
    let s = Sampling {
        period,
        delay,
        measured,
    };
    s.validate(n).map_err(to_py_err)?;
    let phi = transition(&a, &b, &k, n, m, &s);
    Ok(to_numpy(py, phi.nrows(), phi.ncols(), phi.as_slice()))
}

/// The anti-windup map of the loop `(A, B, G, E, K)` with `sampling` and `anti_windup`, as
/// the simulation applies it (`n - measured` x `m`): back-calculation's rate `-Kb pinv(K_xi)`
/// or conditioning's jump `-G_i pinv(K_xi G_i)` per unit of `u_sat - u_cmd`.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn anti_windup_map<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    g: PyReadonlyArray2<'py, f64>,
    e: PyReadonlyArray2<'py, f64>,
    k: PyReadonlyArray2<'py, f64>,
    sampling: Option<SamplingSpec>,
    anti_windup: AntiWindupSpec,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let measured = anti_windup.2;
    let cl = closed_loop(
        [&a, &b, &g, &e, &k],
        None,
        None,
        None,
        sampling,
        Some(anti_windup),
        None,
    )?;
    cl.validate().map_err(to_py_err)?;
    let windup =
        Windup::of(&cl).ok_or_else(|| SimulationError::new_err("the loop has no anti-windup"))?;
    Ok(to_numpy(py, cl.n - measured, cl.m, windup.map()))
}

/// Run one simulation (on the linear plant, or with `truth` on a vehicle); returns a dict
/// of arrays, metrics and flags.
#[pyfunction]
#[pyo3(signature = (a, b, g, e, k, references, dt, n_steps, x0, bounds=None, allocation=None, lag=None, divergence_limit=1e10, truth=None, sampling=None, anti_windup=None, feedforward=None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    g: PyReadonlyArray2<'py, f64>,
    e: PyReadonlyArray2<'py, f64>,
    k: PyReadonlyArray2<'py, f64>,
    references: Vec<Vec<Component>>,
    dt: f64,
    n_steps: &Bound<'py, PyAny>,
    x0: Vec<f64>,
    bounds: Option<(Vec<f64>, Vec<f64>)>,
    allocation: Option<PyReadonlyArray2<'py, f64>>,
    lag: Option<Vec<f64>>,
    divergence_limit: f64,
    truth: Option<TruthSpec<'py>>,
    sampling: Option<SamplingSpec>,
    anti_windup: Option<AntiWindupSpec>,
    feedforward: Option<Bound<'py, PyFeedforward>>,
) -> PyResult<Bound<'py, PyDict>> {
    let n_steps = count(n_steps, "n_steps", SimulationError::new_err)?;
    let cl = closed_loop(
        [&a, &b, &g, &e, &k],
        bounds,
        allocation,
        lag,
        sampling,
        anti_windup,
        feedforward,
    )?;
    let (n, m, p) = (cl.n, cl.m, cl.p);
    cl.validate().map_err(to_py_err)?;
    // With a truth model the recording holds its states and the integrators.
    let recorded = match &truth {
        Some((v, _, _, states)) => v.get().core().n_states() + n - states.len().min(n),
        None => n,
    };
    let bytes = recording_bytes(n_steps as u64, recorded as u64, m as u64, p as u64);
    if bytes > MAX_RECORDING_BYTES {
        return Err(SimulationError::new_err(format!(
            "{n_steps} steps would need {:.1} GiB to record the trajectory (limit {} GiB); \
             increase dt or shorten t_final",
            bytes as f64 / (1u64 << 30) as f64,
            MAX_RECORDING_BYTES >> 30
        )));
    }
    if references.len() != p {
        return Err(SimulationError::new_err(format!(
            "{} references for {p} tracked outputs",
            references.len()
        )));
    }
    let signals = references
        .into_iter()
        .map(signal)
        .collect::<PyResult<Vec<_>>>()?;
    let rows = n_steps + 1;
    let (mut x, mut u, mut uc) = (
        vec![0.0; rows * recorded],
        vec![0.0; rows * m],
        vec![0.0; rows * m],
    );
    let truth = truth_view(&truth);
    let (summary, metrics, refs, snapped) = py.detach(|| {
        let (refs, snapped) = GridReference::sample(&signals, dt, n_steps);
        let mut acc = MetricsAccumulator::default();
        let opts = RunOptions {
            x0: &x0,
            divergence_limit,
        };
        let rec = Recording {
            x: &mut x,
            u: &mut u,
            u_commanded: &mut uc,
        };
        let summary = match &truth {
            Some(t) => simulate_truth(&cl, t, &refs, &opts, Some(rec), &mut acc),
            None => run(&cl, &refs, &opts, Some(rec), &mut acc),
        };
        let mut metrics = Metrics::default();
        acc.finish(&mut metrics);
        (summary, metrics, refs, snapped)
    });
    let summary = summary.map_err(to_py_err)?;
    let s = summary.samples;
    let out = PyDict::new(py);
    let t: Vec<f64> = (0..s).map(|i| i as f64 * dt).collect();
    out.set_item("t", t.into_pyarray(py))?;
    let table = |data: Vec<f64>, cols: usize| {
        Array2::from_shape_vec((rows, cols), data)
            .expect("sized")
            .slice_move(numpy::ndarray::s![..s, ..])
    };
    out.set_item("x", table(x, recorded).into_pyarray(py))?;
    out.set_item("u", table(u, m).into_pyarray(py))?;
    out.set_item("u_commanded", table(uc, m).into_pyarray(py))?;
    out.set_item("r", table(refs.start, p).into_pyarray(py))?;
    out.set_item("diverged", summary.diverged)?;
    out.set_item("snapped", snapped)?;
    out.set_item("metrics", metrics_dict(py, &metrics)?)?;
    Ok(out)
}
