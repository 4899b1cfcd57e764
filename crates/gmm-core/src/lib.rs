//! # gmm-core
//!
//! The real-time half of *graspgmm*: given a Gaussian mixture model of stable grasps (hand
//! position, orientation and finger joints in the object frame), plan a grasp from the current hand
//! and object poses in a bounded, allocation-free handful of microseconds. It implements section
//! III.C of Huang, El-Khoury, Li and Billard, "Learning a Real Time Grasping Strategy" (ICRA):
//!
//! 1. **membership** of the query in the model, `f(q) = Σ_k exp(−½ d_k²)` (eq. 6–7);
//! 2. closed-form **projection** onto the `σ`-boundary of the nearest component in Mahalanobis
//!    distance when no component is within `σ` (eq. 8–10);
//! 3. **Gaussian Mixture Regression** of the finger joints (eq. 12–16);
//! 4. beyond the paper, when the model file carries the hand and object geometry
//!    (`docs/geometry-format.md`): a **geometry check** of the planned placement (the core's own
//!    forward kinematics, parry's GJK/EPA between link hulls and object hulls) and a **bounded
//!    fallback** to the next-nearest components when it collides ([`PlannerConfig`],
//!    [`CheckOutcome`]); still allocation-free, at most
//!    `max_attempts · (backoff_steps + 1)` checks and `max_narrow_phase` GJK/EPA runs (plus one
//!    pair's and the fingertips') per query: [`Planner::work_bound`] states the most work a plan
//!    can do, and a plan that spends its budget says so instead of claiming a free grasp.
//!
//! ```
//! use gmm_core::{synthetic, OrientationEncoding, Planner, Workspace};
//!
//! // A model would normally come from `GmmModel::load("model.json")`.
//! let model = synthetic::random_pose_model(55, OrientationEncoding::AxisAngle, 1, 7);
//! let planner = Planner::new(model)?;
//! let mut ws = Workspace::new(&planner); // once, outside the control loop
//!
//! let hand = [0.10, 0.0, 0.25, 0.0, 0.0, 0.0, 1.0]; // x y z qx qy qz qw, world frame
//! let object = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
//! let grasp = planner.plan(&hand, &object, &mut ws)?; // allocation-free
//! println!("{:?} joints {:?}", grasp.hand_pose, ws.joints());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! The crate knows nothing of Python; the `pygrasp` crate binds it.

#![warn(missing_docs)]

#[cfg(target_arch = "x86_64")]
mod avx2;
pub mod batch;
pub mod catalog;
pub mod collision;
pub mod control_loop;
pub mod encoding;
pub mod error;
mod fastmath;
pub mod geometry;
mod hull;
mod kinematics;
mod linalg;
pub mod model;
pub mod nearest;
pub mod planner;
pub mod synthetic;

pub use batch::{plan_batch, time_plans, GraspBatch};
pub use catalog::{CatalogPlanner, CatalogWorkspace};
pub use collision::{CheckWorkspace, HandObjectGeometry, MAX_CALLS_PER_PAIR};
pub use encoding::{
    pose_from_slice, pose_to_array, OrientationEncoding, MAX_POSITION, QUATERNION_NORM_TOLERANCE,
};
pub use error::{BatchError, CatalogError, ConfigError, ModelError, PlannerError, QueryError};
pub use geometry::GeometrySpec;
pub use model::{
    GmmModel, Metadata, Normalization, MAX_MEAN, MAX_MODEL_BYTES, MAX_SCALE, MIN_SCALE, SCHEMA_VERSION,
};
pub use nearest::{NearestGrasp, NearestGrasps};
pub use planner::{
    CheckOutcome, Grasp, Planner, PlannerConfig, QueryPlan, WorkBound, Workspace, DEFAULT_NARROW_PHASE,
    MAX_ATTEMPTS, MAX_BACKOFF_STEPS, MAX_DISTANCE_SETTING, MAX_NARROW_PHASE, MAX_QUERY,
    NARROW_PHASE_ITERATIONS,
};
