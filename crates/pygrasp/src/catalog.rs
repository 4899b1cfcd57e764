//! `graspgmm.CatalogPlanner`: the core's catalogue of planners, keyed by object name.

use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};

use gmm_core::batch::{self, GraspBatch};
use gmm_core::{CatalogPlanner, CatalogWorkspace};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::batch::PyGraspBatch;
use crate::errors::{bad_argument, bad_model_argument, batch_error, catalog_error};
use crate::planner::{batch_poses, with_pose, PyGrasp, PyPlanner};

/// Planners of many objects, one hand, keyed by object name: `plan(hand_pose, name,
/// object_pose)` costs one name lookup more than the object's own planner, and gives its answer
/// bit for bit. It does not pickle (rebuild it from the model files).
#[pyclass(name = "CatalogPlanner", module = "graspgmm", frozen)]
pub struct PyCatalogPlanner {
    catalog: Arc<CatalogPlanner>,
    ws: Mutex<CatalogWorkspace>,
}

impl PyCatalogPlanner {
    fn build(catalog: CatalogPlanner) -> Self {
        let ws = CatalogWorkspace::new(&catalog);
        Self {
            catalog: Arc::new(catalog),
            ws: Mutex::new(ws),
        }
    }

    fn workspace(&self) -> MutexGuard<'_, CatalogWorkspace> {
        // Scratch memory only: a panic cannot leave it inconsistent in a way that matters.
        self.ws.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// `(name, value)` pairs of a dict whose keys are strings; ModelError otherwise.
fn entries<'py>(d: &Bound<'py, PyDict>, what: &str) -> PyResult<Vec<(String, Bound<'py, PyAny>)>> {
    d.iter()
        .map(|(k, v)| {
            let name = k
                .cast::<PyString>()
                .map_err(|_| bad_model_argument(format!("{what}: object names must be strings, got {k}")))?
                .to_string();
            Ok((name, v))
        })
        .collect()
}

#[pymethods]
impl PyCatalogPlanner {
    /// A catalogue of planners: `{object name: Planner}`, in the dict's order. The planners are
    /// shared, not copied. Raises ModelError for no entries, an empty name, or planners of
    /// different hands (their outputs or fingertips differ).
    #[new]
    fn new(planners: &Bound<'_, PyDict>) -> PyResult<Self> {
        let mut out = vec![];
        for (name, v) in entries(planners, "planners")? {
            let p = v
                .cast::<PyPlanner>()
                .map_err(|_| bad_model_argument(format!("planners[{name:?}] is not a Planner")))?;
            out.push((name, p.get().core()));
        }
        Ok(Self::build(
            CatalogPlanner::from_shared(out).map_err(catalog_error)?,
        ))
    }

    /// Loads `{object name: model file}` on all cores, each planner with its model's own
    /// settings (`Planner.load(path)`), without the GIL. Raises OSError for a file that cannot
    /// be read and ModelError for one that is not a model, naming the object; ModelError as
    /// the constructor.
    #[staticmethod]
    fn load(py: Python<'_>, models: &Bound<'_, PyDict>) -> PyResult<Self> {
        let mut paths = vec![];
        for (name, v) in entries(models, "models")? {
            let path: PathBuf = v
                .extract()
                .map_err(|_| bad_model_argument(format!("models[{name:?}] is not a path")))?;
            paths.push((name, path));
        }
        let catalog = py
            .detach(|| CatalogPlanner::load(&paths, None))
            .map_err(catalog_error)?;
        Ok(Self::build(catalog))
    }

    /// The object names, in the catalogue's order.
    #[getter]
    fn names(&self) -> Vec<String> {
        self.catalog.names().to_vec()
    }

    fn __len__(&self) -> usize {
        self.catalog.len()
    }

    fn __contains__(&self, name: &str) -> bool {
        self.catalog.index_of(name).is_some()
    }

    /// Plans a grasp of object `name`: hand_pose and object_pose (7,) in the world frame, as
    /// `Planner.plan`. Raises QueryError for a name the catalogue lacks or a malformed pose.
    fn plan(
        &self,
        hand_pose: &Bound<'_, PyAny>,
        name: &str,
        object_pose: &Bound<'_, PyAny>,
    ) -> PyResult<PyGrasp> {
        with_pose(hand_pose, "hand_pose", |h| {
            with_pose(object_pose, "object_pose", |o| {
                let mut ws = self.workspace();
                let g = self.catalog.plan(h, name, o, &mut ws).map_err(catalog_error)?;
                Ok(PyGrasp::from_core(&g, ws.last()))
            })
        })
    }

    /// Plans a batch: hand_poses (N, 7), names (N object names), object_pose (7,) or (N, 7).
    /// Inputs are validated first (an unknown name raises QueryError naming its row); the
    /// planning runs without the GIL on all cores. Row i equals `plan(hand_poses[i], names[i],
    /// object_pose[i])`.
    fn plan_batch(
        &self,
        py: Python<'_>,
        hand_poses: &Bound<'_, PyAny>,
        names: Vec<String>,
        object_pose: &Bound<'_, PyAny>,
    ) -> PyResult<PyGraspBatch> {
        let (hands, objects) = batch_poses(hand_poses, object_pose)?;
        let index = names
            .iter()
            .enumerate()
            .map(|(i, n)| {
                self.catalog
                    .index_of(n)
                    .ok_or_else(|| bad_argument(format!("row {i}: the catalogue has no object `{n}`")))
            })
            .collect::<PyResult<Vec<usize>>>()?;
        let catalog = self.catalog.as_ref();
        py.detach(|| {
            let mut out = GraspBatch::new();
            batch::plan_catalog_batch(catalog, &index, &hands, &objects, &mut out)?;
            // Every planner of a catalogue has the first's outputs and fingertips.
            let first = catalog.planner(0).map(Arc::as_ref);
            Ok(first.map(|p| PyGraspBatch::from_core(p, &out)))
        })
        .map_err(batch_error)?
        .ok_or_else(|| bad_argument("the catalogue is empty".into()))
    }

    fn __repr__(&self) -> String {
        format!("CatalogPlanner({} objects)", self.catalog.len())
    }
}
