//! The plan-time geometry check and its bounded fallback: the planned placement is checked
//! against the model's hand and object hulls ([`crate::collision`]); while it collides, the
//! next-nearest components are tried, each optionally backed off along the approach axis.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use parry3d_f64::math::{Pose, Rotation, Vector};

use super::kernel::LANES;
use super::{Planner, QueryPlan, Workspace};
use crate::collision::{CheckWorkspace, FlushSubnormals, HandObjectGeometry, MAX_CALLS_PER_PAIR};
use crate::encoding::{pose_from_slice, OrientationEncoding, MAX_POSITION};
use crate::error::QueryError;

/// What the geometry check found for a planned grasp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckOutcome {
    /// The returned placement penetrates the object by at most `max_penetration`.
    pub collision_free: bool,
    /// Smallest signed distance (m) between the hand's link hulls and the object at the returned
    /// placement, capped above at `clearance_horizon`. Exact while the placement is within the
    /// tolerance; for a colliding placement, minus a lower bound on the penetration depth (the
    /// check stops at the first pair known to be deeper than the tolerance, see
    /// [`HandObjectGeometry::clearance_at_links`]).
    pub clearance: f64,
    /// Which try produced the grasp, from 1 (the paper's plan): the first collision-free try, or
    /// the least-penetrating one (by that bound) when none is free.
    pub attempt: usize,
    /// Placements checked in all (tries times back-off steps taken), at most
    /// `max_attempts · (backoff_steps + 1)`.
    pub checks: usize,
    /// Component the returned grasp was projected onto (the nearest for try 1).
    pub component: usize,
    /// Distance (m) the palm was backed off along its approach axis.
    pub backoff: f64,
    /// Narrow-phase calls (GJK and EPA runs) the plan made, fingertip distances included.
    pub narrow_phase: usize,
    /// The plan stopped because [`PlannerConfig::max_narrow_phase`](super::PlannerConfig) was
    /// spent: the returned placement is the least-penetrating fully checked try (or, when none
    /// finished, the first, with the smallest distance found so far) and is not collision-free.
    pub budget_exhausted: bool,
}

/// The most work one plan can do, fixed by the model and the configuration
/// ([`Planner::work_bound`]). The query path has no other loop whose trip count depends on the
/// data, so these counts bound its time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WorkBound {
    /// Passes over the `K` components (Mahalanobis distances): the membership, the projection,
    /// and one per fallback try.
    pub component_passes: usize,
    /// Exponentials: one per component (padded to a block of 8) and pass, and one more per
    /// component and regression whose weights all underflow (the log-sum-exp rescue).
    pub exponentials: usize,
    /// Regressions (GMR over the `K` components): one per try.
    pub regressions: usize,
    /// Tries: `max_attempts`, at most `K`; 1 without the check.
    pub tries: usize,
    /// Placements checked: tries times `backoff_steps + 1`.
    pub placements: usize,
    /// Box tests of the broad phase in all: per placement, each link hull against the object's
    /// box and then against each object hull's.
    pub box_tests: usize,
    /// Narrow-phase calls (GJK and EPA runs): `max_narrow_phase − 1` plus one pair's most
    /// ([`MAX_CALLS_PER_PAIR`]), plus two per fingertip and object hull for the fingertip distances.
    pub narrow_phase: usize,
    /// Iteration cap of each narrow-phase call (parry's GJK and EPA).
    pub iterations_per_call: usize,
}

/// Iteration cap of parry 0.31's GJK (`gjk::closest_points`) and EPA (`EPA::closest_points`).
pub const NARROW_PHASE_ITERATIONS: usize = 100;

/// nalgebra isometry to parry pose.
#[inline]
fn to_parry(p: &Isometry3<f64>) -> Pose {
    let (t, q) = (p.translation.vector, p.rotation.quaternion());
    Pose::from_parts(
        Vector::new(t.x, t.y, t.z),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// parry pose to nalgebra isometry.
#[inline]
fn from_parry(p: &Pose) -> Isometry3<f64> {
    let (t, q) = (p.translation, p.rotation);
    Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::new_unchecked(Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

impl Planner {
    /// Flags the components whose mean placement (mean pose, mean joints) collides.
    pub(super) fn with_fallback_penalties(mut self) -> Self {
        let (Some(geometry), Some(encoding)) = (self.geometry.as_ref(), self.model.orientation_encoding())
        else {
            return self;
        };
        let mut cws = CheckWorkspace::new(geometry);
        let (qd, od) = (self.model.query_dims(), self.model.output_dims());
        let norm = self.model.normalization();
        let mut joints = vec![0.0; od.len()];
        for c in 0..self.k {
            let mu = self.model.mean(c);
            let x = |i: usize| mu[i] * norm.scale[i] + norm.mean[i];
            let q: Vec<f64> = qd.iter().map(|&i| x(i)).collect();
            for (j, &i) in joints.iter_mut().zip(od) {
                *j = x(i);
            }
            let Ok(rotation) = encoding.decode_lenient(&q[3..]) else {
                continue;
            };
            let pose = Isometry3::from_parts(Translation3::new(q[0], q[1], q[2]), rotation);
            let tol = self.config.max_penetration;
            let clearance = geometry.clearance(&to_parry(&pose), &joints, tol, tol, &mut cws);
            if clearance < -tol {
                // Far larger than any squared distance that can still yield a weight.
                self.fallback_penalty[c] = 1e12;
            }
        }
        self
    }

    /// The bounded fallback (issue 7): check the paper's plan; while the placement collides, try
    /// the next-nearest components (projected onto, then regressed), each optionally backed off
    /// along the approach axis. At most `max_attempts · (backoff_steps + 1)` checks; returns the
    /// first collision-free placement, else the least-penetrating one, with its joints in `ws`.
    pub(super) fn check_and_fall_back(
        &self,
        geometry: &HandObjectGeometry,
        encoding: OrientationEncoding,
        first: Isometry3<f64>,
        plan: &QueryPlan,
        ws: &mut Workspace,
    ) -> Result<(Isometry3<f64>, CheckOutcome), QueryError> {
        let cfg = &self.config;
        let _flush = FlushSubnormals::new();
        let mut best = CheckOutcome {
            collision_free: false,
            clearance: f64::NEG_INFINITY,
            attempt: 1,
            checks: 0,
            component: plan.nearest_component,
            backoff: 0.0,
            narrow_phase: 0,
            budget_exhausted: false,
        };
        let mut best_pose = Pose::IDENTITY;
        let mut checks = 0;
        match ws.check.as_mut() {
            Some(cws) => cws.set_budget(cfg.max_narrow_phase),
            None => {
                return Err(QueryError::WorkspaceMismatch {
                    ws_k: ws.k,
                    ws_q: ws.dq,
                    ws_o: ws.dout,
                })
            }
        }
        'tries: for attempt in 0..self.n_order.max(1) {
            let (start, component) = if attempt == 0 {
                (first, plan.nearest_component)
            } else {
                let (c, d2) = (ws.order[attempt], ws.order_d2[attempt]);
                self.plan_component(c, d2, ws);
                (self.decode_query_star(encoding, ws)?, c)
            };
            let mut pose = to_parry(&start);
            let mut backoff = 0.0;
            for step in 0..=cfg.backoff_steps {
                let Some(cws) = ws.check.as_mut() else {
                    return Err(QueryError::WorkspaceMismatch {
                        ws_k: ws.k,
                        ws_q: ws.dq,
                        ws_o: ws.dout,
                    });
                };
                checks += 1;
                let clearance =
                    geometry.clearance(&pose, &ws.joints, cfg.clearance_horizon, cfg.max_penetration, cws);
                let unfinished = cws.budget_exhausted();
                if clearance >= -cfg.max_penetration && !unfinished {
                    geometry.fingertip_distances_at_links(cws);
                    let outcome = CheckOutcome {
                        collision_free: true,
                        clearance,
                        attempt: attempt + 1,
                        checks,
                        component,
                        backoff,
                        narrow_phase: cws.narrow_phase_calls(),
                        budget_exhausted: false,
                    };
                    return Ok((from_parry(&pose), outcome));
                }
                // An unfinished scan's clearance is only an upper bound: it replaces nothing
                // fully checked, and stands only when no try finished.
                let first = best.clearance == f64::NEG_INFINITY;
                if (clearance > best.clearance && !unfinished) || (unfinished && first) {
                    best = CheckOutcome {
                        collision_free: false,
                        clearance,
                        attempt: attempt + 1,
                        checks,
                        component,
                        backoff,
                        narrow_phase: 0,
                        budget_exhausted: false,
                    };
                    best_pose = pose;
                    ws.best_joints.copy_from_slice(&ws.joints);
                    ws.best_cov.copy_from_slice(&ws.joints_cov);
                    ws.best_q_star.copy_from_slice(&ws.q_star);
                }
                if unfinished {
                    best.budget_exhausted = true;
                    break 'tries;
                }
                if step < cfg.backoff_steps {
                    let back = -clearance + cfg.backoff_margin;
                    pose *= Pose::from_translation(Vector::new(0.0, 0.0, -back));
                    backoff += back;
                }
            }
        }
        // Nothing was free: restore the least-penetrating try.
        ws.joints.copy_from_slice(&ws.best_joints);
        ws.joints_cov.copy_from_slice(&ws.best_cov);
        ws.q_star.copy_from_slice(&ws.best_q_star);
        if let Some(cws) = ws.check.as_mut() {
            geometry.link_poses(&best_pose, &ws.joints, cws);
            geometry.fingertip_distances_at_links(cws);
            best.narrow_phase = cws.narrow_phase_calls();
        }
        best.checks = checks;
        Ok((from_parry(&best_pose), best))
    }

    /// The most work one plan can do with this model and configuration (see [`WorkBound`]).
    pub fn work_bound(&self) -> WorkBound {
        let kp = self.k.div_ceil(LANES) * LANES;
        let Some(g) = self.geometry.as_ref() else {
            return WorkBound {
                component_passes: 2,
                exponentials: 3 * kp,
                regressions: 1,
                tries: 1,
                placements: 0,
                box_tests: 0,
                narrow_phase: 0,
                iterations_per_call: NARROW_PHASE_ITERATIONS,
            };
        };
        let tries = self.n_order.max(1);
        let placements = tries * (self.config.backoff_steps + 1);
        let (links, objects) = (g.n_link_hulls(), g.n_object_hulls());
        let passes = 2 + (tries - 1);
        WorkBound {
            component_passes: passes,
            exponentials: (passes + tries) * kp,
            regressions: tries,
            tries,
            placements,
            box_tests: placements * links * (1 + objects),
            narrow_phase: self.config.max_narrow_phase - 1
                + MAX_CALLS_PER_PAIR
                + 2 * g.fingertip_names().len() * objects,
            iterations_per_call: NARROW_PHASE_ITERATIONS,
        }
    }

    /// The compiled geometry, when this planner checks grasps.
    #[inline]
    pub fn geometry(&self) -> Option<&HandObjectGeometry> {
        self.geometry.as_ref()
    }

    /// Checks a given placement: the palm at `palm_pose` `(x, y, z, qx, qy, qz, qw)` in the
    /// object frame with the model outputs `outputs`. Returns the clearance (see
    /// [`CheckOutcome::clearance`]); link poses and fingertip distances are in `ws`.
    ///
    /// Errors: [`QueryError::NoGeometry`] when the planner does not check, [`QueryError`] for a
    /// malformed pose or outputs of the wrong length, not finite or beyond [`MAX_POSITION`] in
    /// magnitude; [`QueryError::NonFiniteResult`] instead of a non-finite clearance.
    pub fn check_placement(
        &self,
        palm_pose: &[f64],
        outputs: &[f64],
        ws: &mut Workspace,
    ) -> Result<f64, QueryError> {
        let geometry = self.geometry.as_ref().ok_or(QueryError::NoGeometry)?;
        self.check_workspace(ws)?;
        let palm = pose_from_slice("palm_pose", palm_pose)?;
        if outputs.len() != self.dout {
            return Err(QueryError::Length {
                field: "outputs",
                expected: self.dout,
                found: outputs.len(),
            });
        }
        if !outputs.iter().all(|x| x.is_finite()) {
            return Err(QueryError::NonFinite { field: "outputs" });
        }
        if let Some(&value) = outputs.iter().find(|x| x.abs() > MAX_POSITION) {
            return Err(QueryError::OutOfRange {
                field: "outputs",
                value,
                bound: MAX_POSITION,
            });
        }
        let cws = ws.check.as_mut().ok_or(QueryError::NoGeometry)?;
        // One placement, checked in full: no budget.
        cws.set_budget(usize::MAX);
        let _flush = FlushSubnormals::new();
        let clearance = geometry.clearance(
            &to_parry(&palm),
            outputs,
            self.config.clearance_horizon,
            self.config.max_penetration,
            cws,
        );
        geometry.fingertip_distances_at_links(cws);
        if !clearance.is_finite() {
            return Err(QueryError::NonFiniteResult { field: "clearance" });
        }
        Ok(clearance)
    }
}
