//! Binding of the eigenstructure-assignment solve.

use std::cell::RefCell;

use numpy::{Complex64, IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use mares_ea_core::{Designer, Free, Method, Problem, WarningKind};

use crate::convert::{
    col_major, col_major_complex, complex_to_numpy, complex_vec, to_numpy, to_numpy_complex,
};
use crate::{to_py_err, EigenstructureError};

thread_local! {
    /// A warm workspace per thread: a design then allocates little beyond its results (a
    /// fresh one allocated every buffer of every call). Results do not depend on it.
    static DESIGNER: RefCell<Designer> = RefCell::new(Designer::new());
}

pub fn parse_method(method: &str) -> PyResult<Method> {
    match method {
        "cls" => Ok(Method::Cls),
        "projection" => Ok(Method::Projection),
        other => Err(EigenstructureError::new_err(format!(
            "unknown method {other:?}: use 'cls' (constrained least squares) or 'projection'"
        ))),
    }
}

pub fn parse_free(free: &str) -> PyResult<Free> {
    match free {
        "robust" => Ok(Free::Robust),
        "min_norm" => Ok(Free::MinNorm),
        other => Err(EigenstructureError::new_err(format!(
            "unknown free {other:?}: use 'robust' (conditioning) or 'min_norm' (the paper's choice)"
        ))),
    }
}

fn warning_kind(kind: WarningKind) -> &'static str {
    match kind {
        WarningKind::NotMet => "not_met",
        WarningKind::OverSpecified => "over_specified",
        WarningKind::TiedByRow => "tied_by_row",
        WarningKind::IllConditioned => "ill_conditioned",
        WarningKind::NotPlaced => "not_placed",
    }
}

/// Assign eigenvalues and eigenvectors; returns a dict of the raw results.
#[pyfunction]
#[pyo3(signature = (a, b, eigenvalues, desired=None, weights=None, method="cls", state_names=Vec::new(), free="robust"))]
#[allow(clippy::too_many_arguments)]
pub fn assign_eigenstructure<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    eigenvalues: PyReadonlyArray1<'py, Complex64>,
    desired: Option<PyReadonlyArray2<'py, Complex64>>,
    weights: Option<PyReadonlyArray2<'py, f64>>,
    method: &str,
    state_names: Vec<String>,
    free: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let method = parse_method(method)?;
    let free = parse_free(free)?;
    let (n, na, a) = col_major(&a)?;
    let (nb, m, b) = col_major(&b)?;
    if n != na || nb != n {
        return Err(EigenstructureError::new_err(format!(
            "A must be square and B must have one row per state: got A {n}x{na}, B {nb}x{m}"
        )));
    }
    let eigenvalues = complex_vec(&eigenvalues)?;
    let desired = desired.map(|d| col_major_complex(&d)).transpose()?;
    let weights = weights.map(|w| col_major(&w)).transpose()?;
    for (name, dims) in [
        ("desired", desired.as_ref().map(|d| (d.0, d.1))),
        ("weights", weights.as_ref().map(|w| (w.0, w.1))),
    ] {
        if let Some((r, c)) = dims {
            if (r, c) != (n, n) {
                return Err(EigenstructureError::new_err(format!(
                    "{name} must be {n}x{n} (one column per eigenvalue), got {r}x{c}"
                )));
            }
        }
    }
    let problem = Problem {
        n,
        m,
        a: &a,
        b: &b,
        eigenvalues: &eigenvalues,
        desired: desired.as_ref().map(|d| d.2.as_slice()),
        weights: weights.as_ref().map(|w| w.2.as_slice()),
        method,
        free,
        state_names: &state_names,
    };
    let design = DESIGNER
        .with_borrow_mut(|designer| designer.design(&problem))
        .map_err(to_py_err)?;
    let out = PyDict::new(py);
    out.set_item("K", to_numpy(py, m, n, &design.k))?;
    out.set_item("eigenvalues", complex_to_numpy(py, &design.eigenvalues))?;
    out.set_item(
        "eigenvectors",
        to_numpy_complex(py, n, n, &design.eigenvectors),
    )?;
    out.set_item("residuals", design.residuals.clone().into_pyarray(py))?;
    out.set_item("condition_number", design.condition_number)?;
    out.set_item("initial_condition_number", design.initial_condition_number)?;
    out.set_item("iterations", design.iterations)?;
    out.set_item("converged", design.converged)?;
    out.set_item(
        "eigenvalue_condition_numbers",
        design.eigenvalue_condition_numbers.clone().into_pyarray(py),
    )?;
    let warnings: Vec<(&str, Option<usize>, String)> = design
        .warnings
        .iter()
        .map(|w| (warning_kind(w.kind), w.column, w.message.clone()))
        .collect();
    out.set_item("warnings", warnings)?;
    Ok(out)
}
