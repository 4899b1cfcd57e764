//! `graspgmm.GraspBatch`: the rows of `Planner.plan_batch` (`gmm_core::batch`) as numpy
//! columns.

use gmm_core::batch::GraspBatch;
use gmm_core::Planner;
use numpy::{Element, PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::prelude::*;

use crate::errors::bad_state;

/// The results of `Planner.plan_batch`: one row per query. It pickles and copies through its
/// fields.
#[pyclass(name = "GraspBatch", module = "graspgmm", frozen)]
#[derive(Clone)]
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
    narrow_phase: Vec<i64>,
    budget_exhausted: Vec<bool>,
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
    /// Narrow-phase calls (GJK and EPA runs) of each check, shape (N,), int64 (0 when unchecked).
    #[getter]
    fn narrow_phase<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        PyArray1::from_slice(py, &self.narrow_phase)
    }
    /// Whether each check stopped on its narrow-phase budget, shape (N,), bool (those grasps are
    /// not collision-free).
    #[getter]
    fn budget_exhausted<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, &self.budget_exhausted)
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
    /// The pickle constructor: the fields as [`__reduce__`](Self::__reduce__) groups them.
    /// Raises GraspGmmError when an array's length does not fit the shape.
    #[staticmethod]
    fn _from_fields(
        shape: (usize, usize, bool, usize),
        floats: BatchFloats<In<'_, f64>>,
        bools: BatchBools<In<'_, bool>>,
        ints: BatchInts<In<'_, i64>>,
    ) -> PyResult<Self> {
        let (n, dout, checked, n_tips) = shape;
        let (hand_pose, joints, joints_cov, mahalanobis, membership, clearance, backoff, fingertips) = floats;
        let (projected, collision_free, budget_exhausted) = bools;
        let (nearest_component, attempts, checks, component, narrow_phase) = ints;
        let out = Self {
            n,
            dout,
            hand_pose: flat(&hand_pose),
            joints: flat(&joints),
            joints_cov: flat(&joints_cov),
            projected: flat(&projected),
            nearest_component: flat(&nearest_component),
            mahalanobis: flat(&mahalanobis),
            membership: flat(&membership),
            checked,
            n_tips,
            collision_free: flat(&collision_free),
            clearance: flat(&clearance),
            attempts: flat(&attempts),
            checks: flat(&checks),
            component: flat(&component),
            backoff: flat(&backoff),
            narrow_phase: flat(&narrow_phase),
            budget_exhausted: flat(&budget_exhausted),
            fingertips: flat(&fingertips),
        };
        let lengths = [
            ("hand_pose", out.hand_pose.len(), n.checked_mul(7)),
            ("joints", out.joints.len(), n.checked_mul(dout)),
            (
                "joints_cov",
                out.joints_cov.len(),
                dout.checked_mul(dout).and_then(|d2| n.checked_mul(d2)),
            ),
            ("projected", out.projected.len(), Some(n)),
            ("nearest_component", out.nearest_component.len(), Some(n)),
            ("mahalanobis", out.mahalanobis.len(), Some(n)),
            ("membership", out.membership.len(), Some(n)),
            ("collision_free", out.collision_free.len(), Some(n)),
            ("clearance", out.clearance.len(), Some(n)),
            ("attempts", out.attempts.len(), Some(n)),
            ("checks", out.checks.len(), Some(n)),
            ("component", out.component.len(), Some(n)),
            ("backoff", out.backoff.len(), Some(n)),
            ("narrow_phase", out.narrow_phase.len(), Some(n)),
            ("budget_exhausted", out.budget_exhausted.len(), Some(n)),
            ("fingertip_distances", out.fingertips.len(), n.checked_mul(n_tips)),
        ];
        for (name, found, expected) in lengths {
            if Some(found) != expected {
                return Err(bad_state(format!(
                    "pickled GraspBatch of {n} rows has {found} `{name}` entries"
                )));
            }
        }
        Ok(out)
    }

    /// Pickles as its fields, as flat arrays; floats (NaN included) round-trip exactly.
    #[allow(clippy::type_complexity)]
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        (
            (usize, usize, bool, usize),
            BatchFloats<Out<'py, f64>>,
            BatchBools<Out<'py, bool>>,
            BatchInts<Out<'py, i64>>,
        ),
    )> {
        let f = |v: &[f64]| PyArray1::from_slice(py, v);
        let b = |v: &[bool]| PyArray1::from_slice(py, v);
        let i = |v: &[i64]| PyArray1::from_slice(py, v);
        Ok((
            py.get_type::<PyGraspBatch>().getattr("_from_fields")?,
            (
                (self.n, self.dout, self.checked, self.n_tips),
                (
                    f(&self.hand_pose),
                    f(&self.joints),
                    f(&self.joints_cov),
                    f(&self.mahalanobis),
                    f(&self.membership),
                    f(&self.clearance),
                    f(&self.backoff),
                    f(&self.fingertips),
                ),
                (
                    b(&self.projected),
                    b(&self.collision_free),
                    b(&self.budget_exhausted),
                ),
                (
                    i(&self.nearest_component),
                    i(&self.attempts),
                    i(&self.checks),
                    i(&self.component),
                    i(&self.narrow_phase),
                ),
            ),
        ))
    }

    /// Results are immutable; the copy is a clone of the fields.
    fn __copy__(&self) -> Self {
        self.clone()
    }

    /// As [`__copy__`](Self::__copy__).
    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.clone()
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

/// A batch's float fields as pickled, each flat: hand_pose, joints, joints_cov, mahalanobis,
/// membership, clearance, backoff, fingertip_distances.
type BatchFloats<A> = (A, A, A, A, A, A, A, A);
/// A batch's bool fields as pickled: projected, collision_free, budget_exhausted.
type BatchBools<A> = (A, A, A);
/// A batch's integer fields as pickled: nearest_component, attempts, checks, component,
/// narrow_phase.
type BatchInts<A> = (A, A, A, A, A);
/// How `GraspBatch._from_fields` reads an array: any contiguity, the exact dtype.
type In<'py, T> = PyReadonlyArray1<'py, T>;
/// How `GraspBatch.__reduce__` writes one.
type Out<'py, T> = Bound<'py, PyArray1<T>>;

/// A 1-D array's elements in order, whatever its strides.
fn flat<T: Element + Copy>(a: &PyReadonlyArray1<'_, T>) -> Vec<T> {
    a.as_array().iter().copied().collect()
}

impl PyGraspBatch {
    /// The columns of a core batch, with the values unchecked rows report: not collision-free,
    /// NaN clearance, attempt 1, no checks, the nearest component, no back-off.
    pub(crate) fn from_core(planner: &Planner, batch: &GraspBatch) -> Self {
        let n = batch.len();
        let grasps = batch.grasps();
        let column = |f: &dyn Fn(&gmm_core::Grasp) -> f64| grasps.iter().map(f).collect::<Vec<_>>();
        let int =
            |f: &dyn Fn(&gmm_core::Grasp) -> usize| grasps.iter().map(|g| f(g) as i64).collect::<Vec<_>>();
        Self {
            n,
            dout: planner.n_outputs(),
            hand_pose: grasps.iter().flat_map(|g| g.hand_pose).collect(),
            joints: batch.joints().to_vec(),
            joints_cov: batch.joints_cov().to_vec(),
            projected: grasps.iter().map(|g| g.plan.projected).collect(),
            nearest_component: int(&|g| g.plan.nearest_component),
            mahalanobis: column(&|g| g.plan.mahalanobis),
            membership: column(&|g| g.plan.membership),
            checked: planner.geometry().is_some(),
            n_tips: batch.n_fingertips(),
            collision_free: grasps
                .iter()
                .map(|g| g.check.is_some_and(|c| c.collision_free))
                .collect(),
            clearance: column(&|g| g.check.map_or(f64::NAN, |c| c.clearance)),
            attempts: int(&|g| g.check.map_or(1, |c| c.attempt)),
            checks: int(&|g| g.check.map_or(0, |c| c.checks)),
            component: int(&|g| g.check.map_or(g.plan.nearest_component, |c| c.component)),
            backoff: column(&|g| g.check.map_or(0.0, |c| c.backoff)),
            narrow_phase: int(&|g| g.check.map_or(0, |c| c.narrow_phase)),
            budget_exhausted: grasps
                .iter()
                .map(|g| g.check.is_some_and(|c| c.budget_exhausted))
                .collect(),
            fingertips: batch.fingertip_distances().to_vec(),
        }
    }
}
