//! Binding of the Monte Carlo engine: a validated sweep plan that runs index ranges.

use numpy::ndarray::Array2;
use numpy::{Complex64, IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use mares_ea_core::montecarlo::{Distribution, GainMode, Model, Plan, Scenario, SweepSaturation};
use mares_ea_core::reference::GridReference;
use mares_ea_core::simulate::Saturation;

use crate::bottom;
use crate::convert::{col_major, col_major_complex, complex_vec, count};
use crate::eigenstructure::{parse_free, parse_method};
use crate::simulate::{signal, Component};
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

/// `(kind, limit, lower, upper, allocation)`: ("thrusters", limit, ..), ("box", _, lo, hi, _)
/// or ("allocation", _, lo, hi, P).
type SaturationSpec<'py> = (
    String,
    f64,
    Vec<f64>,
    Vec<f64>,
    Option<PyReadonlyArray2<'py, f64>>,
);

/// A bottom-following run: the configuration dicts of `mares_ea.bottom.follow`, its state and
/// reference indices, `(speed, dt, duration, initial_altitude)` and whether each sample draws
/// its own terrain.
type FollowSpec<'py> = (
    Bound<'py, PyDict>,
    Bound<'py, PyDict>,
    Bound<'py, PyDict>,
    Bound<'py, PyDict>,
    (Option<usize>, usize, usize, usize, usize),
    (f64, f64, f64, f64),
    bool,
);

/// A validated sweep (see `mares_ea.monte_carlo`); `run` computes rows for an index range.
#[pyclass(frozen, module = "mares_ea._core")]
pub struct SweepPlan {
    plan: Plan,
}

#[pymethods]
impl SweepPlan {
    #[new]
    #[pyo3(signature = (
        distributions, seed, a_aug, g, e, *, model="mares", model_a=None, model_b=None,
        entries=Vec::new(), k=None, eigenvalues=None, desired=None, weights=None, method="cls",
        free="min_norm", references=None, dt=0.01, n_steps=None, follow=None, saturation=None, divergence_limit=1e10
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        distributions: Vec<DistSpec>,
        seed: u64,
        a_aug: PyReadonlyArray2<'_, f64>,
        g: PyReadonlyArray2<'_, f64>,
        e: PyReadonlyArray2<'_, f64>,
        model: &str,
        model_a: Option<PyReadonlyArray2<'_, f64>>,
        model_b: Option<PyReadonlyArray2<'_, f64>>,
        entries: Vec<(bool, usize, usize)>,
        k: Option<PyReadonlyArray2<'_, f64>>,
        eigenvalues: Option<numpy::PyReadonlyArray1<'_, Complex64>>,
        desired: Option<PyReadonlyArray2<'_, Complex64>>,
        weights: Option<PyReadonlyArray2<'_, f64>>,
        method: &str,
        free: &str,
        references: Option<Vec<Vec<Component>>>,
        dt: f64,
        n_steps: Option<&Bound<'_, PyAny>>,
        follow: Option<FollowSpec<'_>>,
        saturation: Option<SaturationSpec<'_>>,
        divergence_limit: f64,
    ) -> PyResult<Self> {
        let n_steps = n_steps.map_or(Ok(0), |n| count(n, "n_steps", SweepError::new_err))?;
        let model = match (model, model_a, model_b) {
            ("mares", _, _) => Model::Mares,
            ("entries", Some(a), Some(b)) => {
                let (n, _, a) = col_major(&a)?;
                let (_, m, b) = col_major(&b)?;
                if entries
                    .iter()
                    .any(|&(in_b, i, j)| i >= n || j >= if in_b { m } else { n })
                {
                    return Err(SweepError::new_err(
                        "an uncertain entry is outside the matrix",
                    ));
                }
                Model::Entries {
                    n,
                    m,
                    a,
                    b,
                    entries,
                }
            }
            _ => {
                return Err(SweepError::new_err(
                    "model must be 'mares' or 'entries' (with model_a, model_b)",
                ))
            }
        };
        let (na, _, a_aug) = col_major(&a_aug)?;
        let (_, p, g) = col_major(&g)?;
        let (_, _, e) = col_major(&e)?;
        let gain = match (k, eigenvalues) {
            (Some(k), _) => GainMode::Fixed(col_major(&k)?.2),
            (None, Some(l)) => GainMode::Redesign {
                eigenvalues: complex_vec(&l)?,
                desired: desired
                    .map(|d| col_major_complex(&d).map(|x| x.2))
                    .transpose()?,
                weights: weights.map(|w| col_major(&w).map(|x| x.2)).transpose()?,
                method: parse_method(method)?,
                free: parse_free(free)?,
            },
            _ => {
                return Err(SweepError::new_err(
                    "give the fixed gain k or the eigenvalues to redesign",
                ))
            }
        };
        let scenario = match (references, follow) {
            (Some(_), Some(_)) => {
                return Err(SweepError::new_err(
                    "give either tracking references or a bottom-following run, not both",
                ))
            }
            (None, None) => Scenario::Spectrum,
            (None, Some(f)) => {
                let (seabed, altimeter, estimator, guidance, channels, timing, vary_terrain) = f;
                Scenario::Follow {
                    spec: Box::new(bottom::spec(
                        &seabed,
                        &altimeter,
                        &estimator,
                        &guidance,
                        channels,
                        timing,
                        0,
                        divergence_limit,
                    )?),
                    vary_terrain,
                }
            }
            (Some(refs), None) => {
                if !(dt > 0.0 && dt.is_finite()) {
                    return Err(SweepError::new_err(format!(
                        "dt must be positive and finite, got {dt}"
                    )));
                }
                let bytes = (n_steps as u128 + 1) * 3 * refs.len() as u128 * 8;
                if n_steps == 0 || bytes > MAX_BYTES as u128 {
                    return Err(SweepError::new_err(format!(
                        "a scenario grid of {n_steps} steps is empty or too large (its references \
                         would need {:.1} GiB); shorten the scenario or increase dt",
                        bytes as f64 / (1u64 << 30) as f64
                    )));
                }
                let signals = refs.into_iter().map(signal).collect::<PyResult<Vec<_>>>()?;
                Scenario::Tracking(GridReference::sample(&signals, dt, n_steps).0)
            }
        };
        let (_, m) = model.dims();
        let saturation = match saturation {
            None => SweepSaturation::None,
            Some((kind, limit, lo, hi, alloc)) => match kind.as_str() {
                "thrusters" => SweepSaturation::MaresThrusters { limit },
                "box" => SweepSaturation::Fixed(Saturation::boxed(lo, hi).map_err(to_py_err)?),
                "allocation" => {
                    let alloc =
                        alloc.ok_or_else(|| SweepError::new_err("allocation matrix missing"))?;
                    SweepSaturation::Fixed(
                        Saturation::allocation(m, col_major(&alloc)?.2, lo, hi)
                            .map_err(to_py_err)?,
                    )
                }
                other => return Err(SweepError::new_err(format!("unknown saturation {other:?}"))),
            },
        };
        let distributions = distributions
            .iter()
            .map(distribution)
            .collect::<PyResult<Vec<_>>>()?;
        let plan = Plan::new(Plan {
            model,
            distributions,
            seed,
            n_aug: na,
            a_aug,
            g,
            e,
            p,
            gain,
            scenario,
            saturation,
            divergence_limit,
        })
        .map_err(to_py_err)?;
        Ok(Self { plan })
    }

    /// Column offsets of the table `run` returns.
    fn layout<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let l = self.plan.layout();
        let d = PyDict::new(py);
        for (k, v) in [
            ("params", l.params),
            ("spectral_abscissa", l.spectral_abscissa),
            ("min_damping", l.min_damping),
            ("valid", l.valid),
            ("design_ok", l.design_ok),
            ("diverged", l.diverged),
            ("condition_number", l.condition_number),
            ("residuals", l.residuals),
            ("metrics", l.metrics),
            ("n_metrics", l.n_metrics),
            ("eigenvalues", l.eigenvalues),
            ("width", l.width),
        ] {
            d.set_item(k, v)?;
        }
        Ok(d)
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
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(workers.max(1))
            .build()
            .map_err(|e| {
                SweepError::new_err(format!("could not start {workers} worker threads: {e}"))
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
