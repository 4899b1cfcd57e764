//! `graspgmm.GmmModel`: the core's model, readable as numpy arrays.

use gmm_core::{GeometrySpec, GmmModel, Metadata, Normalization, OrientationEncoding};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{shape_str, to_f64, IntArg};
use crate::errors::{bad_model_argument, model_error};

/// A Gaussian mixture model of grasps in normalized space, with its normalization and metadata.
/// It pickles and copies through its JSON, which round-trips every float exactly.
#[pyclass(name = "GmmModel", module = "graspgmm", frozen)]
pub struct PyGmmModel {
    pub inner: GmmModel,
}

/// A geometry dict through JSON into the core's layout; errors name the field.
fn geometry_from_dict(py: Python<'_>, g: &Bound<'_, PyDict>) -> PyResult<GeometrySpec> {
    let text: String = py
        .import("json")?
        .call_method1("dumps", (g,))
        .map_err(|e| bad_model_argument(format!("`geometry` is not JSON-serializable: {e}")))?
        .extract()?;
    GeometrySpec::from_json(&text).map_err(model_error)
}

pub fn encoding_from_name(name: Option<&str>) -> PyResult<Option<OrientationEncoding>> {
    match name {
        None => Ok(None),
        Some(n) => OrientationEncoding::from_name(n).map(Some).ok_or_else(|| {
            bad_model_argument(format!(
                "unknown orientation_encoding {n:?}; expected one of {}",
                OrientationEncoding::ALL.map(|e| e.name()).join(", ")
            ))
        }),
    }
}

/// A dimension list as indices; the core checks them against D.
fn dims(name: &str, v: Vec<IntArg>) -> PyResult<Vec<usize>> {
    v.into_iter()
        .map(|i| match i {
            IntArg::Value(i) => usize::try_from(i)
                .map_err(|_| bad_model_argument(format!("`{name}` has a negative index {i}"))),
            IntArg::Invalid(r) => Err(bad_model_argument(format!(
                "`{name}` has an entry that is not an integer index: {r}"
            ))),
        })
        .collect()
}

#[pymethods]
impl PyGmmModel {
    /// Builds and validates a model.
    ///
    /// Parameters: priors (K,), means (K, D), covariances (K, D, D), all in normalized space;
    /// query_dims and output_dims, indices into the D dimensions; mean and scale (D,), the
    /// normalization x_normalized = (x - mean) / scale; orientation_encoding, "euler",
    /// "axis_angle", "rot6" or None for a plain-vector model; metadata, a JSON-compatible dict.
    #[new]
    #[pyo3(signature = (priors, means, covariances, query_dims, output_dims, mean, scale, orientation_encoding=None, metadata=None, *, geometry=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        priors: &Bound<'_, PyAny>,
        means: &Bound<'_, PyAny>,
        covariances: &Bound<'_, PyAny>,
        query_dims: Vec<IntArg>,
        output_dims: Vec<IntArg>,
        mean: &Bound<'_, PyAny>,
        scale: &Bound<'_, PyAny>,
        orientation_encoding: Option<&str>,
        metadata: Option<&Bound<'_, PyDict>>,
        geometry: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let (priors, ps) = to_f64(priors, "priors", bad_model_argument)?;
        let (means, ms) = to_f64(means, "means", bad_model_argument)?;
        let (covs, cs) = to_f64(covariances, "covariances", bad_model_argument)?;
        let (mean, _) = to_f64(mean, "mean", bad_model_argument)?;
        let (scale, _) = to_f64(scale, "scale", bad_model_argument)?;
        if ps.first() == Some(&0) {
            return Err(bad_model_argument(
                "`priors` is empty: a model needs at least one component".into(),
            ));
        }
        if ps.len() != 1 {
            return Err(bad_model_argument(format!(
                "`priors` must have shape (K,), got {}",
                shape_str(&ps)
            )));
        }
        if ms.len() != 2 || ms[0] != ps[0] {
            return Err(bad_model_argument(format!(
                "`means` must have shape (K, D) = ({}, D), got {}",
                ps[0],
                shape_str(&ms)
            )));
        }
        let d = ms[1];
        if cs != [ps[0], d, d] {
            return Err(bad_model_argument(format!(
                "`covariances` must have shape (K, D, D) = ({}, {d}, {d}), got {}",
                ps[0],
                shape_str(&cs)
            )));
        }
        let metadata = match metadata {
            None => Metadata::default(),
            Some(m) => {
                let text: String = py.import("json")?.call_method1("dumps", (m,))?.extract()?;
                serde_json::from_str(&text)
                    .map_err(|e| bad_model_argument(format!("`metadata` is invalid: {e}")))?
            }
        };
        let inner = GmmModel::new(
            priors,
            means,
            covs,
            d,
            dims("query_dims", query_dims)?,
            dims("output_dims", output_dims)?,
            encoding_from_name(orientation_encoding)?,
            Normalization { mean, scale },
            metadata,
        )
        .map_err(model_error)?;
        let inner = match geometry {
            None => inner,
            Some(g) => inner
                .with_geometry(Some(geometry_from_dict(py, g)?))
                .map_err(model_error)?,
        };
        Ok(Self { inner })
    }

    /// A copy of this model with the hand and object geometry attached (a dict in the layout of
    /// docs/geometry-format.md), or removed with None. Raises ModelError naming a bad field.
    #[pyo3(signature = (geometry))]
    fn with_geometry(&self, py: Python<'_>, geometry: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let spec = geometry.map(|g| geometry_from_dict(py, g)).transpose()?;
        let inner = self.inner.clone().with_geometry(spec).map_err(model_error)?;
        Ok(Self { inner })
    }

    /// The hand and object geometry as a dict (a fresh copy), or None.
    #[getter]
    fn geometry<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        match self.inner.geometry() {
            None => Ok(None),
            Some(g) => Ok(Some(py.import("json")?.call_method1("loads", (g.to_json(),))?)),
        }
    }

    /// Reads and validates a model file (JSON, see docs/model-format.md).
    #[staticmethod]
    fn load(path: std::path::PathBuf) -> PyResult<Self> {
        Ok(Self {
            inner: GmmModel::load(path).map_err(model_error)?,
        })
    }

    /// Parses and validates a model from JSON text.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        Ok(Self {
            inner: GmmModel::from_json(text).map_err(model_error)?,
        })
    }

    /// Writes the model file atomically.
    fn save(&self, path: std::path::PathBuf) -> PyResult<()> {
        self.inner.save(path).map_err(model_error)
    }

    /// The model as JSON text; floats round-trip exactly.
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// Number of components K.
    #[getter]
    fn n_components(&self) -> usize {
        self.inner.n_components()
    }

    /// Number of dimensions D.
    #[getter]
    fn n_dims(&self) -> usize {
        self.inner.n_dims()
    }

    /// Mixture weights, shape (K,).
    #[getter]
    fn priors<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.priors())
    }

    /// Component means in normalized space, shape (K, D).
    #[getter]
    fn means<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let (k, d) = (self.inner.n_components(), self.inner.n_dims());
        Ok(PyArray1::from_slice(py, self.inner.means())
            .reshape([k, d])?
            .into_any())
    }

    /// Component covariances in normalized space, shape (K, D, D).
    #[getter]
    fn covariances<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let (k, d) = (self.inner.n_components(), self.inner.n_dims());
        Ok(PyArray1::from_slice(py, self.inner.covariances())
            .reshape([k, d, d])?
            .into_any())
    }

    /// Indices of the query dimensions.
    #[getter]
    fn query_dims(&self) -> Vec<usize> {
        self.inner.query_dims().to_vec()
    }

    /// Indices of the output dimensions.
    #[getter]
    fn output_dims(&self) -> Vec<usize> {
        self.inner.output_dims().to_vec()
    }

    /// Normalization shift, shape (D,).
    #[getter]
    fn mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.inner.normalization().mean)
    }

    /// Normalization scale, shape (D,).
    #[getter]
    fn scale<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.inner.normalization().scale)
    }

    /// "euler", "axis_angle", "rot6", or None for a plain-vector model.
    #[getter]
    fn orientation_encoding(&self) -> Option<&'static str> {
        self.inner.orientation_encoding().map(|e| e.name())
    }

    /// Metadata as a dict (a fresh copy).
    #[getter]
    fn metadata<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = serde_json::to_string(self.inner.metadata()).unwrap_or_else(|_| "{}".into());
        py.import("json")?.call_method1("loads", (text,))
    }

    fn __repr__(&self) -> String {
        let m = self.inner.metadata();
        format!(
            "GmmModel(K={}, D={}, query_dims={:?}, output_dims={:?}, encoding={}, hand={}, object={})",
            self.inner.n_components(),
            self.inner.n_dims(),
            self.inner.query_dims(),
            self.inner.output_dims(),
            self.inner.orientation_encoding().map_or("None", |e| e.name()),
            m.hand.as_deref().unwrap_or("?"),
            m.object.as_deref().unwrap_or("?"),
        )
    }

    /// Pickles as `GmmModel.from_json(self.to_json())`: the file format, exact for every float
    /// and checked again when loaded.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let from_json = py.get_type::<PyGmmModel>().getattr("from_json")?;
        Ok((from_json, (self.inner.to_json(),)))
    }

    /// A model is immutable, so a copy shares nothing and is a clone of the core's model.
    fn __copy__(&self) -> Self {
        Self {
            inner: self.inner.clone(),
        }
    }

    /// As [`__copy__`](Self::__copy__): the core's model owns all its data.
    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.__copy__()
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyGmmModel>()
            .is_ok_and(|o| o.get().inner == self.inner)
    }
}
