//! numpy <-> column-major conversions.

use numpy::ndarray::{Array1, Array2};
use numpy::{Complex64, IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use mares_ea_core::Complex;

/// Column-major copy of a 2-D array of any memory layout.
pub fn col_major(a: &PyReadonlyArray2<'_, f64>) -> (usize, usize, Vec<f64>) {
    let v = a.as_array();
    let (r, c) = v.dim();
    (r, c, v.t().iter().copied().collect())
}

pub fn col_major_complex(a: &PyReadonlyArray2<'_, Complex64>) -> (usize, usize, Vec<Complex>) {
    let v = a.as_array();
    let (r, c) = v.dim();
    (
        r,
        c,
        v.t().iter().map(|z| Complex::new(z.re, z.im)).collect(),
    )
}

pub fn complex_vec(a: &PyReadonlyArray1<'_, Complex64>) -> Vec<Complex> {
    a.as_array()
        .iter()
        .map(|z| Complex::new(z.re, z.im))
        .collect()
}

/// A C-ordered numpy array from a column-major buffer.
pub fn to_numpy<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    data: &[f64],
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((rows, cols), |(i, j)| data[i + j * rows]).into_pyarray(py)
}

pub fn to_numpy_complex<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    data: &[Complex],
) -> Bound<'py, PyArray2<Complex64>> {
    Array2::from_shape_fn((rows, cols), |(i, j)| {
        let z = data[i + j * rows];
        Complex64::new(z.re, z.im)
    })
    .into_pyarray(py)
}

pub fn complex_to_numpy<'py>(py: Python<'py>, data: &[Complex]) -> Bound<'py, PyArray1<Complex64>> {
    Array1::from_iter(data.iter().map(|z| Complex64::new(z.re, z.im))).into_pyarray(py)
}
