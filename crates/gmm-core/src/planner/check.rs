//! The plan-time geometry check and its bounded fallback: the planned placement is checked
//! against the model's hand and object hulls ([`crate::collision`]); while it collides, the
//! next-nearest components are tried, each optionally backed off along the approach axis.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use parry3d_f64::math::{Pose, Rotation, Vector};

use super::{Planner, QueryPlan, Workspace};
use crate::collision::{CheckWorkspace, HandObjectGeometry};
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
}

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
        let mut best = CheckOutcome {
            collision_free: false,
            clearance: f64::NEG_INFINITY,
            attempt: 1,
            checks: 0,
            component: plan.nearest_component,
            backoff: 0.0,
        };
        let mut best_pose = Pose::IDENTITY;
        let mut checks = 0;
        for attempt in 0..self.n_order.max(1) {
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
                if clearance >= -cfg.max_penetration {
                    geometry.fingertip_distances_at_links(cws);
                    let outcome = CheckOutcome {
                        collision_free: true,
                        clearance,
                        attempt: attempt + 1,
                        checks,
                        component,
                        backoff,
                    };
                    return Ok((from_parry(&pose), outcome));
                }
                if clearance > best.clearance {
                    best = CheckOutcome {
                        collision_free: false,
                        clearance,
                        attempt: attempt + 1,
                        checks,
                        component,
                        backoff,
                    };
                    best_pose = pose;
                    ws.best_joints.copy_from_slice(&ws.joints);
                    ws.best_cov.copy_from_slice(&ws.joints_cov);
                    ws.best_q_star.copy_from_slice(&ws.q_star);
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
        }
        best.checks = checks;
        Ok((from_parry(&best_pose), best))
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
