//! Binding of the bottom-following loop. Configurations arrive as dicts keyed by the core's
//! field names (SI units, radians); the Python dataclasses build them.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use mares_ea_core::bottom::follow::{COLUMNS, ECHO_COLUMNS, METRIC_NAMES};
use mares_ea_core::bottom::{
    follow as run, follow_truth, Altimeter, Channels, EstimatorConfig, Follow, FollowRecording,
    GuidanceConfig, Profile, Seabed,
};
use mares_ea_core::simulate::MAX_RECORDING_BYTES;

use crate::convert::dict_item;
use crate::simulate::{
    closed_loop, truth_view, AntiWindupSpec, PyFeedforward, SamplingSpec, TruthSpec,
};
use crate::{to_py_err, BottomFollowingError};

fn item<'py, T: FromPyObjectOwned<'py>>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<T> {
    dict_item(d, key, BottomFollowingError::new_err)
}

pub fn profile(d: &Bound<'_, PyDict>) -> PyResult<Profile> {
    let kind: String = item(d, "kind")?;
    let depth = || item::<f64>(d, "depth");
    Ok(match kind.as_str() {
        "flat" => Profile::Flat { depth: depth()? },
        "slope" => Profile::Slope {
            depth: depth()?,
            angle: item(d, "angle")?,
            start: item(d, "start")?,
        },
        "step" => Profile::Step {
            depth: depth()?,
            height: item(d, "height")?,
            at: item(d, "at")?,
            width: item(d, "width")?,
        },
        "sinusoid" => Profile::Sinusoid {
            depth: depth()?,
            amplitude: item(d, "amplitude")?,
            wavelength: item(d, "wavelength")?,
            phase: item(d, "phase")?,
        },
        "random" => Profile::Random {
            depth: depth()?,
            rms: item(d, "rms")?,
            wavelength_min: item(d, "wavelength_min")?,
            wavelength_max: item(d, "wavelength_max")?,
            seed: item::<u64>(d, "seed")?.into(),
        },
        "sampled" => Profile::Sampled {
            x: item(d, "x")?,
            depth: item(d, "depths")?,
        },
        other => {
            return Err(BottomFollowingError::new_err(format!(
                "unknown seabed kind {other:?}; use flat, slope, step, sinusoid, random or sampled"
            )))
        }
    })
}

pub fn altimeter(d: &Bound<'_, PyDict>) -> PyResult<Altimeter> {
    Ok(Altimeter {
        tilts: item(d, "tilts")?,
        beam_width: item(d, "beam_width")?,
        range_min: item(d, "range_min")?,
        range_max: item(d, "range_max")?,
        noise_std: item(d, "noise_std")?,
        rate: item(d, "rate")?,
        dropout: item(d, "dropout")?,
        outlier: item(d, "outlier")?,
    })
}

pub fn estimator(d: &Bound<'_, PyDict>) -> PyResult<EstimatorConfig> {
    Ok(EstimatorConfig {
        range_std: item(d, "range_std")?,
        depth_walk: item(d, "depth_walk")?,
        slope_walk: item(d, "slope_walk")?,
        initial_slope_std: item(d, "initial_slope_std")?,
        gate: item(d, "gate")?,
        reset_after: item(d, "reset_after")?,
        lost_after: item(d, "lost_after")?,
    })
}

pub fn guidance(d: &Bound<'_, PyDict>) -> PyResult<GuidanceConfig> {
    Ok(GuidanceConfig {
        altitude: item(d, "altitude")?,
        min_altitude: item(d, "min_altitude")?,
        look_ahead: item(d, "look_ahead")?,
        max_pitch: item(d, "max_pitch")?,
        max_pitch_rate: item(d, "max_pitch_rate")?,
        max_depth_rate: item(d, "max_depth_rate")?,
        time_constant: item(d, "time_constant")?,
        rate: item(d, "rate")?,
        max_pitch_acceleration: item(d, "max_pitch_acceleration")?,
        max_depth_acceleration: item(d, "max_depth_acceleration")?,
    })
}

/// The run description (everything but the closed loop) from its parts.
#[allow(clippy::too_many_arguments)]
pub fn spec(
    seabed: &Bound<'_, PyDict>,
    altimeter_cfg: &Bound<'_, PyDict>,
    estimator_cfg: &Bound<'_, PyDict>,
    guidance_cfg: &Bound<'_, PyDict>,
    channels: (Option<usize>, usize, usize, usize, usize),
    timing: (f64, f64, f64, f64),
    seed: u64,
    divergence_limit: f64,
) -> PyResult<Follow> {
    let (surge, pitch, depth, pitch_reference, depth_reference) = channels;
    let (speed, dt, duration, initial_altitude) = timing;
    Ok(Follow {
        profile: profile(seabed)?,
        altimeter: altimeter(altimeter_cfg)?,
        estimator: estimator(estimator_cfg)?,
        guidance: guidance(guidance_cfg)?,
        channels: Channels {
            surge,
            pitch,
            depth,
            pitch_reference,
            depth_reference,
        },
        speed,
        dt,
        duration,
        initial_altitude,
        seed: seed.into(),
        divergence_limit,
    })
}

/// Validate one configuration part (`seabed`, `altimeter`, `estimator` or `guidance`), so
/// that a bad value is reported where it is set rather than when a run starts.
#[pyfunction]
pub fn check_config(part: &str, cfg: &Bound<'_, PyDict>) -> PyResult<()> {
    match part {
        "seabed" => profile(cfg)?.validate(),
        "altimeter" => altimeter(cfg)?.validate(),
        "estimator" => estimator(cfg)?.validate(),
        "guidance" => guidance(cfg)?.validate(),
        other => {
            return Err(BottomFollowingError::new_err(format!(
                "unknown configuration part {other:?}"
            )))
        }
    }
    .map_err(to_py_err)
}

/// The seabed polyline of a profile over `[x_min, x_max]`: `(x, depth)`.
#[pyfunction]
pub fn seabed_points(
    profile_cfg: &Bound<'_, PyDict>,
    x_min: f64,
    x_max: f64,
) -> PyResult<(Vec<f64>, Vec<f64>)> {
    let s = Seabed::new(&profile(profile_cfg)?, x_min, x_max).map_err(to_py_err)?;
    let (x, h) = s.points();
    Ok((x.to_vec(), h.to_vec()))
}

/// One bottom-following run (on the linear plant, or with `truth` on a vehicle); returns
/// `steps` and `echoes` tables and the metric values.
#[pyfunction]
#[pyo3(signature = (a, b, g, e, k, seabed, altimeter, estimator, guidance, channels, timing, seed, bounds=None, allocation=None, lag=None, divergence_limit=1e6, truth=None, sampling=None, anti_windup=None, feedforward=None))]
#[allow(clippy::too_many_arguments)]
pub fn follow<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    g: PyReadonlyArray2<'py, f64>,
    e: PyReadonlyArray2<'py, f64>,
    k: PyReadonlyArray2<'py, f64>,
    seabed: &Bound<'py, PyDict>,
    altimeter: &Bound<'py, PyDict>,
    estimator: &Bound<'py, PyDict>,
    guidance: &Bound<'py, PyDict>,
    channels: (Option<usize>, usize, usize, usize, usize),
    timing: (f64, f64, f64, f64),
    seed: u64,
    bounds: Option<(Vec<f64>, Vec<f64>)>,
    allocation: Option<PyReadonlyArray2<'py, f64>>,
    lag: Option<Vec<f64>>,
    divergence_limit: f64,
    truth: Option<TruthSpec<'py>>,
    sampling: Option<SamplingSpec>,
    anti_windup: Option<AntiWindupSpec>,
    feedforward: Option<Bound<'py, PyFeedforward>>,
) -> PyResult<Bound<'py, PyDict>> {
    let cl = closed_loop(
        [&a, &b, &g, &e, &k],
        bounds,
        allocation,
        lag,
        sampling,
        anti_windup,
        feedforward,
    )?;
    let m = cl.m;
    let spec = spec(
        seabed,
        altimeter,
        estimator,
        guidance,
        channels,
        timing,
        seed,
        divergence_limit,
    )?;
    spec.validate(&cl).map_err(to_py_err)?;
    let rows = spec.steps() as u64 + 1;
    let pings = (spec.duration * spec.altimeter.rate) as u64 + 1;
    let bytes = rows * (COLUMNS.len() + m) as u64 * 8
        + pings * (spec.altimeter.tilts.len() * ECHO_COLUMNS.len()) as u64 * 8;
    if bytes > MAX_RECORDING_BYTES {
        return Err(BottomFollowingError::new_err(format!(
            "recording this run would need {:.1} GiB (limit {} GiB); increase dt or shorten the run",
            bytes as f64 / (1u64 << 30) as f64,
            MAX_RECORDING_BYTES >> 30
        )));
    }
    let mut rec = FollowRecording::default();
    let truth = truth_view(&truth);
    let metrics = py
        .detach(|| match &truth {
            Some(t) => follow_truth(&cl, t, &spec, Some(&mut rec)),
            None => run(&cl, &spec, Some(&mut rec)),
        })
        .map_err(to_py_err)?;
    let out = PyDict::new(py);
    let table = |data: Vec<f64>, cols: usize| {
        Array2::from_shape_vec((data.len() / cols, cols), data).expect("whole rows")
    };
    out.set_item(
        "steps",
        table(rec.steps, COLUMNS.len() + m).into_pyarray(py),
    )?;
    out.set_item(
        "echoes",
        table(rec.echoes, ECHO_COLUMNS.len()).into_pyarray(py),
    )?;
    out.set_item("metrics", metrics.values)?;
    Ok(out)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(follow, m)?)?;
    m.add_function(wrap_pyfunction!(seabed_points, m)?)?;
    m.add_function(wrap_pyfunction!(check_config, m)?)?;
    m.add("FOLLOW_COLUMNS", COLUMNS.to_vec())?;
    m.add("ECHO_COLUMNS", ECHO_COLUMNS.to_vec())?;
    m.add("FOLLOW_METRIC_NAMES", METRIC_NAMES.to_vec())?;
    Ok(())
}
