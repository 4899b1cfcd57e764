//! Poses, frames and orientation encodings.
//!
//! A pose is a 7-vector: position in metres, then a unit quaternion `(x, y, z, w)`, as PyBullet
//! and ROS write them. The GMM never sees a quaternion directly: the orientation is *encoded* into
//! a short real vector, and decoded back after projection and regression. Decoding always yields
//! a proper rotation, whatever vector the planner produced.

use nalgebra::{Isometry3, Matrix3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::QueryError;

/// How far from 1 a caller's quaternion norm may be before it is rejected. Within the tolerance the
/// quaternion is renormalized; float32 round trips through ROS messages stay well inside it.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// Largest position coordinate (metres) a pose may have, and the largest hand-object offset
/// coordinate the planner accepts. Far beyond any workspace, yet small enough that no product or
/// sum on the query path can overflow.
pub const MAX_POSITION: f64 = 1e6;

/// Two rot6 columns count as parallel (no rotation) when the second, scaled to unit length, is
/// within this distance of the first's line.
pub const ROT6_PARALLEL_TOLERANCE: f64 = 1e-9;

/// Orientation encodings a model can be trained in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OrientationEncoding {
    /// Roll, pitch, yaw in radians with `R = Rz(yaw) Ry(pitch) Rx(roll)`, the convention of
    /// PyBullet's `getEulerFromQuaternion` and URDF `rpy`. 3 numbers; the paper's iCub encoding.
    /// Wraps at ±π.
    Euler,
    /// Unit rotation axis then angle in `[0, π]`: `(ax, ay, az, angle)`. 4 numbers; the paper's
    /// Barrett encoding. Discontinuous at angle π (axis flips) and undefined at identity (the axis
    /// is then `+z`).
    AxisAngle,
    /// The first two columns of the rotation matrix, `(r00, r10, r20, r01, r11, r21)`. 6 numbers,
    /// continuous over all of SO(3) (Zhou et al., "On the Continuity of Rotation Representations in
    /// Neural Networks", CVPR 2019); decoded by Gram–Schmidt.
    Rot6,
}

impl OrientationEncoding {
    /// All encodings, for iteration in tests and CLIs.
    pub const ALL: [OrientationEncoding; 3] = [Self::Euler, Self::AxisAngle, Self::Rot6];

    /// Length of the encoded vector.
    #[inline]
    pub const fn dim(self) -> usize {
        match self {
            Self::Euler => 3,
            Self::AxisAngle => 4,
            Self::Rot6 => 6,
        }
    }

    /// The name used in model files and the Python API.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Euler => "euler",
            Self::AxisAngle => "axis_angle",
            Self::Rot6 => "rot6",
        }
    }

    /// Parses a name as written by [`name`](Self::name).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|e| e.name() == name)
    }

    /// Writes the encoding of `rotation` into `out[..self.dim()]`.
    ///
    /// Returns [`QueryError::Length`] when `out` is shorter than [`dim`](Self::dim).
    #[inline]
    pub fn encode(self, rotation: &UnitQuaternion<f64>, out: &mut [f64]) -> Result<(), QueryError> {
        let n = self.dim();
        if out.len() < n {
            return Err(QueryError::Length {
                field: "encoded orientation",
                expected: n,
                found: out.len(),
            });
        }
        match self {
            Self::Euler => {
                let (r, p, y) = rotation.euler_angles();
                out[..3].copy_from_slice(&[r, p, y]);
            }
            Self::AxisAngle => {
                let (axis, angle) = rotation
                    .axis_angle()
                    .map(|(a, t)| (a.into_inner(), t))
                    .unwrap_or((Vector3::z(), 0.0));
                out[..4].copy_from_slice(&[axis.x, axis.y, axis.z, angle]);
            }
            Self::Rot6 => {
                let m = rotation.to_rotation_matrix();
                let m = m.matrix();
                out[..6].copy_from_slice(&[m[(0, 0)], m[(1, 0)], m[(2, 0)], m[(0, 1)], m[(1, 1)], m[(2, 1)]]);
            }
        }
        Ok(())
    }

    /// Decodes `v[..self.dim()]` into a rotation. Any finite Euler vector decodes; an axis-angle
    /// axis shorter than 1e-12 decodes to identity (a zero rotation); rot6 columns must span a
    /// plane.
    ///
    /// Errors: [`QueryError::Length`] when `v` is too short, [`QueryError::NonFinite`] on NaN or
    /// infinity, [`QueryError::DegenerateOrientation`] when a rot6 column is zero or the two are
    /// parallel (within [`ROT6_PARALLEL_TOLERANCE`]).
    #[inline]
    pub fn decode(self, v: &[f64]) -> Result<UnitQuaternion<f64>, QueryError> {
        let q = match self {
            Self::Rot6 => {
                self.check_encoded(v)?;
                rot6_checked(v)?
            }
            _ => self.decode_lenient(v)?,
        };
        if !q.coords.iter().all(|x| x.is_finite()) {
            return Err(QueryError::NonFinite {
                field: "decoded orientation",
            });
        }
        Ok(q)
    }

    fn check_encoded(self, v: &[f64]) -> Result<(), QueryError> {
        let n = self.dim();
        if v.len() < n {
            return Err(QueryError::Length {
                field: "encoded orientation",
                expected: n,
                found: v.len(),
            });
        }
        if !v[..n].iter().all(|x| x.is_finite()) {
            return Err(QueryError::NonFinite {
                field: "encoded orientation",
            });
        }
        Ok(())
    }

    /// The planner's decoding of its own projected queries: like [`decode`](Self::decode), but
    /// degenerate rot6 columns are completed to some rotation rather than refused (a projected
    /// query lies between the caller's query and a component mean, and always gets a pose).
    #[inline]
    pub(crate) fn decode_lenient(self, v: &[f64]) -> Result<UnitQuaternion<f64>, QueryError> {
        self.check_encoded(v)?;
        Ok(match self {
            Self::Euler => UnitQuaternion::from_euler_angles(v[0], v[1], v[2]),
            Self::AxisAngle => {
                let mut axis = Vector3::new(v[0], v[1], v[2]);
                let mut norm = axis.norm();
                if !norm.is_finite() {
                    // |axis|² overflowed: the direction is all that matters, so shrink it first.
                    axis /= axis.amax();
                    norm = axis.norm();
                }
                if norm < 1e-12 {
                    UnitQuaternion::identity()
                } else {
                    // (sin(θ/2)·a, cos(θ/2)) with a = axis/|axis|; any θ is a valid rotation.
                    let (s, c) = (0.5 * v[3]).sin_cos();
                    let a = axis / norm;
                    UnitQuaternion::new_unchecked(Quaternion::new(c, s * a.x, s * a.y, s * a.z))
                }
            }
            Self::Rot6 => rot6_to_quaternion(v),
        })
    }
}

/// Gram–Schmidt on the two encoded columns: b1 = a1/|a1|, b2 = (a2 − (b1·a2) b1)/|…|, b3 = b1 × b2.
#[inline]
fn rot6_to_quaternion(v: &[f64]) -> UnitQuaternion<f64> {
    let a1 = Vector3::new(v[0], v[1], v[2]);
    let a2 = Vector3::new(v[3], v[4], v[5]);
    let b1 = a1.try_normalize(1e-12).unwrap_or_else(|| {
        a2.try_normalize(1e-12)
            .map(any_orthogonal)
            .unwrap_or(Vector3::x())
    });
    let b2 = (a2 - b1 * b1.dot(&a2))
        .try_normalize(1e-12)
        .unwrap_or_else(|| any_orthogonal(b1));
    let b3 = b1.cross(&b2);
    let m = Matrix3::from_columns(&[b1, b2, b3]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// Gram–Schmidt on columns that must span a plane. Scale-free: each column is first divided by
/// its largest entry, so huge and subnormal columns decode like unit ones; when the columns are
/// of ordinary size the result is bit for bit that of [`rot6_to_quaternion`].
fn rot6_checked(v: &[f64]) -> Result<UnitQuaternion<f64>, QueryError> {
    let degenerate = |reason| QueryError::DegenerateOrientation {
        field: "encoded orientation",
        reason,
    };
    let a1 = Vector3::new(v[0], v[1], v[2]);
    let a2 = Vector3::new(v[3], v[4], v[5]);
    let (s1, s2) = (a1.amax(), a2.amax());
    if s1 == 0.0 || s2 == 0.0 {
        return Err(degenerate("a rot6 column is zero"));
    }
    let (u1, u2) = (a1 / s1, a2 / s2);
    let b1 = u1.normalize();
    let u2 = u2 / u2.norm();
    if (u2 - b1 * b1.dot(&u2)).norm() <= ROT6_PARALLEL_TOLERANCE {
        return Err(degenerate("the two rot6 columns are parallel"));
    }
    // The unscaled path is taken when its own thresholds are met (then it is the old result).
    let n1 = a1.norm();
    let plain = n1.is_finite() && n1 > 1e-12 && {
        let r = a2 - (a1 / n1) * (a1 / n1).dot(&a2);
        r.norm().is_finite() && r.norm() > 1e-12
    };
    if plain {
        let q = rot6_to_quaternion(v);
        if (q.coords.norm() - 1.0).abs() <= 1e-12 {
            return Ok(q);
        }
    }
    // Nearly parallel columns: one Gram–Schmidt pass leaves b2 measurably off orthogonal, the
    // cross products do not (b3 ∝ b1 × a2, b2 = b3 × b1).
    let b3 = b1.cross(&u2).normalize();
    let b2 = b3.cross(&b1);
    let m = Matrix3::from_columns(&[b1, b2, b3]);
    Ok(UnitQuaternion::from_rotation_matrix(
        &Rotation3::from_matrix_unchecked(m),
    ))
}

/// A unit vector orthogonal to the unit vector `u`.
#[inline]
fn any_orthogonal(u: Vector3<f64>) -> Vector3<f64> {
    let helper = if u.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    u.cross(&helper).normalize()
}

/// Checks and converts a 7-vector `(x, y, z, qx, qy, qz, qw)` into an isometry.
///
/// Errors: [`QueryError::Length`], [`QueryError::NonFinite`],
/// [`QueryError::OutOfRange`] when a position coordinate exceeds [`MAX_POSITION`] in magnitude, or
/// [`QueryError::NonUnitQuaternion`] when `| |q| − 1 | > QUATERNION_NORM_TOLERANCE`.
#[inline]
pub fn pose_from_slice(field: &'static str, pose: &[f64]) -> Result<Isometry3<f64>, QueryError> {
    if pose.len() != 7 {
        return Err(QueryError::Length {
            field,
            expected: 7,
            found: pose.len(),
        });
    }
    if !pose.iter().all(|x| x.is_finite()) {
        return Err(QueryError::NonFinite { field });
    }
    if let Some(&value) = pose[..3].iter().find(|x| x.abs() > MAX_POSITION) {
        return Err(QueryError::OutOfRange {
            field,
            value,
            bound: MAX_POSITION,
        });
    }
    let q = Quaternion::new(pose[6], pose[3], pose[4], pose[5]);
    let norm = q.norm();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(QueryError::NonUnitQuaternion { field, norm });
    }
    Ok(Isometry3::from_parts(
        Translation3::new(pose[0], pose[1], pose[2]),
        UnitQuaternion::new_unchecked(q / norm),
    ))
}

/// Writes an isometry as a 7-vector `(x, y, z, qx, qy, qz, qw)`, with `qw >= 0` so that equal
/// rotations always print equal.
#[inline]
pub fn pose_to_array(pose: &Isometry3<f64>) -> [f64; 7] {
    let t = pose.translation.vector;
    let mut q = *pose.rotation.quaternion();
    if q.w < 0.0 {
        q = -q;
    }
    [t.x, t.y, t.z, q.i, q.j, q.k, q.w]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn quat_strategy() -> impl Strategy<Value = UnitQuaternion<f64>> {
        (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
            .prop_filter("non-degenerate", |(x, y, z, w)| {
                x * x + y * y + z * z + w * w > 1e-3
            })
            .prop_map(|(x, y, z, w)| UnitQuaternion::new_normalize(Quaternion::new(w, x, y, z)))
    }

    proptest! {
        #[test]
        fn every_encoding_round_trips(q in quat_strategy()) {
            for enc in OrientationEncoding::ALL {
                let mut buf = [0.0; 6];
                enc.encode(&q, &mut buf).unwrap();
                let back = enc.decode(&buf).unwrap();
                prop_assert!(back.angle_to(&q) < 1e-9, "{:?}: {}", enc, back.angle_to(&q));
            }
        }

        #[test]
        fn any_finite_vector_decodes_to_a_rotation(v in proptest::array::uniform6(-5.0..5.0f64)) {
            for enc in OrientationEncoding::ALL {
                let r = enc.decode(&v).unwrap();
                prop_assert!((r.quaternion().norm() - 1.0).abs() < 1e-12);
                let m = r.to_rotation_matrix();
                prop_assert!((m.matrix().determinant() - 1.0).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn euler_matches_rpy_convention() {
        // R = Rz(yaw) Ry(pitch) Rx(roll), the URDF / PyBullet convention.
        let (r, p, y) = (0.3, -0.7, 2.1);
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), y)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), p)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), r);
        let mut out = [0.0; 3];
        OrientationEncoding::Euler.encode(&q, &mut out).unwrap();
        assert!((out[0] - r).abs() < 1e-12 && (out[1] - p).abs() < 1e-12 && (out[2] - y).abs() < 1e-12);
    }

    #[test]
    fn degenerate_rot6_is_refused_but_the_planner_completes_it() {
        for v in [
            [0.0; 6],
            [1.0, 0.0, 0.0, 2.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        ] {
            let e = OrientationEncoding::Rot6.decode(&v).unwrap_err();
            assert!(matches!(e, QueryError::DegenerateOrientation { .. }), "{e}");
        }
        // The planner's own projected queries still decode (unchanged behaviour).
        let r = OrientationEncoding::Rot6.decode_lenient(&[0.0; 6]).unwrap();
        assert!((r.quaternion().norm() - 1.0).abs() < 1e-12);
        let r = OrientationEncoding::Rot6
            .decode_lenient(&[1.0, 0.0, 0.0, 2.0, 0.0, 0.0])
            .unwrap();
        assert!((r * Vector3::x() - Vector3::x()).norm() < 1e-12);
    }

    #[test]
    fn strict_rot6_matches_the_planner_decoding_bit_for_bit_on_ordinary_columns() {
        let v = [0.3, -0.2, 0.9, 0.1, 0.95, 0.2];
        let (a, b) = (
            OrientationEncoding::Rot6.decode(&v).unwrap(),
            OrientationEncoding::Rot6.decode_lenient(&v).unwrap(),
        );
        assert_eq!(a.coords, b.coords);
        // Scaling a column changes nothing, even to the edges of the f64 range.
        let huge = [3e307, -2e307, 9e307, 1e-310, 9.5e-310, 2e-310];
        let c = OrientationEncoding::Rot6.decode(&huge).unwrap();
        assert!(c.angle_to(&a) < 1e-9, "{}", c.angle_to(&a));
    }

    #[test]
    fn positions_beyond_the_bound_are_out_of_range() {
        let mut p = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        p[1] = MAX_POSITION;
        assert!(pose_from_slice("hand_pose", &p).is_ok());
        p[1] = -1e200;
        assert!(matches!(
            pose_from_slice("hand_pose", &p),
            Err(QueryError::OutOfRange {
                field: "hand_pose",
                ..
            })
        ));
    }

    #[test]
    fn bad_poses_are_rejected() {
        assert!(matches!(
            pose_from_slice("hand_pose", &[0.0; 6]),
            Err(QueryError::Length { .. })
        ));
        assert!(matches!(
            pose_from_slice("hand_pose", &[f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
            Err(QueryError::NonFinite { .. })
        ));
        assert!(matches!(
            pose_from_slice("hand_pose", &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0]),
            Err(QueryError::NonUnitQuaternion { .. })
        ));
        let p = pose_from_slice("hand_pose", &[1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0005]).unwrap();
        assert!((p.rotation.quaternion().norm() - 1.0).abs() < 1e-15);
        assert_eq!(pose_to_array(&p), [1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn names_round_trip() {
        for e in OrientationEncoding::ALL {
            assert_eq!(OrientationEncoding::from_name(e.name()), Some(e));
            let json = serde_json::to_string(&e).unwrap();
            assert_eq!(json, format!("\"{}\"", e.name()));
        }
        assert_eq!(OrientationEncoding::from_name("quaternion"), None);
    }
}
