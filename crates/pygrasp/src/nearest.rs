//! `NearestGrasps`: the core's nearest stored grasp lookup (`gmm_core::nearest`).

use gmm_core::{batch, NearestGrasps};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

use crate::convert::{shape_str, to_f64};
use crate::errors::{bad_argument, bad_model_argument, batch_error, model_error, query_error};
use crate::model::PyGmmModel;
use crate::planner::batch_poses;

/// `(index, distance, hand_pose, joints)` of one lookup.
type Lookup<'py> = (usize, f64, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);
/// `(indices, distances, hand_poses)` of a batch.
type LookupBatch<'py> = (
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
);

/// The stored grasp nearest to a hand pose in a model's normalized query space: an exact
/// brute-force scan in the Rust core (see the stub for the arguments).
#[pyclass(name = "NearestGrasps", module = "graspgmm", frozen)]
pub struct PyNearestGrasps {
    inner: NearestGrasps,
}

#[pymethods]
impl PyNearestGrasps {
    #[new]
    fn new(model: &PyGmmModel, hand_poses: &Bound<'_, PyAny>, joints: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (poses, ps) = to_f64(hand_poses, "hand_poses", bad_model_argument)?;
        let (joints, js) = to_f64(joints, "joints", bad_model_argument)?;
        let n = match ps.as_slice() {
            [n, 7] if *n > 0 => *n,
            _ => {
                return Err(bad_model_argument(format!(
                    "`hand_poses` must have shape (N, 7) with N >= 1, got {}",
                    shape_str(&ps)
                )))
            }
        };
        let dout = model.inner.output_dims().len();
        if js.as_slice() != [n, dout] {
            return Err(bad_model_argument(format!(
                "`joints` must have shape ({n}, {dout}), got {}",
                shape_str(&js)
            )));
        }
        let inner = NearestGrasps::new(&model.inner, &poses, &joints).map_err(model_error)?;
        Ok(Self { inner })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Joints per grasp.
    #[getter]
    fn n_outputs(&self) -> usize {
        self.inner.n_outputs()
    }

    /// Bytes held by the lookup (features, poses, joints).
    #[getter]
    fn nbytes(&self) -> usize {
        self.inner.nbytes()
    }

    /// The nearest stored grasp to one hand pose: `(index, distance, hand_pose, joints)`, the
    /// pose in the world frame.
    fn lookup<'py>(
        &self,
        py: Python<'py>,
        hand_pose: &Bound<'py, PyAny>,
        object_pose: &Bound<'py, PyAny>,
    ) -> PyResult<Lookup<'py>> {
        let (hand, _) = to_f64(hand_pose, "hand_pose", bad_argument)?;
        let (object, _) = to_f64(object_pose, "object_pose", bad_argument)?;
        let near = self.inner.lookup(&hand, &object).map_err(query_error)?;
        Ok((
            near.index,
            near.distance,
            PyArray1::from_slice(py, &near.hand_pose),
            PyArray1::from_slice(py, self.inner.joints_of(near.index)),
        ))
    }

    /// The nearest stored grasp of every row of `hand_poses` (N, 7) against `object_pose` (7,)
    /// or (N, 7): `(indices int64 (N,), distances (N,), hand_poses (N, 7))`, GIL released.
    fn query<'py>(
        &self,
        py: Python<'py>,
        hand_poses: &Bound<'py, PyAny>,
        object_pose: &Bound<'py, PyAny>,
    ) -> PyResult<LookupBatch<'py>> {
        let (hands, objects) = batch_poses(hand_poses, object_pose)?;
        let inner = &self.inner;
        let mut found = Vec::new();
        py.detach(|| batch::lookup_batch(inner, &hands, &objects, &mut found))
            .map_err(batch_error)?;
        let idx: Vec<i64> = found.iter().map(|g| g.index as i64).collect();
        let dist: Vec<f64> = found.iter().map(|g| g.distance).collect();
        let poses: Vec<Vec<f64>> = found.iter().map(|g| g.hand_pose.to_vec()).collect();
        Ok((
            PyArray1::from_vec(py, idx),
            PyArray1::from_vec(py, dist),
            PyArray2::from_vec2(py, &poses).map_err(|e| bad_argument(e.to_string()))?,
        ))
    }

    /// Times `lookup` on each row of `hand_poses` (N, 7) against `object_pose` (7,) or (N, 7) in
    /// the core, one call at a time on one thread with the GIL released: nanoseconds per call,
    /// shape (N,), int64.
    fn time_lookups<'py>(
        &self,
        py: Python<'py>,
        hand_poses: &Bound<'py, PyAny>,
        object_pose: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let (hands, objects) = batch_poses(hand_poses, object_pose)?;
        let inner = &self.inner;
        let ns = py
            .detach(|| batch::time_lookups(inner, &hands, &objects))
            .map_err(batch_error)?;
        let ns = ns
            .into_iter()
            .map(|v| i64::try_from(v).unwrap_or(i64::MAX))
            .collect();
        Ok(PyArray1::from_vec(py, ns))
    }
}
