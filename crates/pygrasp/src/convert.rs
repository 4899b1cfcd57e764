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
