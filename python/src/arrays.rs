//! numpy arrays in and out: shape and dtype checks that name the argument,
//! and images and matrices handed to Python without a copy.

use lie::{Matrix4, Se3};
use nalgebra::SMatrix;
use numpy::ndarray::{Array, Array2, Dimension, ShapeBuilder};
use numpy::{
    IntoPyArray, PyArray2, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// One axis of an expected shape.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Dim {
    /// Any length; the name is what the message calls it, e.g. "N".
    Any(&'static str),
    Is(usize),
}

/// A shape as Python writes it: "(5, 3)", "(5,)".
fn python_tuple(items: &[String]) -> String {
    let trailing_comma = if items.len() == 1 { "," } else { "" };
    format!("({}{trailing_comma})", items.join(", "))
}

pub(crate) fn python_shape(shape: &[usize]) -> String {
    python_tuple(&shape.iter().map(usize::to_string).collect::<Vec<_>>())
}

fn describe_shape(shape: &[Dim]) -> String {
    let axes: Vec<String> = shape
        .iter()
        .map(|d| match d {
            Dim::Any(name) => (*name).to_owned(),
            Dim::Is(n) => n.to_string(),
        })
        .collect();
    python_tuple(&axes)
}

fn shape_matches(found: &[usize], expected: &[Dim]) -> bool {
    found.len() == expected.len()
        && found.iter().zip(expected).all(|(&n, d)| match d {
            Dim::Any(_) => true,
            Dim::Is(m) => n == *m,
        })
}

/// "a float64 array of shape (5, 3)", or the Python type of a non-array.
fn describe_value(value: &Bound<'_, PyAny>) -> String {
    match value.cast::<PyUntypedArray>() {
        Ok(array) => format!(
            "a {} array of shape {}",
            array.dtype(),
            python_shape(array.shape())
        ),
        Err(_) => format!(
            "an object of type {}",
            value
                .get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_else(|_| "?".into())
        ),
    }
}

/// A float32 numpy array argument of the given shape, copied out in C order
/// (any strides are accepted), with its actual shape. Other dtypes are
/// refused rather than converted, so that a float64 array is not silently
/// rounded and copied.
pub(crate) fn f32_array(
    name: &str,
    value: &Bound<'_, PyAny>,
    shape: &[Dim],
) -> PyResult<(Vec<f32>, Vec<usize>)> {
    typed_array(name, value, shape, "float32")
}

/// Whether `value` is a numpy array of element type `T`.
pub(crate) fn is_array_of<T: numpy::Element>(value: &Bound<'_, PyAny>) -> bool {
    value.cast::<PyArrayDyn<T>>().is_ok()
}

/// [`f32_array`] for any element type; `dtypes` is what the message says
/// the argument must be, e.g. "uint8 or float32" where the caller tries
/// several.
pub(crate) fn typed_array<T: numpy::Element + Copy>(
    name: &str,
    value: &Bound<'_, PyAny>,
    shape: &[Dim],
    dtypes: &str,
) -> PyResult<(Vec<T>, Vec<usize>)> {
    let refuse = || {
        PyValueError::new_err(format!(
            "{name} must be a {dtypes} numpy array of shape {}, got {}",
            describe_shape(shape),
            describe_value(value)
        ))
    };
    let array = value.cast::<PyArrayDyn<T>>().map_err(|_| refuse())?;
    let readonly = array
        .try_readonly()
        .map_err(|e| PyValueError::new_err(format!("{name}: {e}")))?;
    let view = readonly.as_array();
    if !shape_matches(view.shape(), shape) {
        return Err(refuse());
    }
    Ok((view.iter().copied().collect(), view.shape().to_vec()))
}

/// A real-valued R×C matrix argument: any numpy array or nested sequence of
/// integers or floats (converted to float64, as a pose or K is small).
pub(crate) fn f64_matrix<const R: usize, const C: usize>(
    name: &str,
    value: &Bound<'_, PyAny>,
) -> PyResult<SMatrix<f64, R, C>> {
    let shape = [Dim::Is(R), Dim::Is(C)];
    let refuse = |found: String| {
        PyValueError::new_err(format!(
            "{name} must be a real {} array (float64, float32 or integer), got {found}",
            describe_shape(&shape)
        ))
    };
    let numpy = value.py().import("numpy")?;
    let array = numpy
        .call_method1("asarray", (value,))
        .map_err(|e| refuse(format!("something numpy cannot read as an array ({e})")))?;
    let untyped = array
        .cast::<PyUntypedArray>()
        .map_err(|_| refuse(describe_value(value)))?;
    let real = matches!(untyped.dtype().kind(), b'i' | b'u' | b'f');
    if !real || !shape_matches(untyped.shape(), &shape) {
        return Err(refuse(describe_value(&array)));
    }
    let converted = array.call_method1("astype", ("float64",))?;
    let matrix = converted.cast::<PyArray2<f64>>()?.try_readonly()?;
    let view = matrix.as_array();
    Ok(SMatrix::from_fn(|i, j| view[[i, j]]))
}

/// A numpy array of `shape` over `data` (C order), without copying.
pub(crate) fn to_numpy<'py, T: numpy::Element, D: Dimension>(
    py: Python<'py>,
    shape: impl ShapeBuilder<Dim = D>,
    data: Vec<T>,
) -> PyResult<Bound<'py, numpy::PyArray<T, D>>> {
    Array::from_shape_vec(shape, data)
        .map(|array| array.into_pyarray(py))
        .map_err(|e| {
            PyRuntimeError::new_err(format!("internal: image buffer of the wrong size: {e}"))
        })
}

/// A 4×4 (or any) matrix as a float64 numpy array.
pub(crate) fn matrix_to_numpy<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    matrix: &SMatrix<f64, R, C>,
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((R, C), |(i, j)| matrix[(i, j)]).into_pyarray(py)
}

/// Python's unit of length for poses and depth (BOP's), against the
/// metres of the library.
pub(crate) const MM_PER_M: f64 = 1000.0;

/// The 4×4 matrix of a pose whose translation is in metres, with the
/// translation in millimetres.
pub(crate) fn matrix_mm(pose_m: &Se3) -> Matrix4<f64> {
    let mut m = pose_m.matrix();
    for row in 0..3 {
        m[(row, 3)] *= MM_PER_M;
    }
    m
}

/// A 4×4 pose argument with its translation in millimetres, as a pose in
/// metres. Non-finite entries and non-rotations are refused.
pub(crate) fn pose_from_mm(name: &str, value: &Bound<'_, PyAny>) -> PyResult<Se3> {
    let mut m: Matrix4<f64> = f64_matrix(name, value)?;
    if !m.iter().all(|v| v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name} has a non-finite entry"
        )));
    }
    for row in 0..3 {
        m[(row, 3)] /= MM_PER_M;
    }
    Se3::from_matrix(&m).map_err(|e| crate::errors::argument_error(name, &e))
}
