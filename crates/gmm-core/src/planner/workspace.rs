//! The caller-owned scratch memory of the query path.

use super::kernel::{Block, LANES};
use super::{tri, Planner, MAX_ATTEMPTS};
use crate::collision::CheckWorkspace;

/// Scratch memory for one thread's queries. Create it once with [`Workspace::new`] and pass it to
/// every call: the query path then allocates nothing.
#[derive(Debug, Clone)]
pub struct Workspace {
    pub(super) k: usize,
    pub(super) dq: usize,
    pub(super) dout: usize,
    /// Squared Mahalanobis distances, `K` rounded up to a block.
    pub(super) d2: Vec<Block>,
    /// Whitened residuals `W_k (q − μ_k)` of the membership pass, `dq` per block of `K`.
    pub(super) resid: Vec<Block>,
    /// Per-component accumulator, `K`.
    pub(super) acc: Vec<Block>,
    /// Per-component exponentials, then GMR weights β, `K`.
    pub(super) beta: Vec<Block>,
    /// β², `K`.
    pub(super) beta2: Vec<Block>,
    /// Normalized query, then normalized projected query, `dq`.
    pub(super) q: Vec<f64>,
    /// Projected query in physical units, `dq`.
    pub(super) q_star: Vec<f64>,
    /// Predicted joints, physical units, `dout`.
    pub(super) joints: Vec<f64>,
    /// Predicted joint covariance, physical units, row-major `dout × dout`.
    pub(super) joints_cov: Vec<f64>,
    /// Lower triangle of the covariance before denormalization, `tri(dout)`.
    pub(super) cov_tri: Vec<f64>,
    /// The normalized query before projection, `dq` (fallback tries start from it).
    pub(super) q0: Vec<f64>,
    /// The nearest components in Mahalanobis order and their squared distances (first
    /// `max_attempts` entries are used).
    pub(super) order: [usize; MAX_ATTEMPTS],
    pub(super) order_d2: [f64; MAX_ATTEMPTS],
    /// The least-penetrating try so far: joints, covariance and query.
    pub(super) best_joints: Vec<f64>,
    pub(super) best_cov: Vec<f64>,
    pub(super) best_q_star: Vec<f64>,
    /// Geometry scratch, present when the planner checks.
    pub(super) check: Option<CheckWorkspace>,
}

impl Workspace {
    /// Scratch memory sized for `planner`.
    pub fn new(planner: &Planner) -> Self {
        let (k, kp, dq, dout) = (planner.k, planner.kp, planner.dq, planner.dout);
        Self {
            k,
            dq,
            dout,
            d2: vec![[0.0; LANES]; kp / LANES],
            resid: vec![[0.0; LANES]; dq * kp / LANES],
            acc: vec![[0.0; LANES]; kp / LANES],
            beta: vec![[0.0; LANES]; kp / LANES],
            beta2: vec![[0.0; LANES]; kp / LANES],
            q: vec![0.0; dq],
            q_star: vec![0.0; dq],
            joints: vec![0.0; dout],
            joints_cov: vec![0.0; dout * dout],
            cov_tri: vec![0.0; tri(dout)],
            q0: vec![0.0; dq],
            order: [0; MAX_ATTEMPTS],
            order_d2: [f64::INFINITY; MAX_ATTEMPTS],
            best_joints: vec![0.0; dout],
            best_cov: vec![0.0; dout * dout],
            best_q_star: vec![0.0; dq],
            check: planner.geometry.as_ref().map(CheckWorkspace::new),
        }
    }

    /// Signed distances (m) from each fingertip to the object for the last checked plan
    /// (positive outside), in the order of the geometry's fingertips; empty without a check.
    #[inline]
    pub fn fingertip_distances(&self) -> &[f64] {
        self.check.as_ref().map_or(&[], |c| c.fingertip_distances())
    }

    /// Geometry scratch of the last check (link poses in the object frame), when the planner
    /// checks.
    #[inline]
    pub fn check_workspace(&self) -> Option<&CheckWorkspace> {
        self.check.as_ref()
    }

    /// Predicted finger joints of the last successful plan, physical units (GMR mean, eq. 14).
    #[inline]
    pub fn joints(&self) -> &[f64] {
        &self.joints
    }

    /// Predicted joint covariance of the last successful plan, row-major `dout × dout`, physical
    /// units (eq. 15: `Σ_k β_k² Σ̂_θθ,k`).
    #[inline]
    pub fn joints_cov(&self) -> &[f64] {
        &self.joints_cov
    }

    /// The (possibly projected) query of the last successful plan, physical units, in the model's
    /// query dimensions.
    #[inline]
    pub fn query_star(&self) -> &[f64] {
        &self.q_star
    }
}
