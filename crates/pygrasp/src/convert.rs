//! Turning Python array-likes into contiguous f64 buffers with checked shapes.

use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// A copy of an array-like as float64, with its shape. Lists, tuples and arrays of any numeric
/// dtype are accepted (through `numpy.asarray`); anything else is an error naming `name`.
pub fn to_f64(
    obj: &Bound<'_, PyAny>,
    name: &str,
    err: fn(String) -> PyErr,
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let py = obj.py();
    let arr = match obj.cast::<PyArrayDyn<f64>>() {
        Ok(a) => a.clone(),
        Err(_) => {
            let np = py.import("numpy")?;
            let converted = np
                .call_method1("asarray", (obj, "float64"))
                .map_err(|e| err(format!("`{name}` is not a numeric array: {e}")))?;
            converted
                .cast_into::<PyArrayDyn<f64>>()
                .map_err(|_| err(format!("`{name}` is not a numeric array")))?
        }
    };
    let shape = arr.shape().to_vec();
    let ro = arr.readonly();
    // `as_slice` also succeeds for Fortran-ordered arrays (memory order, column-major), and a
    // column selection such as `x[:, [3, 4, 5]]` is one: only a C-ordered buffer is row-major.
    let data = match ro.as_slice() {
        Ok(s) if arr.is_c_contiguous() => s.to_vec(),
        _ => ro.as_array().iter().copied().collect(),
    };
    Ok((data, shape))
}

/// Formats a shape as numpy does, `(3, 7)`.
pub fn shape_str(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape.iter().map(usize::to_string).collect::<Vec<_>>().join(", ")
        ),
    }
}

/// A Python object's `repr`, for messages about a value that was refused.
fn repr_of(obj: Borrowed<'_, '_, PyAny>) -> String {
    obj.repr()
        .map_or_else(|_| "<unprintable>".into(), |r| r.to_string())
}

/// An integer argument as given. Extraction never fails, so that a float, a bool, a negative or
/// a huge int all reach [`IntArg::in_range`], which names the argument and its range (pyo3's
/// own `usize` extraction would raise TypeError or OverflowError instead).
pub enum IntArg {
    /// An int (or an object with `__index__`, such as numpy.int64) that fits an i64.
    Value(i64),
    /// Anything else, kept as its repr for the message.
    Invalid(String),
}

impl<'a, 'py> FromPyObject<'a, 'py> for IntArg {
    type Error = std::convert::Infallible;

    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> Result<Self, Self::Error> {
        // bool is an int subclass in Python; `max_attempts=True` is a mistake, not 1.
        if obj.is_instance_of::<pyo3::types::PyBool>() {
            return Ok(Self::Invalid(repr_of(obj)));
        }
        Ok(obj
            .extract::<i64>()
            .map_or_else(|_| Self::Invalid(repr_of(obj)), Self::Value))
    }
}

impl IntArg {
    /// The value when it is an integer in `lo..=hi`, else `err` with a message stating that
    /// whole range.
    pub fn in_range(&self, name: &str, lo: usize, hi: usize, err: fn(String) -> PyErr) -> PyResult<usize> {
        let found = match self {
            Self::Value(v) => match usize::try_from(*v) {
                Ok(u) if (lo..=hi).contains(&u) => return Ok(u),
                _ => v.to_string(),
            },
            Self::Invalid(r) => r.clone(),
        };
        Err(err(format!(
            "`{name}` must be an integer from {lo} to {hi}, got {found}"
        )))
    }
}

/// A float argument as given; extraction never fails, so that [`FloatArg::value`] raises the
/// project's error naming the argument rather than pyo3's TypeError.
pub enum FloatArg {
    /// A Python float, int or anything with `__float__` (not a bool).
    Value(f64),
    /// Anything else, kept as its repr for the message.
    Invalid(String),
}

impl<'a, 'py> FromPyObject<'a, 'py> for FloatArg {
    type Error = std::convert::Infallible;

    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> Result<Self, Self::Error> {
        if obj.is_instance_of::<pyo3::types::PyBool>() {
            return Ok(Self::Invalid(repr_of(obj)));
        }
        Ok(obj
            .extract::<f64>()
            .map_or_else(|_| Self::Invalid(repr_of(obj)), Self::Value))
    }
}

impl FloatArg {
    /// The number, or `err` naming `name` when it was not one. Its range is the core's to check.
    pub fn value(&self, name: &str, err: fn(String) -> PyErr) -> PyResult<f64> {
        match self {
            Self::Value(v) => Ok(*v),
            Self::Invalid(r) => Err(err(format!("`{name}` must be a number, got {r}"))),
        }
    }
}
