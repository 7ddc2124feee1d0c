//! Binding of the Monte Carlo engine: a validated sweep plan that runs index ranges.

use numpy::ndarray::Array2;
use numpy::{
    Complex64, IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2,
    PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use mares_ea_core::antiwindup::AntiWindup;
use mares_ea_core::montecarlo::{
    Batch, Distribution, Entries, Entry, Family, Following, GainMode, MaresFamily, Plan, Scenario,
    Spectrum, SweepSaturation, Tracking, VehicleFamily,
};
use mares_ea_core::sampled::Sampling;
use mares_ea_core::simulate::Saturation;
use mares_ea_core::vehicle;

use crate::bottom;
use crate::convert::{
    check_aligned, col_major, col_major_complex, complex_vec, count, dict_item, to_numpy,
};
use crate::eigenstructure::{parse_free, parse_method};
use crate::simulate::{anti_windup_law, signal, Component, PyFeedforward};
use crate::{to_py_err, SweepError};

/// Largest buffer one call allocates.
const MAX_BYTES: u64 = 8 << 30;

fn checked_size(rows: usize, cols: usize) -> PyResult<()> {
    match rows.checked_mul(cols).and_then(|c| c.checked_mul(8)) {
        Some(bytes) if bytes as u64 <= MAX_BYTES => Ok(()),
        _ => Err(SweepError::new_err(format!(
            "{rows} rows of {cols} values exceed the {} GiB limit of one call; run fewer samples per call",
            MAX_BYTES >> 30
        ))),
    }
}

/// `(kind, a, b, c, d)`: ("fixed", v), ("uniform", low, high), ("normal", mean, sigma),
/// ("truncnorm", mean, sigma, low, high).
type DistSpec = (String, f64, f64, f64, f64);

fn distribution(d: &DistSpec) -> PyResult<Distribution> {
    let (kind, a, b, c, e) = (d.0.as_str(), d.1, d.2, d.3, d.4);
    Ok(match kind {
        "fixed" => Distribution::Fixed(a),
        "uniform" => Distribution::Uniform { low: a, high: b },
        "normal" => Distribution::Normal { mean: a, sigma: b },
        "truncnorm" => Distribution::TruncatedNormal {
            mean: a,
            sigma: b,
            low: c,
            high: e,
        },
        other => {
            return Err(SweepError::new_err(format!(
                "unknown distribution kind {other:?}"
            )))
        }
    })
}

/// The inverse CDF of a distribution at each `u` in (0, 1): the map the sweep applies to each
/// sample's uniform draws.
#[pyfunction]
pub fn distribution_ppf<'py>(
    py: Python<'py>,
    spec: DistSpec,
    u: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let d = distribution(&spec)?;
    d.validate(&spec.0).map_err(to_py_err)?;
    let u = u.as_array();
    if let Some(bad) = u.iter().find(|v| !(**v > 0.0 && **v < 1.0)) {
        return Err(SweepError::new_err(format!(
            "probabilities must be in (0, 1), got {bad}"
        )));
    }
    Ok(u.map(|&v| d.quantile(v)).into_pyarray(py))
}

fn item<'py, T: FromPyObjectOwned<'py>>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<T> {
    dict_item(d, key, SweepError::new_err)
}

/// Matrices stacked along the first axis, each column-major, one after another; and the
/// rows of each.
fn stacked(a: &PyReadonlyArray3<'_, f64>) -> PyResult<(Vec<f64>, usize)> {
    check_aligned(a.is_aligned())?;
    let v = a.as_array();
    let rows = v.dim().1;
    let data = v
        .outer_iter()
        .flat_map(|m| m.reversed_axes().into_iter().copied())
        .collect();
    Ok((data, rows))
}

/// The plant family and its parameters' distributions: `{"kind": "mares", "distributions"}`,
/// `{"kind": "entries", "a", "b", "input_names", "entries", "names", "distributions"}` or
/// `{"kind": "plants", "a", "b", "input_names", "distributions"}` (`(N, n, n)` and
/// `(N, n, m)` arrays, no distributions).
fn family(d: &Bound<'_, PyDict>) -> PyResult<(Box<dyn Family>, Vec<Distribution>)> {
    let kind: String = item(d, "kind")?;
    let family: Box<dyn Family> = match kind.as_str() {
        "mares" => Box::new(MaresFamily::default()),
        "entries" => {
            let (n, _, a) = col_major(&item(d, "a")?)?;
            let (_, _, b) = col_major(&item(d, "b")?)?;
            let entries = item::<Vec<(bool, usize, usize)>>(d, "entries")?
                .into_iter()
                .map(|(in_b, row, col)| Entry { in_b, row, col })
                .collect();
            Box::new(
                Entries::new(n, a, b, item(d, "input_names")?, entries, item(d, "names")?)
                    .map_err(to_py_err)?,
            )
        }
        "plants" => {
            let a = stacked(&item(d, "a")?)?;
            let b = stacked(&item(d, "b")?)?;
            Box::new(Batch::new(a.1, a.0, b.0, item(d, "input_names")?).map_err(to_py_err)?)
        }
        "vehicle" => {
            let model = vehicle::Model::from_name(&item::<String>(d, "model")?)
                .map_err(|e| SweepError::new_err(e.message))?;
            let operating_point = item::<Option<(Vec<f64>, Vec<f64>)>>(d, "trim")?
                .map(|(state, inputs)| {
                    let state = state.try_into().map_err(|s: Vec<f64>| {
                        SweepError::new_err(format!(
                            "the operating point needs {} states, got {}",
                            vehicle::N_STATES,
                            s.len()
                        ))
                    })?;
                    let u0 = item(d, "u0")?;
                    Ok::<_, PyErr>(vehicle::Trim { u0, state, inputs })
                })
                .transpose()?;
            Box::new(VehicleFamily::new(model, item(d, "u0")?, operating_point).map_err(to_py_err)?)
        }
        other => {
            return Err(SweepError::new_err(format!(
                "unknown plant family {other:?}; use 'mares', 'entries', 'plants' or 'vehicle'"
            )))
        }
    };
    let distributions = item::<Vec<DistSpec>>(d, "distributions")?
        .iter()
        .map(distribution)
        .collect::<PyResult<Vec<_>>>()?;
    Ok((family, distributions))
}

/// The augmented structure and gain: `{"a_aug", "g", "e", "gain"}` with `gain` either
/// `{"mode": "fixed", "k"}` or `{"mode": "redesign", "eigenvalues", "desired", "weights",
/// "method", "free"}`.
struct Controller {
    n_aug: usize,
    p: usize,
    a_aug: Vec<f64>,
    g: Vec<f64>,
    e: Vec<f64>,
    gain: GainMode,
}

fn controller(d: &Bound<'_, PyDict>) -> PyResult<Controller> {
    let (n_aug, _, a_aug) = col_major(&item(d, "a_aug")?)?;
    let (_, p, g) = col_major(&item(d, "g")?)?;
    let (_, _, e) = col_major(&item(d, "e")?)?;
    let gain: Bound<'_, PyDict> = item(d, "gain")?;
    let mode: String = item(&gain, "mode")?;
    let gain = match mode.as_str() {
        "fixed" => GainMode::Fixed(col_major(&item(&gain, "k")?)?.2),
        "redesign" => GainMode::Redesign {
            eigenvalues: complex_vec(&item(&gain, "eigenvalues")?)?,
            desired: item::<Option<PyReadonlyArray2<'_, Complex64>>>(&gain, "desired")?
                .map(|d| col_major_complex(&d).map(|x| x.2))
                .transpose()?,
            weights: item::<Option<PyReadonlyArray2<'_, f64>>>(&gain, "weights")?
                .map(|w| col_major(&w).map(|x| x.2))
                .transpose()?,
            method: parse_method(&item::<String>(&gain, "method")?)?,
            free: parse_free(&item::<String>(&gain, "free")?)?,
        },
        other => {
            return Err(SweepError::new_err(format!(
                "unknown gain mode {other:?}; use 'fixed' or 'redesign'"
            )))
        }
    };
    Ok(Controller {
        n_aug,
        p,
        a_aug,
        g,
        e,
        gain,
    })
}

/// `{"kind": "tracking", "references", "outputs", "dt", "n_steps"}` or `{"kind": "follow",
/// "seabed", "altimeter", "estimator", "guidance", "channels", "timing", "vary_terrain"}`;
/// None for the spectrum only.
fn scenario(d: Option<&Bound<'_, PyDict>>, divergence_limit: f64) -> PyResult<Box<dyn Scenario>> {
    let Some(d) = d else {
        return Ok(Box::new(Spectrum));
    };
    let kind: String = item(d, "kind")?;
    Ok(match kind.as_str() {
        "tracking" => {
            let n_steps = count(
                &item::<Bound<'_, PyAny>>(d, "n_steps")?,
                "n_steps",
                SweepError::new_err,
            )?;
            let signals = item::<Vec<Vec<Component>>>(d, "references")?
                .into_iter()
                .map(signal)
                .collect::<PyResult<Vec<_>>>()?;
            Box::new(
                Tracking::new(
                    &signals,
                    item(d, "outputs")?,
                    item(d, "dt")?,
                    n_steps,
                    divergence_limit,
                )
                .map_err(to_py_err)?,
            )
        }
        "follow" => Box::new(Following {
            spec: bottom::spec(
                &item(d, "seabed")?,
                &item(d, "altimeter")?,
                &item(d, "estimator")?,
                &item(d, "guidance")?,
                item(d, "channels")?,
                item(d, "timing")?,
                0,
                divergence_limit,
            )?,
            vary_terrain: item(d, "vary_terrain")?,
        }),
        other => {
            return Err(SweepError::new_err(format!(
                "unknown scenario kind {other:?}; use 'tracking' or 'follow'"
            )))
        }
    })
}

/// `{"kind": "actuators"}` (the family's own, per sample), `{"kind": "box", "lower",
/// "upper"}` or `{"kind": "allocation", "allocation", "lower", "upper"}`.
fn saturation(d: Option<&Bound<'_, PyDict>>, m: usize) -> PyResult<SweepSaturation> {
    let Some(d) = d else {
        return Ok(SweepSaturation::None);
    };
    let kind: String = item(d, "kind")?;
    let bounds =
        || -> PyResult<(Vec<f64>, Vec<f64>)> { Ok((item(d, "lower")?, item(d, "upper")?)) };
    Ok(match kind.as_str() {
        "actuators" => SweepSaturation::Actuators,
        "box" => {
            let (lo, hi) = bounds()?;
            SweepSaturation::Fixed(Saturation::boxed(lo, hi).map_err(to_py_err)?)
        }
        "allocation" => {
            let (lo, hi) = bounds()?;
            let alloc = col_major(&item(d, "allocation")?)?.2;
            SweepSaturation::Fixed(Saturation::allocation(m, alloc, lo, hi).map_err(to_py_err)?)
        }
        other => {
            return Err(SweepError::new_err(format!(
                "unknown saturation kind {other:?}; use 'actuators', 'box' or 'allocation'"
            )))
        }
    })
}

/// A validated sweep (see `mares_ea.monte_carlo`); `run` computes rows for an index range.
#[pyclass(frozen, module = "mares_ea._core")]
pub struct SweepPlan {
    plan: Plan,
}

#[pymethods]
impl SweepPlan {
    #[new]
    #[pyo3(signature = (family, controller, scenario=None, saturation=None, *, seed, divergence_limit=1e10, sampling=None, anti_windup=None, feedforward=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        family: &Bound<'_, PyDict>,
        controller: &Bound<'_, PyDict>,
        scenario: Option<&Bound<'_, PyDict>>,
        saturation: Option<&Bound<'_, PyDict>>,
        seed: u64,
        divergence_limit: f64,
        sampling: Option<(f64, usize)>,
        anti_windup: Option<(String, f64)>,
        feedforward: Option<Bound<'_, PyFeedforward>>,
    ) -> PyResult<Self> {
        let (family, distributions) = self::family(family)?;
        let c = self::controller(controller)?;
        let scenario = self::scenario(scenario, divergence_limit)?;
        let saturation = self::saturation(saturation, family.dims().1)?;
        let measured = family.dims().0;
        let plan = Plan::new(Plan {
            family,
            distributions,
            seed,
            n_aug: c.n_aug,
            a_aug: c.a_aug,
            g: c.g,
            e: c.e,
            p: c.p,
            gain: c.gain,
            scenario,
            saturation,
            sampling: sampling.map(|(period, delay)| Sampling {
                period,
                delay,
                measured,
            }),
            anti_windup: anti_windup
                .map(|(law, gain)| {
                    anti_windup_law(&law, gain).map(|law| AntiWindup { law, measured })
                })
                .transpose()?,
            feedforward: feedforward.map(|f| f.get().inner.clone()),
        })
        .map_err(to_py_err)?;
        Ok(Self { plan })
    }

    /// Names of the family's parameters (the table's first columns).
    #[getter]
    fn parameter_names(&self) -> Vec<String> {
        self.plan.family.parameter_names().to_vec()
    }

    /// Every column of the table `run` returns, in order.
    #[getter]
    fn columns(&self) -> Vec<String> {
        self.plan.columns()
    }

    /// Eigenvalues per sample (their `re, im` pairs are the table's last columns).
    #[getter]
    fn n_eigenvalues(&self) -> usize {
        self.plan.n_eigenvalues()
    }

    /// Whether the scenario's grid moved a reference jump between grid points onto one.
    #[getter]
    fn snapped(&self) -> bool {
        self.plan.scenario.snapped()
    }

    /// The actuator limits sample `index` runs with: `{"lower", "upper", "allocation"}`
    /// (allocation None for per-input bounds), or None without saturation.
    fn sample_saturation<'py>(
        &self,
        py: Python<'py>,
        index: u64,
    ) -> PyResult<Option<Bound<'py, PyDict>>> {
        let sat = self.plan.sample_saturation(index).map_err(to_py_err)?;
        let (lo, hi, alloc) = match &sat {
            Saturation::None => return Ok(None),
            Saturation::Box { lo, hi } => (lo, hi, None),
            Saturation::Allocation { alloc, lo, hi, .. } => (
                lo,
                hi,
                Some(to_numpy(py, alloc.len() / lo.len(), lo.len(), alloc)),
            ),
        };
        let d = PyDict::new(py);
        d.set_item("lower", lo.clone())?;
        d.set_item("upper", hi.clone())?;
        d.set_item("allocation", alloc)?;
        Ok(Some(d))
    }

    /// Rows for samples `start .. start + count`, computed on `workers` threads (GIL released).
    fn run<'py>(
        &self,
        py: Python<'py>,
        start: u64,
        count: usize,
        workers: usize,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let width = self.plan.layout().width;
        checked_size(count, width)?;
        self.plan
            .check_range(start, count as u64)
            .map_err(to_py_err)?;
        // No more threads than tasks: starting thousands for a few groups took seconds.
        let threads = workers.min(self.plan.tasks(count)).max(1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| {
                SweepError::new_err(format!("could not start {threads} worker threads: {e}"))
            })?;
        let out = py.detach(|| {
            let mut out = vec![0.0; count * width];
            self.plan.run(start, &mut out, &pool);
            out
        });
        Ok(Array2::from_shape_vec((count, width), out)
            .expect("sized")
            .into_pyarray(py))
    }
}
