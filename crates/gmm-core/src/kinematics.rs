//! The hand's kinematic chain: forward kinematics of the geometry section's joints
//! ([`crate::geometry::HandSpec`]), from a palm pose and the model's outputs to link poses.

use parry3d_f64::math::{Pose, Rotation, Vector};

use crate::geometry::{HandSpec, JointKind, JointValue};

/// A pose `(x, y, z, qx, qy, qz, qw)` of the geometry section as a parry pose.
#[inline]
fn pose_from_array(p: &[f64; 7]) -> Pose {
    Pose::from_parts(
        Vector::new(p[0], p[1], p[2]),
        Rotation::from_xyzw(p[3], p[4], p[5], p[6]).normalize(),
    )
}

/// A joint of the chain, its origin and axis as parry types.
#[derive(Debug, Clone)]
struct Joint {
    kind: JointKind,
    parent: usize,
    child: usize,
    origin: Pose,
    axis: Vector,
    lower: f64,
    upper: f64,
    value: JointValue,
}

/// The chain of a validated [`HandSpec`], compiled for forward kinematics.
#[derive(Debug, Clone)]
pub(crate) struct KinematicChain {
    root_in_palm: Pose,
    n_links: usize,
    joints: Vec<Joint>,
}

impl KinematicChain {
    /// Compiles the chain of a validated spec.
    pub(crate) fn new(h: &HandSpec) -> Self {
        let joints = h
            .joints
            .iter()
            .map(|j| Joint {
                kind: j.kind,
                parent: j.parent,
                child: j.child,
                origin: pose_from_array(&j.origin),
                axis: Vector::new(j.axis[0], j.axis[1], j.axis[2]),
                lower: j.lower,
                upper: j.upper,
                value: j.value,
            })
            .collect();
        Self {
            root_in_palm: pose_from_array(&h.root_in_palm),
            n_links: h.links.len(),
            joints,
        }
    }

    /// Number of links (the root included).
    #[inline]
    pub(crate) fn n_links(&self) -> usize {
        self.n_links
    }

    /// Number of joints (one per link after the root).
    #[inline]
    pub(crate) fn n_joints(&self) -> usize {
        self.joints.len()
    }

    /// Joint values for placing the hand: outputs (clamped to the limits), constants, then
    /// followers from their clamped leaders, each clamped to its own limits.
    #[inline]
    fn joint_values(&self, outputs: &[f64], values: &mut [f64]) {
        for (v, j) in values.iter_mut().zip(&self.joints) {
            *v = match j.value {
                JointValue::Output(o) => outputs.get(o).copied().unwrap_or(0.0),
                JointValue::Constant(c) => c,
                JointValue::Follow { .. } => 0.0,
            };
            if j.kind != JointKind::Fixed {
                *v = v.clamp(j.lower, j.upper);
            }
        }
        for i in 0..values.len() {
            let j = &self.joints[i];
            if let JointValue::Follow { joint, ratio, offset } = j.value {
                let v = ratio * values[joint] + offset;
                values[i] = if j.kind == JointKind::Fixed {
                    v
                } else {
                    v.clamp(j.lower, j.upper)
                };
            }
        }
    }

    /// Forward kinematics: link poses in the object frame for the palm at `palm` (object frame)
    /// and the model outputs `outputs`, into `links` (`n_links`), with the joint values in
    /// `values` (`n_joints`). The caller sizes both ([`crate::CheckWorkspace`] does).
    #[inline]
    pub(crate) fn link_poses(&self, palm: &Pose, outputs: &[f64], values: &mut [f64], links: &mut [Pose]) {
        self.joint_values(outputs, values);
        links[0] = *palm * self.root_in_palm;
        for (j, &v) in self.joints.iter().zip(values.iter()) {
            let motion = match j.kind {
                JointKind::Revolute => Pose::from_rotation(Rotation::from_axis_angle(j.axis, v)),
                JointKind::Prismatic => Pose::from_translation(j.axis * v),
                JointKind::Fixed => Pose::IDENTITY,
            };
            links[j.child] = links[j.parent] * j.origin * motion;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::fixtures::toy_spec;

    #[test]
    fn joint_turns_the_fingertip() {
        let mut s = toy_spec();
        s.validate(1, None).unwrap();
        let chain = KinematicChain::new(&s.hand);
        let mut values = vec![0.0; chain.n_joints()];
        let mut links = vec![Pose::IDENTITY; chain.n_links()];
        chain.link_poses(
            &Pose::IDENTITY,
            &[std::f64::consts::FRAC_PI_2],
            &mut values,
            &mut links,
        );
        // Clamped to the upper limit of 1 rad.
        let t = links[1].transform_point(Vector::new(0.05, 0.0, 0.0));
        assert!((t.x - 0.05 * 1f64.cos()).abs() < 1e-12 && (t.y - 0.05 * 1f64.sin()).abs() < 1e-12);
        assert!((t.z + 0.01).abs() < 1e-12);
    }
}
