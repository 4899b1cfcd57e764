//! The nearest stored grasp: the lookup a planner is measured against.
//!
//! [`NearestGrasps`] keeps a set of grasps (palm poses in the object frame and their finger
//! joints) and returns, for a hand pose, the stored grasp nearest to it in the model's normalized
//! query space: position and encoded orientation, each dimension `(x − mean) / scale` with the
//! model's own normalization, so that the lookup measures distance the way the model's
//! Mahalanobis distances do. It is an exact brute-force scan, allocation-free: the features are
//! stored dimension-major (structure of arrays) in blocks of [`LANES`] grasps, so the distance
//! of a whole block is one vector operation per dimension.
//!
//! ```
//! use gmm_core::{synthetic, NearestGrasps, OrientationEncoding};
//!
//! let model = synthetic::random_pose_model(4, OrientationEncoding::Rot6, 1, 7);
//! // Two stored grasps (object frame) and their one finger joint each.
//! let poses = [0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, -0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
//! let joints = [0.3, 0.5];
//! let grasps = NearestGrasps::new(&model, &poses, &joints)?;
//! let object = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
//! let near = grasps.lookup(&[0.12, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0], &object)?;
//! assert_eq!(near.index, 0);
//! assert_eq!(grasps.joints_of(near.index), &[0.3]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use nalgebra::Isometry3;

use crate::encoding::{pose_from_slice, pose_to_array, OrientationEncoding, MAX_POSITION};
use crate::error::{ModelError, QueryError};
use crate::model::GmmModel;

/// Grasps per block of the scan: eight f64 lanes, one AVX-512 register or two AVX2 ones.
pub const LANES: usize = 8;

/// The largest query dimension of a pose model (position and a 6-number encoding).
const MAX_DQ: usize = 9;

/// The stored grasp nearest to a hand pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NearestGrasp {
    /// Index of the grasp in the stored set (the row given to [`NearestGrasps::new`]).
    pub index: usize,
    /// Euclidean distance in the normalized query space.
    pub distance: f64,
    /// The stored palm pose in the world frame, `(x, y, z, qx, qy, qz, qw)`, `qw ≥ 0`.
    pub hand_pose: [f64; 7],
}

/// A set of stored grasps and their exact nearest-neighbour lookup (see the module docs).
#[derive(Debug, Clone)]
pub struct NearestGrasps {
    encoding: OrientationEncoding,
    dq: usize,
    n: usize,
    /// `n` rounded up to a multiple of [`LANES`].
    np: usize,
    mean: [f64; MAX_DQ],
    scale: [f64; MAX_DQ],
    /// Normalized features, dimension-major: dimension `d` of grasp `i` at `d * np + i`. Padding
    /// grasps hold +∞, so that they are never the nearest.
    features: Vec<f64>,
    poses: Vec<Isometry3<f64>>,
    joints: Vec<f64>,
    dout: usize,
}

impl NearestGrasps {
    /// A lookup over `hand_poses` (row-major `(N, 7)`, object frame) and their `joints` (row-major
    /// `(N, n_outputs)`), in the normalized query space of `model`.
    ///
    /// Errors: [`ModelError::Dims`] when `model` has no orientation encoding (a plain-vector
    /// model); [`ModelError::Shape`] for no grasp, lengths that are not `7N` and
    /// `N · n_outputs`, or a pose row that is not finite or not a unit quaternion (the field
    /// names the row); [`ModelError::NonFinite`] for a NaN or infinite joint;
    /// [`ModelError::OutOfRange`] for a position beyond [`MAX_POSITION`].
    pub fn new(model: &GmmModel, hand_poses: &[f64], joints: &[f64]) -> Result<Self, ModelError> {
        let encoding = model.orientation_encoding().ok_or_else(|| ModelError::Dims {
            field: "orientation_encoding".into(),
            reason: "the nearest-grasp lookup needs a pose model (an orientation encoding)".into(),
        })?;
        let dq = model.query_dims().len();
        let dout = model.output_dims().len();
        if hand_poses.is_empty() || hand_poses.len() % 7 != 0 {
            return Err(ModelError::Shape {
                field: "hand_poses".into(),
                expected: "(N, 7) with N >= 1".into(),
                found: format!("{} numbers", hand_poses.len()),
            });
        }
        let n = hand_poses.len() / 7;
        if joints.len() != n * dout {
            return Err(ModelError::Shape {
                field: "joints".into(),
                expected: format!("({n}, {dout})"),
                found: format!("{} numbers", joints.len()),
            });
        }
        if let Some(i) = joints.iter().position(|x| !x.is_finite()) {
            return Err(ModelError::NonFinite {
                field: "joints".into(),
                index: format!("[{}][{}]", i / dout.max(1), i % dout.max(1)),
            });
        }
        let norm = model.normalization();
        let (mut mean, mut scale) = ([0.0; MAX_DQ], [1.0; MAX_DQ]);
        for (j, &d) in model.query_dims().iter().enumerate() {
            mean[j] = norm.mean[d];
            scale[j] = norm.scale[d];
        }
        let np = n.div_ceil(LANES) * LANES;
        let mut features = vec![f64::INFINITY; dq * np];
        let mut poses = Vec::with_capacity(n);
        let mut f = [0.0; MAX_DQ];
        for i in 0..n {
            let row = &hand_poses[7 * i..7 * i + 7];
            if let Some(&value) = row[..3].iter().find(|x| x.is_finite() && x.abs() > MAX_POSITION) {
                return Err(ModelError::OutOfRange {
                    field: "hand_poses".into(),
                    index: format!("[{i}]"),
                    value,
                    range: format!("±{MAX_POSITION} m"),
                });
            }
            let pose = pose_from_slice("hand_poses", row).map_err(|e| pose_error(i, e))?;
            features_of(encoding, &mean, &scale, dq, &pose, &mut f).map_err(|e| pose_error(i, e))?;
            for d in 0..dq {
                features[d * np + i] = f[d];
            }
            poses.push(pose);
        }
        Ok(Self {
            encoding,
            dq,
            n,
            np,
            mean,
            scale,
            features,
            poses,
            joints: joints.to_vec(),
            dout,
        })
    }

    /// Number of stored grasps.
    #[inline]
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether no grasp is stored (never: [`new`](Self::new) refuses an empty set).
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Number of joints per grasp.
    #[inline]
    pub fn n_outputs(&self) -> usize {
        self.dout
    }

    /// The joints of stored grasp `index` (empty for an index out of range).
    #[inline]
    pub fn joints_of(&self, index: usize) -> &[f64] {
        self.joints
            .get(index * self.dout..(index + 1) * self.dout)
            .unwrap_or(&[])
    }

    /// The stored palm pose (object frame) of grasp `index`, `None` out of range.
    #[inline]
    pub fn pose_of(&self, index: usize) -> Option<[f64; 7]> {
        self.poses.get(index).map(pose_to_array)
    }

    /// Bytes held: the features, the poses and the joints.
    pub fn nbytes(&self) -> usize {
        8 * (self.features.len() + self.joints.len())
            + self.poses.len() * std::mem::size_of::<Isometry3<f64>>()
    }

    /// The stored grasp nearest to a world-frame hand pose for an object at `object_pose` (both
    /// `(x, y, z, qx, qy, qz, qw)`), its pose returned in the world frame. Ties go to the lower
    /// index. Allocation-free.
    ///
    /// Errors: [`QueryError`] for a malformed pose (length, non-finite, non-unit quaternion) or
    /// a position or hand-object offset beyond [`MAX_POSITION`]. Never panics.
    pub fn lookup(&self, hand_pose: &[f64], object_pose: &[f64]) -> Result<NearestGrasp, QueryError> {
        let hand = pose_from_slice("hand_pose", hand_pose)?;
        let object = pose_from_slice("object_pose", object_pose)?;
        for (field, p) in [("hand_pose", &hand), ("object_pose", &object)] {
            check_range(field, p)?;
        }
        let relative = object.inv_mul(&hand);
        check_range("hand-object offset", &relative)?;
        let mut f = [0.0; MAX_DQ];
        features_of(self.encoding, &self.mean, &self.scale, self.dq, &relative, &mut f)?;
        let (index, d2) = self.scan(&f[..self.dq]);
        Ok(NearestGrasp {
            index,
            distance: d2.sqrt(),
            hand_pose: pose_to_array(&(object * self.poses[index])),
        })
    }

    /// Index and squared distance of the nearest stored grasp to normalized features `q` (`dq`).
    #[inline]
    fn scan(&self, q: &[f64]) -> (usize, f64) {
        let mut best = (0usize, f64::INFINITY);
        let mut acc = [0.0f64; LANES];
        for b in (0..self.np).step_by(LANES) {
            acc.fill(0.0);
            for (d, &qd) in q.iter().enumerate() {
                let col = &self.features[d * self.np + b..d * self.np + b + LANES];
                for (a, &x) in acc.iter_mut().zip(col) {
                    let t = x - qd;
                    *a += t * t;
                }
            }
            for (l, &a) in acc.iter().enumerate() {
                if a < best.1 {
                    best = (b + l, a);
                }
            }
        }
        best
    }
}

/// Normalized features of a palm pose: `(x − mean) / scale` over position and encoded
/// orientation, the first `dq` entries of `out`.
fn features_of(
    encoding: OrientationEncoding,
    mean: &[f64; MAX_DQ],
    scale: &[f64; MAX_DQ],
    dq: usize,
    pose: &Isometry3<f64>,
    out: &mut [f64; MAX_DQ],
) -> Result<(), QueryError> {
    let t = pose.translation.vector;
    out[..3].copy_from_slice(&[t.x, t.y, t.z]);
    encoding.encode(&pose.rotation, &mut out[3..])?;
    for d in 0..dq {
        out[d] = (out[d] - mean[d]) / scale[d];
    }
    Ok(())
}

fn check_range(field: &'static str, p: &Isometry3<f64>) -> Result<(), QueryError> {
    match p.translation.vector.iter().find(|x| x.abs() > MAX_POSITION) {
        Some(&value) => Err(QueryError::OutOfRange {
            field,
            value,
            bound: MAX_POSITION,
        }),
        None => Ok(()),
    }
}

fn pose_error(row: usize, e: QueryError) -> ModelError {
    ModelError::Shape {
        field: format!("hand_poses[{row}]"),
        expected: "a finite pose with a unit quaternion".into(),
        found: e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic;

    fn grasps(n: usize, seed: u64) -> (GmmModel, Vec<f64>, Vec<f64>) {
        let model = synthetic::random_pose_model(3, OrientationEncoding::Rot6, 2, seed);
        let poses = synthetic::random_hand_poses(n, 0.3, seed).concat();
        let joints = (0..2 * n).map(|i| i as f64 * 0.01).collect();
        (model, poses, joints)
    }

    #[test]
    fn the_scan_finds_what_a_plain_loop_finds() {
        let (model, poses, joints) = grasps(37, 3); // not a multiple of LANES: padding is used
        let set = NearestGrasps::new(&model, &poses, &joints).unwrap();
        assert_eq!((set.len(), set.n_outputs()), (37, 2));
        let object = [0.05, -0.02, 0.1, 0.0, 0.0, 0.3f64.sin(), 0.3f64.cos()];
        let obj = pose_from_slice("o", &object).unwrap();
        let (_, queries, _) = grasps(50, 11);
        for row in queries.chunks(7) {
            let near = set.lookup(row, &object).unwrap();
            let rel = obj.inv_mul(&pose_from_slice("h", row).unwrap());
            let mut q = [0.0; MAX_DQ];
            features_of(set.encoding, &set.mean, &set.scale, set.dq, &rel, &mut q).unwrap();
            let mut best = (0, f64::INFINITY);
            for i in 0..37 {
                let mut f = [0.0; MAX_DQ];
                features_of(set.encoding, &set.mean, &set.scale, set.dq, &set.poses[i], &mut f).unwrap();
                let d2: f64 = (0..set.dq).map(|d| (f[d] - q[d]).powi(2)).sum();
                if d2 < best.1 {
                    best = (i, d2);
                }
            }
            assert_eq!(near.index, best.0);
            assert!((near.distance - best.1.sqrt()).abs() < 1e-12);
            let world = pose_to_array(&(obj * set.poses[near.index]));
            assert_eq!(near.hand_pose, world);
            assert_eq!(
                set.joints_of(near.index),
                &joints[2 * near.index..2 * near.index + 2]
            );
        }
    }

    #[test]
    fn a_stored_grasp_is_its_own_nearest() {
        let (model, poses, joints) = grasps(20, 5);
        let set = NearestGrasps::new(&model, &poses, &joints).unwrap();
        let origin = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        for (i, row) in poses.chunks(7).enumerate() {
            let near = set.lookup(row, &origin).unwrap();
            assert_eq!(near.index, i);
            assert!(near.distance < 1e-12);
        }
        assert!(set.joints_of(20).is_empty() && set.pose_of(20).is_none());
    }

    #[test]
    fn a_batch_is_its_rows_looked_up_one_by_one() {
        use crate::batch::{lookup_batch, time_lookups};
        use crate::BatchError;

        let (model, poses, joints) = grasps(19, 9);
        let set = NearestGrasps::new(&model, &poses, &joints).unwrap();
        let queries = synthetic::random_hand_poses(12, 0.3, 10).concat();
        let objects = synthetic::random_hand_poses(12, 0.1, 11).concat();
        let mut out = Vec::new();
        lookup_batch(&set, &queries, &objects, &mut out).unwrap();
        for (i, near) in out.iter().enumerate() {
            let one = set
                .lookup(&queries[7 * i..7 * i + 7], &objects[7 * i..7 * i + 7])
                .unwrap();
            assert_eq!(*near, one);
        }
        assert_eq!(time_lookups(&set, &queries, &objects[..7]).unwrap().len(), 12);
        let bad = lookup_batch(&set, &queries[..8], &objects, &mut out);
        assert!(matches!(bad, Err(BatchError::HandPoses { found: 8 })));
        let mut broken = queries.clone();
        broken[7 * 5 + 6] = 3.0; // row 5: not a unit quaternion
        let bad = time_lookups(&set, &broken, &objects[..7]);
        assert!(matches!(bad, Err(BatchError::Row { row: 5, .. })));
    }

    #[test]
    fn bad_sets_and_queries_are_errors() {
        let (model, poses, joints) = grasps(4, 7);
        let empty = NearestGrasps::new(&model, &[], &[]);
        assert!(matches!(empty, Err(ModelError::Shape { .. })));
        let short = NearestGrasps::new(&model, &poses[..27], &joints);
        assert!(matches!(short, Err(ModelError::Shape { .. })));
        let few = NearestGrasps::new(&model, &poses, &joints[..7]);
        assert!(matches!(few, Err(ModelError::Shape { .. })));
        let mut nan = joints.clone();
        nan[5] = f64::NAN;
        let err = NearestGrasps::new(&model, &poses, &nan).unwrap_err();
        assert!(err.to_string().contains("joints[2][1]"), "{err}");
        let mut skew = poses.clone();
        skew[3 + 7] = 2.0; // row 1's quaternion is no longer unit
        let err = NearestGrasps::new(&model, &skew, &joints).unwrap_err();
        assert!(err.to_string().contains("hand_poses[1]"), "{err}");
        let mut far = poses.clone();
        far[14] = 1e9;
        let far = NearestGrasps::new(&model, &far, &joints);
        assert!(matches!(far, Err(ModelError::OutOfRange { .. })));
        let plain = synthetic::random_plain_model(3, 4, 2, 1);
        let plain = NearestGrasps::new(&plain, &poses, &joints);
        assert!(matches!(plain, Err(ModelError::Dims { .. })));

        let set = NearestGrasps::new(&model, &poses, &joints).unwrap();
        let origin = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        assert!(matches!(
            set.lookup(&poses[..6], &origin),
            Err(QueryError::Length { .. })
        ));
        let mut q = origin;
        q[0] = f64::NAN;
        assert!(matches!(
            set.lookup(&q, &origin),
            Err(QueryError::NonFinite { .. })
        ));
        q[0] = 1e9;
        assert!(matches!(
            set.lookup(&q, &origin),
            Err(QueryError::OutOfRange { .. })
        ));
    }
}
