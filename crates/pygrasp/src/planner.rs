//! `graspgmm.Planner`, `graspgmm.Grasp` and `graspgmm.GraspBatch`.

use std::sync::{Arc, Mutex, MutexGuard};

use gmm_core::{pose_from_slice, CheckOutcome, Grasp, Planner, PlannerConfig, Workspace};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::prelude::*;
use rayon::prelude::*;

use crate::convert::{shape_str, to_f64};
use crate::errors::{bad_argument, model_error, planner_error, query_error};
use crate::model::PyGmmModel;

/// Queries per parallel work item in `plan_batch`: large enough to amortize a workspace, small
/// enough to balance two to a few dozen cores.
const BATCH_CHUNK: usize = 1024;

/// A planned grasp in the world frame.
#[pyclass(name = "Grasp", module = "graspgmm._core", frozen)]
pub struct PyGrasp {
    hand_pose: [f64; 7],
    joints: Vec<f64>,
    joints_cov: Vec<f64>,
    #[pyo3(get)]
    projected: bool,
    #[pyo3(get)]
    nearest_component: usize,
    #[pyo3(get)]
    mahalanobis: f64,
    #[pyo3(get)]
    membership: f64,
    check: Option<CheckOutcome>,
    fingertips: Vec<f64>,
}

#[pymethods]
impl PyGrasp {
    /// Whether the planner checked this grasp against the geometry.
    #[getter]
    fn checked(&self) -> bool {
        self.check.is_some()
    }
    /// The placement penetrates the object by at most `max_penetration`; None when unchecked.
    #[getter]
    fn collision_free(&self) -> Option<bool> {
        self.check.map(|c| c.collision_free)
    }
    /// Smallest signed hand-object distance (m) at the placement, negative when penetrating,
    /// capped at the clearance horizon; NaN when unchecked.
    #[getter]
    fn clearance(&self) -> f64 {
        self.check.map_or(f64::NAN, |c| c.clearance)
    }
    /// Which try produced the grasp, from 1 (the paper's plan) to `max_attempts`.
    #[getter]
    fn attempts(&self) -> usize {
        self.check.map_or(1, |c| c.attempt)
    }
    /// Placements checked in all (0 when unchecked).
    #[getter]
    fn checks(&self) -> usize {
        self.check.map_or(0, |c| c.checks)
    }
    /// Component the grasp was projected onto.
    #[getter]
    fn component(&self) -> usize {
        self.check.map_or(self.nearest_component, |c| c.component)
    }
    /// Distance (m) the palm was backed off along its approach axis.
    #[getter]
    fn backoff(&self) -> f64 {
        self.check.map_or(0.0, |c| c.backoff)
    }
    /// Signed distance (m) of each fingertip to the object, shape (n_fingertips,); empty when
    /// unchecked.
    #[getter]
    fn fingertip_distances<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.fingertips)
    }
    /// Planned hand pose (x, y, z, qx, qy, qz, qw) in the world frame, shape (7,).
    #[getter]
    fn hand_pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.hand_pose)
    }
    /// Predicted finger joints (GMR mean), shape (n,).
    #[getter]
    fn joints<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.joints)
    }
    /// Predicted joint covariance, shape (n, n).
    #[getter]
    fn joints_cov<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let n = self.joints.len();
        Ok(PyArray1::from_slice(py, &self.joints_cov)
            .reshape([n, n])?
            .into_any())
    }
    fn __repr__(&self) -> String {
        format!(
            "Grasp(hand_pose={:?}, joints={:?}, projected={}, nearest_component={}, mahalanobis={:.4}, membership={:.4e}{})",
            self.hand_pose,
            self.joints,
            self.projected,
            self.nearest_component,
            self.mahalanobis,
            self.membership,
            self.check.map_or(String::new(), |c| format!(
                ", collision_free={}, clearance={:.4}, attempts={}",
                c.collision_free, c.clearance, c.attempt
            ))
        )
    }
}

/// The results of `Planner.plan_batch`: one row per query.
#[pyclass(name = "GraspBatch", module = "graspgmm._core", frozen)]
pub struct PyGraspBatch {
    n: usize,
    dout: usize,
    hand_pose: Vec<f64>,
    joints: Vec<f64>,
    joints_cov: Vec<f64>,
    projected: Vec<bool>,
    nearest_component: Vec<i64>,
    mahalanobis: Vec<f64>,
    membership: Vec<f64>,
    checked: bool,
    n_tips: usize,
    collision_free: Vec<bool>,
    clearance: Vec<f64>,
    attempts: Vec<i64>,
    checks: Vec<i64>,
    component: Vec<i64>,
    backoff: Vec<f64>,
    fingertips: Vec<f64>,
}

#[pymethods]
impl PyGraspBatch {
    /// Whether the planner checked the grasps against the geometry.
    #[getter]
    fn checked(&self) -> bool {
        self.checked
    }
    /// Whether each placement is collision-free, shape (N,), bool (all False when unchecked).
    #[getter]
    fn collision_free<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, &self.collision_free)
    }
    /// Clearance (m) of each placement, shape (N,) (NaN when unchecked).
    #[getter]
    fn clearance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.clearance)
    }
    /// Which try produced each grasp (1 = the paper's plan), shape (N,), int64.
    #[getter]
    fn attempts<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        PyArray1::from_slice(py, &self.attempts)
    }
    /// Placements checked per query, shape (N,), int64.
    #[getter]
    fn checks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        PyArray1::from_slice(py, &self.checks)
    }
    /// Component each grasp was projected onto, shape (N,), int64.
    #[getter]
    fn component<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        PyArray1::from_slice(py, &self.component)
    }
    /// Back-off distance (m) per grasp, shape (N,).
    #[getter]
    fn backoff<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.backoff)
    }
    /// Fingertip distances (m), shape (N, n_fingertips) (n_fingertips = 0 when unchecked).
    #[getter]
    fn fingertip_distances<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(PyArray1::from_slice(py, &self.fingertips)
            .reshape([self.n, self.n_tips])?
            .into_any())
    }
    /// Planned hand poses in the world frame, shape (N, 7).
    #[getter]
    fn hand_pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(PyArray1::from_slice(py, &self.hand_pose)
            .reshape([self.n, 7])?
            .into_any())
    }
    /// Predicted joints, shape (N, n).
    #[getter]
    fn joints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(PyArray1::from_slice(py, &self.joints)
            .reshape([self.n, self.dout])?
            .into_any())
    }
    /// Predicted joint covariances, shape (N, n, n).
    #[getter]
    fn joints_cov<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(PyArray1::from_slice(py, &self.joints_cov)
            .reshape([self.n, self.dout, self.dout])?
            .into_any())
    }
    /// Whether each query was projected, shape (N,), bool.
    #[getter]
    fn projected<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, &self.projected)
    }
    /// Nearest component of each query, shape (N,), int64.
    #[getter]
    fn nearest_component<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        PyArray1::from_slice(py, &self.nearest_component)
    }
    /// Mahalanobis distance of each query to its nearest component, shape (N,).
    #[getter]
    fn mahalanobis<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.mahalanobis)
    }
    /// Membership of each query, shape (N,).
    #[getter]
    fn membership<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.membership)
    }
    fn __len__(&self) -> usize {
        self.n
    }
    fn __repr__(&self) -> String {
        format!(
            "GraspBatch(N={}, projected={})",
            self.n,
            self.projected.iter().filter(|&&p| p).count()
        )
    }
}

/// The real-time planner: membership, projection and GMR on a model.
#[pyclass(name = "Planner", module = "graspgmm._core", frozen)]
pub struct PyPlanner {
    planner: Arc<Planner>,
    ws: Mutex<Workspace>,
    model: Py<PyGmmModel>,
}

/// A pose argument as a 7-slice: float64 numpy arrays are read in place, sequences copied.
fn with_pose<R>(obj: &Bound<'_, PyAny>, name: &str, f: impl FnOnce(&[f64]) -> PyResult<R>) -> PyResult<R> {
    if let Ok(arr) = obj.extract::<PyReadonlyArray1<'_, f64>>() {
        if let Ok(s) = arr.as_slice() {
            return f(s);
        }
    }
    let (data, shape) = to_f64(obj, name, bad_argument)?;
    if shape.len() != 1 {
        return Err(bad_argument(format!(
            "`{name}` must have shape (7,), got {}",
            shape_str(&shape)
        )));
    }
    f(&data)
}

/// Batch inputs, validated while the GIL is held: hand poses (N, 7) and one object pose (7,) or
/// one per row (N, 7). Returns the flat poses, N and whether objects are per row.
fn batch_poses(
    hand_poses: &Bound<'_, PyAny>,
    object_pose: &Bound<'_, PyAny>,
) -> PyResult<(Vec<f64>, Vec<f64>, usize, bool)> {
    let (hands, hs) = to_f64(hand_poses, "hand_poses", bad_argument)?;
    let (objects, os) = to_f64(object_pose, "object_pose", bad_argument)?;
    let n = match hs.as_slice() {
        [n, 7] => *n,
        _ => {
            return Err(bad_argument(format!(
                "`hand_poses` must have shape (N, 7), got {}",
                shape_str(&hs)
            )))
        }
    };
    let per_row_object = match os.as_slice() {
        [7] => false,
        [m, 7] if *m == n => true,
        _ => {
            return Err(bad_argument(format!(
                "`object_pose` must have shape (7,) or ({n}, 7), got {}",
                shape_str(&os)
            )))
        }
    };
    for (i, h) in hands.chunks_exact(7).enumerate() {
        pose_from_slice("hand_poses", h).map_err(|e| bad_argument(format!("row {i}: {e}")))?;
    }
    for (i, o) in objects.chunks_exact(7).enumerate() {
        pose_from_slice("object_pose", o).map_err(|e| bad_argument(format!("row {i}: {e}")))?;
    }
    Ok((hands, objects, n, per_row_object))
}

/// The constructor's keywords as the core's config (validated by `Planner::with_config`);
/// without `sigma`, the model's own ([`PlannerConfig::for_model`]).
#[allow(clippy::too_many_arguments)]
fn planner_config(
    model: &gmm_core::GmmModel,
    sigma: Option<f64>,
    check_geometry: bool,
    max_attempts: usize,
    max_penetration: f64,
    clearance_horizon: f64,
    backoff_steps: usize,
    backoff_margin: f64,
) -> PlannerConfig {
    let base = PlannerConfig::for_model(model);
    PlannerConfig {
        sigma: sigma.unwrap_or(base.sigma),
        check_geometry,
        max_attempts,
        max_penetration,
        clearance_horizon,
        backoff_steps,
        backoff_margin,
    }
}

impl PyPlanner {
    fn workspace(&self) -> MutexGuard<'_, Workspace> {
        // A panic cannot leave a workspace half-written in a way that matters: it is scratch.
        self.ws.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn build(py: Python<'_>, model: gmm_core::GmmModel, config: PlannerConfig) -> PyResult<Self> {
        let planner = Planner::with_config(model.clone(), config).map_err(planner_error)?;
        let ws = Workspace::new(&planner);
        Ok(Self {
            planner: Arc::new(planner),
            ws: Mutex::new(ws),
            model: Py::new(py, PyGmmModel { inner: model })?,
        })
    }
}

#[pymethods]
impl PyPlanner {
    /// Precomputes a planner for `model`. A query is projected when its Mahalanobis distance to
    /// every component exceeds `sigma`: by default the σ the model was validated with
    /// (`metadata["planner_sigma"]`), else the paper's 1. When the model carries geometry and
    /// `check_geometry` is true, every plan is checked against the object and, if the placement
    /// penetrates by more than `max_penetration` (m), up to `max_attempts` tries are made on the
    /// next-nearest components, each with up to `backoff_steps` back-off repairs along the
    /// approach axis (`backoff_margin` m beyond the depth). Clearances are measured up to
    /// `clearance_horizon` (m).
    #[new]
    #[pyo3(signature = (model, sigma=None, *, check_geometry=true, max_attempts=4, max_penetration=5e-4, clearance_horizon=5e-3, backoff_steps=0, backoff_margin=2e-3))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        model: &PyGmmModel,
        sigma: Option<f64>,
        check_geometry: bool,
        max_attempts: usize,
        max_penetration: f64,
        clearance_horizon: f64,
        backoff_steps: usize,
        backoff_margin: f64,
    ) -> PyResult<Self> {
        let config = planner_config(
            &model.inner,
            sigma,
            check_geometry,
            max_attempts,
            max_penetration,
            clearance_horizon,
            backoff_steps,
            backoff_margin,
        );
        Self::build(py, model.inner.clone(), config)
    }

    /// Loads a model file and precomputes a planner for it (keywords as for the constructor).
    #[staticmethod]
    #[pyo3(signature = (path, sigma=None, *, check_geometry=true, max_attempts=4, max_penetration=5e-4, clearance_horizon=5e-3, backoff_steps=0, backoff_margin=2e-3))]
    #[allow(clippy::too_many_arguments)]
    fn load(
        py: Python<'_>,
        path: std::path::PathBuf,
        sigma: Option<f64>,
        check_geometry: bool,
        max_attempts: usize,
        max_penetration: f64,
        clearance_horizon: f64,
        backoff_steps: usize,
        backoff_margin: f64,
    ) -> PyResult<Self> {
        let model = gmm_core::GmmModel::load(path).map_err(model_error)?;
        let config = planner_config(
            &model,
            sigma,
            check_geometry,
            max_attempts,
            max_penetration,
            clearance_horizon,
            backoff_steps,
            backoff_margin,
        );
        Self::build(py, model, config)
    }

    /// The model this planner was built from.
    #[getter]
    fn model(&self, py: Python<'_>) -> Py<PyGmmModel> {
        self.model.clone_ref(py)
    }

    /// The projection threshold.
    #[getter]
    fn sigma(&self) -> f64 {
        self.planner.config().sigma
    }

    /// Number of query dimensions.
    #[getter]
    fn n_query(&self) -> usize {
        self.planner.n_query()
    }

    /// Number of predicted joints.
    #[getter]
    fn n_outputs(&self) -> usize {
        self.planner.n_outputs()
    }

    /// Plans a grasp from the hand and object poses (x, y, z, qx, qy, qz, qw), world frame.
    fn plan(&self, hand_pose: &Bound<'_, PyAny>, object_pose: &Bound<'_, PyAny>) -> PyResult<PyGrasp> {
        with_pose(hand_pose, "hand_pose", |h| {
            with_pose(object_pose, "object_pose", |o| {
                let mut ws = self.workspace();
                let g = self.planner.plan(h, o, &mut ws).map_err(query_error)?;
                Ok(PyGrasp {
                    hand_pose: g.hand_pose,
                    joints: ws.joints().to_vec(),
                    joints_cov: ws.joints_cov().to_vec(),
                    projected: g.plan.projected,
                    nearest_component: g.plan.nearest_component,
                    mahalanobis: g.plan.mahalanobis,
                    membership: g.plan.membership,
                    check: g.check,
                    fingertips: ws.fingertip_distances().to_vec(),
                })
            })
        })
    }

    /// Plans a batch: hand_poses (N, 7), object_pose (7,) or (N, 7). Inputs are validated first;
    /// the planning runs without the GIL on all cores.
    fn plan_batch(
        &self,
        py: Python<'_>,
        hand_poses: &Bound<'_, PyAny>,
        object_pose: &Bound<'_, PyAny>,
    ) -> PyResult<PyGraspBatch> {
        let (hands, objects, n, per_row_object) = batch_poses(hand_poses, object_pose)?;
        let planner = self.planner.as_ref();
        if planner.orientation_encoding().is_none() {
            return Err(query_error(gmm_core::QueryError::NoOrientationEncoding));
        }
        let dout = planner.n_outputs();
        let n_tips = planner.geometry().map_or(0, |g| g.fingertip_names().len());
        let mut out = PyGraspBatch::zeroed(n, dout, planner.geometry().is_some(), n_tips);
        let failure: Option<(usize, gmm_core::QueryError)> = py.detach(|| {
            // Every output is cut into the same row chunks, so each work item writes its rows in
            // place: no per-row pushes, no concatenation afterwards.
            out.row_chunks(BATCH_CHUNK)
                .into_par_iter()
                .map(|mut rows| {
                    let mut ws = Workspace::new(planner);
                    for r in 0..rows.projected.len() {
                        let i = rows.start + r;
                        let obj = if per_row_object {
                            &objects[i * 7..i * 7 + 7]
                        } else {
                            &objects[..]
                        };
                        let g = planner
                            .plan(&hands[i * 7..i * 7 + 7], obj, &mut ws)
                            .map_err(|e| (i, e))?;
                        rows.write(r, &g, &ws);
                    }
                    Ok(())
                })
                .find_any(|r: &Result<(), (usize, gmm_core::QueryError)>| r.is_err())
                .and_then(Result::err)
        });
        if let Some((i, e)) = failure {
            return Err(bad_argument(format!("row {i}: {e}")));
        }
        Ok(out)
    }

    /// Checks a given placement against the geometry: the palm at `palm_pose` (7,) in the
    /// object frame with model outputs `outputs` (n_outputs,). Returns (clearance,
    /// fingertip_distances) in metres. Raises QueryError when the planner has no geometry.
    fn check_placement<'py>(
        &self,
        py: Python<'py>,
        palm_pose: &Bound<'py, PyAny>,
        outputs: &Bound<'py, PyAny>,
    ) -> PyResult<(f64, Bound<'py, PyArray1<f64>>)> {
        let (o, _) = to_f64(outputs, "outputs", bad_argument)?;
        with_pose(palm_pose, "palm_pose", |p| {
            let mut ws = self.workspace();
            let c = self
                .planner
                .check_placement(p, &o, &mut ws)
                .map_err(query_error)?;
            Ok((c, PyArray1::from_slice(py, ws.fingertip_distances())))
        })
    }

    /// Link poses (x, y, z, qx, qy, qz, qw) in the object frame for the palm at `palm_pose`
    /// (7,) in the object frame and model outputs `outputs`, shape (n_links, 7), in the order of
    /// `link_names`: the core's own forward kinematics.
    fn link_poses<'py>(
        &self,
        py: Python<'py>,
        palm_pose: &Bound<'py, PyAny>,
        outputs: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (o, _) = to_f64(outputs, "outputs", bad_argument)?;
        with_pose(palm_pose, "palm_pose", |p| {
            let mut ws = self.workspace();
            self.planner
                .check_placement(p, &o, &mut ws)
                .map_err(query_error)?;
            let links = ws.check_workspace().map_or(&[][..], |c| c.link_poses());
            let mut flat = Vec::with_capacity(links.len() * 7);
            for l in links {
                let (t, q) = (l.translation, l.rotation);
                flat.extend_from_slice(&[t.x, t.y, t.z, q.x, q.y, q.z, q.w]);
            }
            Ok(PyArray1::from_vec(py, flat).reshape([links.len(), 7])?.into_any())
        })
    }

    /// Times `plan` on each row of `hand_poses` (N, 7) against `object_pose` (7,) or (N, 7)
    /// inside the core, one call at a time on one thread with the GIL released: nanoseconds per
    /// call, shape (N,), int64. Each call is timed with `std::time::Instant` (about 20 ns of it is
    /// the clock).
    fn time_plans<'py>(
        &self,
        py: Python<'py>,
        hand_poses: &Bound<'py, PyAny>,
        object_pose: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let (hands, objects, _, per_row_object) = batch_poses(hand_poses, object_pose)?;
        let planner = self.planner.as_ref();
        let out: Result<Vec<i64>, gmm_core::QueryError> = py.detach(|| {
            let mut ws = Workspace::new(planner);
            hands
                .chunks_exact(7)
                .enumerate()
                .map(|(i, h)| {
                    let o = if per_row_object {
                        &objects[i * 7..i * 7 + 7]
                    } else {
                        &objects[..]
                    };
                    let t = std::time::Instant::now();
                    let g = planner.plan(h, o, &mut ws)?;
                    let ns = t.elapsed().as_nanos() as i64;
                    std::hint::black_box(g);
                    Ok(ns)
                })
                .collect()
        });
        Ok(PyArray1::from_vec(py, out.map_err(query_error)?))
    }

    /// Link names of the geometry's chain (empty without geometry).
    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.planner
            .geometry()
            .map_or_else(Vec::new, |g| g.link_names().to_vec())
    }

    /// Fingertip names, in the order of `fingertip_distances` (empty without geometry).
    #[getter]
    fn fingertip_names(&self) -> Vec<String> {
        self.planner
            .geometry()
            .map_or_else(Vec::new, |g| g.fingertip_names().to_vec())
    }

    /// Whether planned grasps are checked against the model's geometry.
    #[getter]
    fn checks_geometry(&self) -> bool {
        self.planner.geometry().is_some()
    }

    /// Tries per query when a placement collides.
    #[getter]
    fn max_attempts(&self) -> usize {
        self.planner.config().max_attempts
    }

    /// Penetration (m) still counted collision-free.
    #[getter]
    fn max_penetration(&self) -> f64 {
        self.planner.config().max_penetration
    }

    /// Distance (m) up to which clearances are measured.
    #[getter]
    fn clearance_horizon(&self) -> f64 {
        self.planner.config().clearance_horizon
    }

    /// Back-off repairs per try.
    #[getter]
    fn backoff_steps(&self) -> usize {
        self.planner.config().backoff_steps
    }

    /// Plans a query already in the model's query dimensions (object frame, encoded orientation,
    /// physical units). Returns (q_star, joints, joints_cov, projected, nearest_component,
    /// mahalanobis, membership).
    #[allow(clippy::type_complexity)]
    fn plan_query<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyAny>,
        bool,
        usize,
        f64,
        f64,
    )> {
        let (data, shape) = to_f64(q, "q", bad_argument)?;
        if shape.len() != 1 {
            return Err(bad_argument(format!(
                "`q` must have shape ({},), got {}",
                self.planner.n_query(),
                shape_str(&shape)
            )));
        }
        let mut ws = self.workspace();
        let plan = self.planner.plan_query(&data, &mut ws).map_err(query_error)?;
        let n = self.planner.n_outputs();
        Ok((
            PyArray1::from_slice(py, ws.query_star()),
            PyArray1::from_slice(py, ws.joints()),
            PyArray1::from_slice(py, ws.joints_cov())
                .reshape([n, n])?
                .into_any(),
            plan.projected,
            plan.nearest_component,
            plan.mahalanobis,
            plan.membership,
        ))
    }

    /// Mahalanobis distances (normalized space) of a query in the model's query dimensions to
    /// every component, shape (K,).
    fn mahalanobis<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (data, shape) = to_f64(q, "q", bad_argument)?;
        if shape.len() != 1 {
            return Err(bad_argument(format!(
                "`q` must be one query, got shape {}",
                shape_str(&shape)
            )));
        }
        let mut out = vec![0.0; self.planner.n_components()];
        let mut ws = self.workspace();
        self.planner
            .mahalanobis_all(&data, &mut ws, &mut out)
            .map_err(query_error)?;
        Ok(PyArray1::from_vec(py, out))
    }

    fn __repr__(&self) -> String {
        format!(
            "Planner(K={}, query_dims={}, outputs={}, sigma={}, checks_geometry={})",
            self.planner.n_components(),
            self.planner.n_query(),
            self.planner.n_outputs(),
            self.planner.config().sigma,
            self.planner.geometry().is_some()
        )
    }
}

impl PyGraspBatch {
    fn zeroed(n: usize, dout: usize, checked: bool, n_tips: usize) -> Self {
        Self {
            n,
            dout,
            hand_pose: vec![0.0; n * 7],
            joints: vec![0.0; n * dout],
            joints_cov: vec![0.0; n * dout * dout],
            projected: vec![false; n],
            nearest_component: vec![0; n],
            mahalanobis: vec![0.0; n],
            membership: vec![0.0; n],
            checked,
            n_tips,
            collision_free: vec![false; n],
            clearance: vec![f64::NAN; n],
            attempts: vec![1; n],
            checks: vec![0; n],
            component: vec![0; n],
            backoff: vec![0.0; n],
            fingertips: vec![0.0; n * n_tips],
        }
    }

    /// Disjoint mutable views of `chunk` rows each, for parallel in-place writes.
    fn row_chunks(&mut self, chunk: usize) -> Vec<Rows<'_>> {
        fn take<'a, T>(s: &mut &'a mut [T], n: usize) -> &'a mut [T] {
            let all = std::mem::take(s);
            let (a, b) = all.split_at_mut(n.min(all.len()));
            *s = b;
            a
        }
        let (dout, tips) = (self.dout, self.n_tips);
        let mut hp = &mut self.hand_pose[..];
        let mut jo = &mut self.joints[..];
        let mut jc = &mut self.joints_cov[..];
        let mut pr = &mut self.projected[..];
        let mut ne = &mut self.nearest_component[..];
        let mut ma = &mut self.mahalanobis[..];
        let mut me = &mut self.membership[..];
        let mut cf = &mut self.collision_free[..];
        let mut cl = &mut self.clearance[..];
        let mut at = &mut self.attempts[..];
        let mut ch = &mut self.checks[..];
        let mut co = &mut self.component[..];
        let mut bo = &mut self.backoff[..];
        let mut ft = &mut self.fingertips[..];
        let mut out = Vec::with_capacity(self.n.div_ceil(chunk.max(1)));
        let mut start = 0;
        while start < self.n {
            let m = chunk.min(self.n - start);
            out.push(Rows {
                start,
                dout,
                tips,
                hand_pose: take(&mut hp, m * 7),
                joints: take(&mut jo, m * dout),
                joints_cov: take(&mut jc, m * dout * dout),
                projected: take(&mut pr, m),
                nearest: take(&mut ne, m),
                mahalanobis: take(&mut ma, m),
                membership: take(&mut me, m),
                collision_free: take(&mut cf, m),
                clearance: take(&mut cl, m),
                attempts: take(&mut at, m),
                checks: take(&mut ch, m),
                component: take(&mut co, m),
                backoff: take(&mut bo, m),
                fingertips: take(&mut ft, m * tips),
            });
            start += m;
        }
        out
    }
}

/// Rows `start..start + projected.len()` of every output of a batch.
struct Rows<'a> {
    start: usize,
    dout: usize,
    tips: usize,
    hand_pose: &'a mut [f64],
    joints: &'a mut [f64],
    joints_cov: &'a mut [f64],
    projected: &'a mut [bool],
    nearest: &'a mut [i64],
    mahalanobis: &'a mut [f64],
    membership: &'a mut [f64],
    collision_free: &'a mut [bool],
    clearance: &'a mut [f64],
    attempts: &'a mut [i64],
    checks: &'a mut [i64],
    component: &'a mut [i64],
    backoff: &'a mut [f64],
    fingertips: &'a mut [f64],
}

impl Rows<'_> {
    #[inline]
    fn write(&mut self, r: usize, g: &Grasp, ws: &Workspace) {
        let (dout, tips) = (self.dout, self.tips);
        self.hand_pose[r * 7..r * 7 + 7].copy_from_slice(&g.hand_pose);
        self.joints[r * dout..(r + 1) * dout].copy_from_slice(ws.joints());
        self.joints_cov[r * dout * dout..(r + 1) * dout * dout].copy_from_slice(ws.joints_cov());
        self.projected[r] = g.plan.projected;
        self.nearest[r] = g.plan.nearest_component as i64;
        self.mahalanobis[r] = g.plan.mahalanobis;
        self.membership[r] = g.plan.membership;
        self.component[r] = g.plan.nearest_component as i64;
        if let Some(c) = g.check {
            self.collision_free[r] = c.collision_free;
            self.clearance[r] = c.clearance;
            self.attempts[r] = c.attempt as i64;
            self.checks[r] = c.checks as i64;
            self.component[r] = c.component as i64;
            self.backoff[r] = c.backoff;
            self.fingertips[r * tips..(r + 1) * tips].copy_from_slice(ws.fingertip_distances());
        }
    }
}
