//! `mares_ea._core`: the thin PyO3 layer over `mares-ea-core`.
//!
//! It converts numpy arrays to the core's column-major slices and back, maps core errors to
//! typed Python exceptions, and releases the GIL around heavy work. Validation a user needs
//! explained lives in the Python package; the checks repeated here keep a bad call from
//! reaching the core (a Rust panic must never reach Python).

use pyo3::prelude::*;

// Every simulation hands its recorded trajectory (hundreds of KB) to numpy. glibc's malloc
// returns such blocks to the kernel when they are freed, so the next run faults the pages in
// again, which costs more than the RK4 itself on virtual machines; mimalloc keeps freed pages
// for a while (about a second), so runs in a loop reuse them.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

mod bottom;
mod convert;
mod eigenstructure;
mod mares;
mod montecarlo;
mod simulate;
mod vehicle;

// The full module path, so that the classes pickle (Dask sends a worker's error back to the
// client as a pickle) and `except SweepError` still catches it there.
pyo3::create_exception!(
    mares_ea._core,
    MaresEaError,
    pyo3::exceptions::PyValueError,
    "Base of every error mares-ea raises for a request it cannot carry out (a ValueError)."
);
pyo3::create_exception!(
    mares_ea._core,
    EigenstructureError,
    MaresEaError,
    "Eigenstructure assignment could not produce a trustworthy gain."
);
pyo3::create_exception!(
    mares_ea._core,
    SimulationError,
    MaresEaError,
    "A closed-loop simulation could not be run as asked."
);
pyo3::create_exception!(
    mares_ea._core,
    SweepError,
    MaresEaError,
    "A Monte Carlo sweep was misconfigured."
);

pyo3::create_exception!(
    mares_ea._core,
    BottomFollowingError,
    MaresEaError,
    "A bottom-following configuration (seabed, altimeter, estimator, guidance) is invalid."
);

/// Turn a core error into the Python exception of its category.
pub(crate) fn to_py_err(e: mares_ea_core::CoreError) -> PyErr {
    use mares_ea_core::ErrorKind;
    match e.kind {
        ErrorKind::Design => EigenstructureError::new_err(e.message),
        ErrorKind::Simulation => SimulationError::new_err(e.message),
        ErrorKind::Sweep => SweepError::new_err(e.message),
        ErrorKind::Bottom => BottomFollowingError::new_err(e.message),
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MaresEaError", py.get_type::<MaresEaError>())?;
    m.add("EigenstructureError", py.get_type::<EigenstructureError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("SweepError", py.get_type::<SweepError>())?;
    m.add(
        "BottomFollowingError",
        py.get_type::<BottomFollowingError>(),
    )?;
    m.add_function(wrap_pyfunction!(eigenstructure::assign_eigenstructure, m)?)?;
    mares::register(m)?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::sampled_transition, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::anti_windup_map, m)?)?;
    m.add(
        "OUTPUT_METRIC_NAMES",
        mares_ea_core::metrics::OUTPUT_METRIC_NAMES.to_vec(),
    )?;
    m.add(
        "INPUT_METRIC_NAMES",
        mares_ea_core::metrics::INPUT_METRIC_NAMES.to_vec(),
    )?;
    m.add("ANTI_WINDUP_GAIN", mares_ea_core::antiwindup::DEFAULT_GAIN)?;
    m.add("MAX_DELAY", mares_ea_core::sampled::MAX_DELAY)?;
    m.add("DEADBEAT_POLE", mares_ea_core::sampled::DEADBEAT_POLE)?;
    m.add_class::<montecarlo::SweepPlan>()?;
    m.add_class::<simulate::PyFeedforward>()?;
    m.add_function(wrap_pyfunction!(montecarlo::distribution_ppf, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::reference_values, m)?)?;
    bottom::register(m)?;
    vehicle::register(m)?;
    Ok(())
}
