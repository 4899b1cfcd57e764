//! `graspgmm.Planner` and `graspgmm.Grasp`.

use std::sync::{Arc, Mutex, MutexGuard};

use gmm_core::batch::{self, GraspBatch};
use gmm_core::{
    pose_from_slice, BatchError, CheckOutcome, Planner, PlannerConfig, Workspace, MAX_ATTEMPTS,
    MAX_BACKOFF_STEPS, MAX_NARROW_PHASE,
};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::prelude::*;

use crate::batch::PyGraspBatch;
use crate::convert::{shape_str, to_f64, FloatArg, IntArg};
use crate::errors::{
    bad_argument, bad_config, bad_state, batch_error, model_error, planner_error, query_error,
};
use crate::model::PyGmmModel;

/// A grasp's check outcome as pickled: collision_free, clearance, attempt, checks, component,
/// backoff, narrow_phase, budget_exhausted.
type CheckFields = (bool, f64, usize, usize, usize, f64, usize, bool);

/// A planned grasp in the world frame. It pickles and copies through its fields.
#[pyclass(name = "Grasp", module = "graspgmm", frozen)]
#[derive(Clone)]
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

impl PyGrasp {
    /// The grasp `g` a plan returned, with the joints and fingertips left in `ws`.
    pub(crate) fn from_core(g: &gmm_core::Grasp, ws: &Workspace) -> Self {
        Self {
            hand_pose: g.hand_pose,
            joints: ws.joints().to_vec(),
            joints_cov: ws.joints_cov().to_vec(),
            projected: g.plan.projected,
            nearest_component: g.plan.nearest_component,
            mahalanobis: g.plan.mahalanobis,
            membership: g.plan.membership,
            check: g.check,
            fingertips: ws.fingertip_distances().to_vec(),
        }
    }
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
    /// Narrow-phase calls (GJK and EPA runs) the check made (0 when unchecked).
    #[getter]
    fn narrow_phase(&self) -> usize {
        self.check.map_or(0, |c| c.narrow_phase)
    }
    /// The check stopped when its narrow-phase budget (`max_narrow_phase`) was spent: the
    /// grasp is the least-penetrating fully checked try and is not collision-free.
    #[getter]
    fn budget_exhausted(&self) -> bool {
        self.check.is_some_and(|c| c.budget_exhausted)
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
    /// The pickle constructor: the fields in the order of [`__reduce__`](Self::__reduce__);
    /// `check` is (collision_free, clearance, attempt, checks, component, backoff, narrow_phase,
    /// budget_exhausted) or None.
    /// Raises GraspGmmError when `joints_cov` is not n × n.
    #[staticmethod]
    #[allow(clippy::too_many_arguments)]
    fn _from_fields(
        hand_pose: [f64; 7],
        joints: Vec<f64>,
        joints_cov: Vec<f64>,
        projected: bool,
        nearest_component: usize,
        mahalanobis: f64,
        membership: f64,
        check: Option<CheckFields>,
        fingertips: Vec<f64>,
    ) -> PyResult<Self> {
        if joints_cov.len() != joints.len() * joints.len() {
            return Err(bad_state(format!(
                "pickled Grasp has {} joints but {} covariance entries",
                joints.len(),
                joints_cov.len()
            )));
        }
        let check = check.map(|c| CheckOutcome {
            collision_free: c.0,
            clearance: c.1,
            attempt: c.2,
            checks: c.3,
            component: c.4,
            backoff: c.5,
            narrow_phase: c.6,
            budget_exhausted: c.7,
        });
        Ok(Self {
            hand_pose,
            joints,
            joints_cov,
            projected,
            nearest_component,
            mahalanobis,
            membership,
            check,
            fingertips,
        })
    }

    /// Pickles as its fields; floats (NaN included) round-trip exactly.
    #[allow(clippy::type_complexity)]
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        (
            [f64; 7],
            Vec<f64>,
            Vec<f64>,
            bool,
            usize,
            f64,
            f64,
            Option<CheckFields>,
            Vec<f64>,
        ),
    )> {
        let check = self.check.map(|c| {
            (
                c.collision_free,
                c.clearance,
                c.attempt,
                c.checks,
                c.component,
                c.backoff,
                c.narrow_phase,
                c.budget_exhausted,
            )
        });
        Ok((
            py.get_type::<PyGrasp>().getattr("_from_fields")?,
            (
                self.hand_pose,
                self.joints.clone(),
                self.joints_cov.clone(),
                self.projected,
                self.nearest_component,
                self.mahalanobis,
                self.membership,
                check,
                self.fingertips.clone(),
            ),
        ))
    }

    /// A grasp is immutable; the copy is a clone of its fields.
    fn __copy__(&self) -> Self {
        self.clone()
    }

    /// As [`__copy__`](Self::__copy__).
    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.clone()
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

/// The real-time planner: membership, projection and GMR on a model. It pickles through the
/// model's JSON and its settings; a copy shares the (immutable) precomputation and has its own
/// workspace.
#[pyclass(name = "Planner", module = "graspgmm", frozen)]
pub struct PyPlanner {
    planner: Arc<Planner>,
    ws: Mutex<Workspace>,
    model: Py<PyGmmModel>,
}

/// A pose argument as a 7-slice: float64 numpy arrays are read in place, sequences copied.
pub(crate) fn with_pose<R>(
    obj: &Bound<'_, PyAny>,
    name: &str,
    f: impl FnOnce(&[f64]) -> PyResult<R>,
) -> PyResult<R> {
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
/// one per row (N, 7). Returns the flat poses, as [`gmm_core::batch`] takes them.
pub(crate) fn batch_poses(
    hand_poses: &Bound<'_, PyAny>,
    object_pose: &Bound<'_, PyAny>,
) -> PyResult<(Vec<f64>, Vec<f64>)> {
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
    match os.as_slice() {
        [7] => {}
        [m, 7] if *m == n => {}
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
    Ok((hands, objects))
}

/// The constructor's keywords as the core's config; without `sigma`, the model's own
/// ([`PlannerConfig::for_model`]) and its trust radii; `trust_radii=None` means "unless `sigma`
/// is given". Integers are range-checked here, so that the message states
/// the whole range whatever was passed; the floats' ranges are checked by
/// `Planner::with_config`. Raises ConfigError.
#[allow(clippy::too_many_arguments)]
fn planner_config(
    model: &gmm_core::GmmModel,
    sigma: Option<FloatArg>,
    trust_radii: Option<bool>,
    check_geometry: bool,
    max_attempts: IntArg,
    max_penetration: FloatArg,
    clearance_horizon: FloatArg,
    backoff_steps: IntArg,
    backoff_margin: FloatArg,
    max_narrow_phase: IntArg,
) -> PyResult<PlannerConfig> {
    let base = PlannerConfig::for_model(model);
    Ok(PlannerConfig {
        // An explicit sigma plans with that one sigma, unless trust radii are asked for too.
        trust_radii: trust_radii.unwrap_or(sigma.is_none()),
        sigma: match sigma {
            None => base.sigma,
            Some(s) => s.value("sigma", bad_config)?,
        },
        check_geometry,
        max_attempts: max_attempts.in_range("max_attempts", 1, MAX_ATTEMPTS, bad_config)?,
        max_penetration: max_penetration.value("max_penetration", bad_config)?,
        clearance_horizon: clearance_horizon.value("clearance_horizon", bad_config)?,
        backoff_steps: backoff_steps.in_range("backoff_steps", 0, MAX_BACKOFF_STEPS, bad_config)?,
        backoff_margin: backoff_margin.value("backoff_margin", bad_config)?,
        max_narrow_phase: max_narrow_phase.in_range("max_narrow_phase", 1, MAX_NARROW_PHASE, bad_config)?,
    })
}

impl PyPlanner {
    /// The core planner, shared with calls that run without the GIL.
    pub(crate) fn core(&self) -> Arc<Planner> {
        Arc::clone(&self.planner)
    }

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
    /// (`metadata["planner_sigma"]`), else the paper's 1. A model with per-component trust radii
    /// (`metadata["component_sigma"]`, `graspgmm fit --trust-samples`) is planned with them
    /// instead: a query is kept when it lies within some component's radius, else projected onto
    /// the radius of the component of least distance over radius. `trust_radii=None` uses them
    /// unless `sigma` is given; True or False forces it. When the model carries geometry and
    /// `check_geometry` is true, every plan is checked against the object and, if the placement
    /// penetrates by more than `max_penetration` (m), up to `max_attempts` tries are made on the
    /// next-nearest components, each with up to `backoff_steps` back-off repairs along the
    /// approach axis (`backoff_margin` m beyond the depth). Clearances are measured up to
    /// `clearance_horizon` (m).
    ///
    /// Raises ConfigError for a setting of the wrong type or out of range (max_attempts is an
    /// integer from 1 to 16, backoff_steps from 0 to 8, max_narrow_phase from 1 to 1048576, sigma
    /// positive and finite, the lengths
    /// finite and non-negative), ModelError when the model cannot be planned with.
    #[new]
    #[pyo3(
        signature = (model, sigma=None, *, trust_radii=None, check_geometry=true, max_attempts=IntArg::Value(4), max_penetration=FloatArg::Value(5e-4), clearance_horizon=FloatArg::Value(5e-3), backoff_steps=IntArg::Value(0), backoff_margin=FloatArg::Value(2e-3), max_narrow_phase=IntArg::Value(96)),
        // pyo3 cannot render the IntArg/FloatArg defaults itself.
        text_signature = "(model, sigma=None, *, trust_radii=None, check_geometry=True, max_attempts=4, max_penetration=0.0005, clearance_horizon=0.005, backoff_steps=0, backoff_margin=0.002, max_narrow_phase=96)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        model: &PyGmmModel,
        sigma: Option<FloatArg>,
        trust_radii: Option<bool>,
        check_geometry: bool,
        max_attempts: IntArg,
        max_penetration: FloatArg,
        clearance_horizon: FloatArg,
        backoff_steps: IntArg,
        backoff_margin: FloatArg,
        max_narrow_phase: IntArg,
    ) -> PyResult<Self> {
        let config = planner_config(
            &model.inner,
            sigma,
            trust_radii,
            check_geometry,
            max_attempts,
            max_penetration,
            clearance_horizon,
            backoff_steps,
            backoff_margin,
            max_narrow_phase,
        )?;
        Self::build(py, model.inner.clone(), config)
    }

    /// Loads a model file and precomputes a planner for it (keywords and errors as for the
    /// constructor; OSError when the file cannot be read).
    #[staticmethod]
    #[pyo3(
        signature = (path, sigma=None, *, trust_radii=None, check_geometry=true, max_attempts=IntArg::Value(4), max_penetration=FloatArg::Value(5e-4), clearance_horizon=FloatArg::Value(5e-3), backoff_steps=IntArg::Value(0), backoff_margin=FloatArg::Value(2e-3), max_narrow_phase=IntArg::Value(96)),
        text_signature = "(path, sigma=None, *, trust_radii=None, check_geometry=True, max_attempts=4, max_penetration=0.0005, clearance_horizon=0.005, backoff_steps=0, backoff_margin=0.002, max_narrow_phase=96)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn load(
        py: Python<'_>,
        path: std::path::PathBuf,
        sigma: Option<FloatArg>,
        trust_radii: Option<bool>,
        check_geometry: bool,
        max_attempts: IntArg,
        max_penetration: FloatArg,
        clearance_horizon: FloatArg,
        backoff_steps: IntArg,
        backoff_margin: FloatArg,
        max_narrow_phase: IntArg,
    ) -> PyResult<Self> {
        let model = gmm_core::GmmModel::load(path).map_err(model_error)?;
        let config = planner_config(
            &model,
            sigma,
            trust_radii,
            check_geometry,
            max_attempts,
            max_penetration,
            clearance_horizon,
            backoff_steps,
            backoff_margin,
            max_narrow_phase,
        )?;
        Self::build(py, model, config)
    }

    /// The model this planner was built from.
    #[getter]
    fn model(&self, py: Python<'_>) -> Py<PyGmmModel> {
        self.model.clone_ref(py)
    }

    /// The projection threshold (the components' radius when no trust radii are used).
    #[getter]
    fn sigma(&self) -> f64 {
        self.planner.config().sigma
    }

    /// Whether this planner projects onto the model's per-component trust radii
    /// (`metadata["component_sigma"]`).
    #[getter]
    fn trust_radii(&self) -> bool {
        self.planner.uses_trust_radii()
    }

    /// The projection radius of each component, shape (K,): its trust radius, or `sigma`.
    #[getter]
    fn radii<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.planner.radii())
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
                Ok(PyGrasp::from_core(&g, &ws))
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
        let (hands, objects) = batch_poses(hand_poses, object_pose)?;
        let planner = self.planner.as_ref();
        py.detach(|| {
            let mut out = GraspBatch::new();
            batch::plan_batch(planner, &hands, &objects, &mut out)?;
            Ok(PyGraspBatch::from_core(planner, &out))
        })
        .map_err(batch_error)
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
        let (hands, objects) = batch_poses(hand_poses, object_pose)?;
        let planner = self.planner.as_ref();
        let ns = py
            .detach(|| batch::time_plans(planner, &hands, &objects))
            .map_err(|e| match e {
                // Timing reports the query's own error, as `plan` would.
                BatchError::Row { error, .. } => query_error(error),
                e => batch_error(e),
            })?;
        let ns = ns
            .into_iter()
            .map(|v| i64::try_from(v).unwrap_or(i64::MAX))
            .collect();
        Ok(PyArray1::from_vec(py, ns))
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

    /// Extra distance (m) of each back-off step.
    #[getter]
    fn backoff_margin(&self) -> f64 {
        self.planner.config().backoff_margin
    }

    /// Narrow-phase budget (GJK and EPA runs) of one checked plan.
    #[getter]
    fn max_narrow_phase(&self) -> usize {
        self.planner.config().max_narrow_phase
    }

    /// The pickle constructor: a planner for the model `text` (JSON) with every setting given
    /// positionally, in the order of [`__reduce__`](Self::__reduce__).
    #[staticmethod]
    #[allow(clippy::too_many_arguments)]
    fn _from_json(
        py: Python<'_>,
        text: &str,
        sigma: FloatArg,
        trust_radii: bool,
        check_geometry: bool,
        max_attempts: IntArg,
        max_penetration: FloatArg,
        clearance_horizon: FloatArg,
        backoff_steps: IntArg,
        backoff_margin: FloatArg,
        max_narrow_phase: IntArg,
    ) -> PyResult<Self> {
        let model = gmm_core::GmmModel::from_json(text).map_err(model_error)?;
        let config = planner_config(
            &model,
            Some(sigma),
            Some(trust_radii),
            check_geometry,
            max_attempts,
            max_penetration,
            clearance_horizon,
            backoff_steps,
            backoff_margin,
            max_narrow_phase,
        )?;
        Self::build(py, model, config)
    }

    /// Pickles as the model's JSON and every setting, sigma resolved: the planner rebuilt from
    /// them is the same planner and plans bit for bit as this one.
    #[allow(clippy::type_complexity)]
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        (String, f64, bool, bool, usize, f64, f64, usize, f64, usize),
    )> {
        let c = self.planner.config();
        let text = self.model.get().inner.to_json();
        Ok((
            py.get_type::<PyPlanner>().getattr("_from_json")?,
            (
                text,
                c.sigma,
                c.trust_radii,
                c.check_geometry,
                c.max_attempts,
                c.max_penetration,
                c.clearance_horizon,
                c.backoff_steps,
                c.backoff_margin,
                c.max_narrow_phase,
            ),
        ))
    }

    /// The precomputed planner is immutable and shared; the copy gets its own workspace, so
    /// that it does not wait on this one's lock.
    fn __copy__(&self, py: Python<'_>) -> Self {
        Self {
            planner: Arc::clone(&self.planner),
            ws: Mutex::new(Workspace::new(&self.planner)),
            model: self.model.clone_ref(py),
        }
    }

    /// As [`__copy__`](Self::__copy__): nothing reachable from a planner is mutable.
    fn __deepcopy__(&self, py: Python<'_>, _memo: &Bound<'_, PyAny>) -> Self {
        self.__copy__(py)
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
            "Planner(K={}, query_dims={}, outputs={}, sigma={}, trust_radii={}, checks_geometry={})",
            self.planner.n_components(),
            self.planner.n_query(),
            self.planner.n_outputs(),
            self.planner.config().sigma,
            if self.planner.uses_trust_radii() {
                "True"
            } else {
                "False"
            },
            self.planner.geometry().is_some()
        )
    }
}
