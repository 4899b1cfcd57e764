//! Batch planning across threads, and the timing loop of the query path.
//!
//! [`plan_batch`] plans `N` hand poses against one object pose or one per row, on rayon's
//! thread pool, into a caller-owned [`GraspBatch`]. Every row is planned by
//! [`Planner::plan`], in work items of [`BATCH_CHUNK`] consecutive rows, each with a fresh
//! [`Workspace`]: the answer for a row is the one a single call gives, whatever the number of
//! threads. [`time_plans`] times single calls on the calling thread; [`lookup_batch`] and
//! [`time_lookups`] do the same for the nearest-grasp lookup.
//!
//! ```
//! use gmm_core::batch::{plan_batch, GraspBatch};
//! use gmm_core::{synthetic, OrientationEncoding, Planner};
//!
//! let planner = Planner::new(synthetic::random_pose_model(8, OrientationEncoding::Rot6, 2, 1))?;
//! // Two hand poses (rows of x, y, z, qx, qy, qz, qw) and one object pose for both.
//! let hands = [0.1, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0, 0.0, 0.1, 0.2, 0.0, 0.0, 0.0, 1.0];
//! let object = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
//! let mut out = GraspBatch::new(); // reusable: a later batch keeps its buffers
//! plan_batch(&planner, &hands, &object, &mut out)?;
//! assert_eq!(out.len(), 2);
//! println!("{:?} joints {:?}", out.grasps()[1].hand_pose, out.joints_of(1));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;

use crate::catalog::CatalogPlanner;
use crate::error::{BatchError, QueryError};
use crate::nearest::{NearestGrasp, NearestGrasps};
use crate::planner::{Grasp, Planner, QueryPlan, Workspace};

/// Rows per parallel work item of [`plan_batch`]: large enough to amortize a workspace, small
/// enough to balance two to a few dozen cores.
pub const BATCH_CHUNK: usize = 1024;

/// Numbers per pose row: `(x, y, z, qx, qy, qz, qw)`.
const POSE: usize = 7;

/// The grasps of a batch, row `i` for hand pose `i`, and their joints, covariances and fingertip
/// distances as row-major arrays. Filled by [`plan_batch`]; reusing one for the next batch keeps
/// its buffers.
#[derive(Debug, Clone, Default)]
pub struct GraspBatch {
    grasps: Vec<Grasp>,
    joints: Vec<f64>,
    joints_cov: Vec<f64>,
    fingertip_distances: Vec<f64>,
    n_outputs: usize,
    n_fingertips: usize,
}

/// What a row holds before it is planned; every row is overwritten by a successful batch.
const UNPLANNED: Grasp = Grasp {
    hand_pose: [0.0; POSE],
    plan: QueryPlan {
        projected: false,
        nearest_component: 0,
        mahalanobis: 0.0,
        membership: 0.0,
    },
    check: None,
};

impl GraspBatch {
    /// An empty batch.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of rows.
    #[inline]
    pub fn len(&self) -> usize {
        self.grasps.len()
    }

    /// Whether the batch has no rows.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.grasps.is_empty()
    }

    /// The grasp of each row, as [`Planner::plan`] returns it.
    #[inline]
    pub fn grasps(&self) -> &[Grasp] {
        &self.grasps
    }

    /// Number of predicted joints per row.
    #[inline]
    pub fn n_outputs(&self) -> usize {
        self.n_outputs
    }

    /// Number of fingertip distances per row: the geometry's fingertips when the planner checks,
    /// else 0.
    #[inline]
    pub fn n_fingertips(&self) -> usize {
        self.n_fingertips
    }

    /// Predicted joints, row-major `(N, n_outputs)` ([`Workspace::joints`] of each row).
    #[inline]
    pub fn joints(&self) -> &[f64] {
        &self.joints
    }

    /// Predicted joint covariances, row-major `(N, n_outputs, n_outputs)`
    /// ([`Workspace::joints_cov`] of each row).
    #[inline]
    pub fn joints_cov(&self) -> &[f64] {
        &self.joints_cov
    }

    /// Fingertip distances (m), row-major `(N, n_fingertips)`
    /// ([`Workspace::fingertip_distances`] of each row).
    #[inline]
    pub fn fingertip_distances(&self) -> &[f64] {
        &self.fingertip_distances
    }

    /// The joints of row `i`; `None` when there is no such row.
    #[inline]
    pub fn joints_of(&self, i: usize) -> Option<&[f64]> {
        let n = self.n_outputs;
        (i < self.len()).then(|| &self.joints[i * n..(i + 1) * n])
    }

    /// Empties the batch, keeping its buffers.
    pub fn clear(&mut self) {
        self.grasps.clear();
        self.joints.clear();
        self.joints_cov.clear();
        self.fingertip_distances.clear();
    }

    /// Sizes every buffer for `n` rows of `planner`'s outputs.
    fn reset(&mut self, n: usize, n_outputs: usize, n_fingertips: usize) {
        self.clear();
        self.n_outputs = n_outputs;
        self.n_fingertips = n_fingertips;
        self.grasps.resize(n, UNPLANNED);
        self.joints.resize(n * n_outputs, 0.0);
        self.joints_cov.resize(n * n_outputs * n_outputs, 0.0);
        self.fingertip_distances.resize(n * n_fingertips, 0.0);
    }

    /// Disjoint mutable views of `chunk` rows each, for parallel in-place writes.
    fn chunks(&mut self, chunk: usize) -> Vec<Rows<'_>> {
        fn take<'a, T>(s: &mut &'a mut [T], n: usize) -> &'a mut [T] {
            let all = std::mem::take(s);
            let (a, b) = all.split_at_mut(n.min(all.len()));
            *s = b;
            a
        }
        let (n, dout, tips) = (self.len(), self.n_outputs, self.n_fingertips);
        let mut grasps = &mut self.grasps[..];
        let mut joints = &mut self.joints[..];
        let mut cov = &mut self.joints_cov[..];
        let mut tip = &mut self.fingertip_distances[..];
        let mut out = Vec::with_capacity(n.div_ceil(chunk));
        let mut start = 0;
        while start < n {
            let m = chunk.min(n - start);
            out.push(Rows {
                start,
                dout,
                tips,
                grasps: take(&mut grasps, m),
                joints: take(&mut joints, m * dout),
                joints_cov: take(&mut cov, m * dout * dout),
                fingertips: take(&mut tip, m * tips),
            });
            start += m;
        }
        out
    }
}

/// Rows `start..start + grasps.len()` of every output of a batch.
struct Rows<'a> {
    start: usize,
    dout: usize,
    tips: usize,
    grasps: &'a mut [Grasp],
    joints: &'a mut [f64],
    joints_cov: &'a mut [f64],
    fingertips: &'a mut [f64],
}

impl Rows<'_> {
    /// Plans the rows in order, row `i` with planner `planner_of(i) = (slot, planner)` and the
    /// workspace of its slot (`slots` of them, each made on its slot's first row in this work
    /// item); stops at the first row that fails.
    fn plan<'p>(
        &mut self,
        poses: &Poses<'_>,
        slots: usize,
        planner_of: impl Fn(usize) -> (usize, &'p Planner),
    ) -> Result<(), (usize, QueryError)> {
        let mut workspaces: Vec<Option<Workspace>> = vec![None; slots];
        let (dout, tips) = (self.dout, self.tips);
        for (r, grasp) in self.grasps.iter_mut().enumerate() {
            let i = self.start + r;
            let (hand, object) = poses.row(i);
            let (slot, planner) = planner_of(i);
            let ws = workspaces[slot].get_or_insert_with(|| Workspace::new(planner));
            *grasp = planner.plan(hand, object, ws).map_err(|e| (i, e))?;
            self.joints[r * dout..(r + 1) * dout].copy_from_slice(ws.joints());
            self.joints_cov[r * dout * dout..(r + 1) * dout * dout].copy_from_slice(ws.joints_cov());
            if tips > 0 {
                self.fingertips[r * tips..(r + 1) * tips].copy_from_slice(ws.fingertip_distances());
            }
        }
        Ok(())
    }
}

/// Plans `out`'s rows (already sized) in parallel work items of [`BATCH_CHUNK`] rows with
/// `plan`; on a failure, `out` is emptied and the lowest failing row reported.
fn plan_chunks(
    out: &mut GraspBatch,
    plan: impl Fn(&mut Rows<'_>) -> Result<(), (usize, QueryError)> + Sync,
) -> Result<(), BatchError> {
    // Work items whose rows all lie past a known failure are skipped; the item holding the
    // lowest failing row never is, so the reported row does not depend on scheduling.
    let first_failure = AtomicUsize::new(usize::MAX);
    let failure = out
        .chunks(BATCH_CHUNK)
        .into_par_iter()
        .filter_map(|mut rows| {
            if rows.start > first_failure.load(Ordering::Relaxed) {
                return None;
            }
            let result = plan(&mut rows).err();
            if let Some((i, _)) = result {
                first_failure.fetch_min(i, Ordering::Relaxed);
            }
            result
        })
        .min_by_key(|(i, _)| *i);
    if let Some((row, error)) = failure {
        out.clear();
        return Err(BatchError::Row { row, error });
    }
    Ok(())
}

/// A batch's input rows: `n` hand poses and one object pose or one per row.
struct Poses<'a> {
    hands: &'a [f64],
    objects: &'a [f64],
    per_row_object: bool,
    n: usize,
}

impl<'a> Poses<'a> {
    /// Checks the slices' lengths: `hand_poses` `7 N`, `object_poses` 7 or `7 N`.
    fn new(hands: &'a [f64], objects: &'a [f64]) -> Result<Self, BatchError> {
        if hands.len() % POSE != 0 {
            return Err(BatchError::HandPoses { found: hands.len() });
        }
        let n = hands.len() / POSE;
        let per_row_object = match objects.len() {
            POSE => false,
            len if len == hands.len() => true,
            found => {
                return Err(BatchError::ObjectPoses {
                    per_row: hands.len(),
                    found,
                })
            }
        };
        Ok(Self {
            hands,
            objects,
            per_row_object,
            n,
        })
    }

    /// The hand pose and object pose of row `i < n`.
    #[inline]
    fn row(&self, i: usize) -> (&'a [f64], &'a [f64]) {
        let object = if self.per_row_object {
            &self.objects[i * POSE..(i + 1) * POSE]
        } else {
            self.objects
        };
        (&self.hands[i * POSE..(i + 1) * POSE], object)
    }
}

/// Plans every row of `hand_poses` (row-major `(N, 7)`, world frame) against `object_poses`,
/// one pose `(7,)` for all rows or one per row `(N, 7)`, into `out`, on rayon's current thread
/// pool (call it inside [`rayon::ThreadPool::install`] to choose the threads).
///
/// Row `i` of `out` is bit for bit what [`Planner::plan`] returns for row `i`: grasp, joints,
/// covariance and fingertip distances.
///
/// Errors, with `out` left empty:
/// - [`BatchError::HandPoses`] when `hand_poses.len()` is not a multiple of 7;
/// - [`BatchError::ObjectPoses`] when `object_poses.len()` is neither 7 nor `hand_poses.len()`;
/// - [`BatchError::Query`] with [`QueryError::NoOrientationEncoding`] for a plain-vector model
///   (before any row is planned, also for an empty batch);
/// - [`BatchError::Row`] with the [`QueryError`] of the first row (lowest index) that
///   [`Planner::plan`] refuses: a malformed pose, or a non-finite result.
///
/// Never panics.
pub fn plan_batch(
    planner: &Planner,
    hand_poses: &[f64],
    object_poses: &[f64],
    out: &mut GraspBatch,
) -> Result<(), BatchError> {
    out.clear();
    let poses = Poses::new(hand_poses, object_poses)?;
    if planner.orientation_encoding().is_none() {
        return Err(QueryError::NoOrientationEncoding.into());
    }
    let n_tips = planner.geometry().map_or(0, |g| g.fingertip_names().len());
    out.reset(poses.n, planner.n_outputs(), n_tips);
    plan_chunks(out, |rows| rows.plan(&poses, 1, |_| (0, planner)))
}

/// [`plan_batch`] across a catalogue: row `i` plans hand pose `i` against object pose `i` (or
/// the one pose) with the planner of the catalogue's object at position `objects[i]`
/// ([`CatalogPlanner::index_of`]). Row `i` of `out` is bit for bit what
/// [`CatalogPlanner::plan_index`] returns for it.
///
/// Errors, with `out` left empty: [`BatchError::HandPoses`] and [`BatchError::ObjectPoses`] as
/// in [`plan_batch`]; [`BatchError::Objects`] when `objects` does not have one entry per row;
/// [`BatchError::ObjectIndex`] for the first row whose position is past the catalogue's end
/// (before any row is planned); [`BatchError::Row`] for the first row an object's planner
/// refuses. Never panics.
pub fn plan_catalog_batch(
    catalog: &CatalogPlanner,
    objects: &[usize],
    hand_poses: &[f64],
    object_poses: &[f64],
    out: &mut GraspBatch,
) -> Result<(), BatchError> {
    out.clear();
    let poses = Poses::new(hand_poses, object_poses)?;
    if objects.len() != poses.n {
        return Err(BatchError::Objects {
            expected: poses.n,
            found: objects.len(),
        });
    }
    if let Some((row, &index)) = objects.iter().enumerate().find(|(_, &c)| c >= catalog.len()) {
        return Err(BatchError::ObjectIndex {
            row,
            index,
            len: catalog.len(),
        });
    }
    // A catalogue's planners share their outputs and fingertips (CatalogPlanner::new).
    let Some(first) = catalog.planner(0) else {
        return Ok(());
    };
    let n_tips = first.geometry().map_or(0, |g| g.fingertip_names().len());
    out.reset(poses.n, first.n_outputs(), n_tips);
    // Every position was checked above.
    let planners: Vec<&Planner> = (0..catalog.len())
        .filter_map(|c| catalog.planner(c).map(|p| p.as_ref()))
        .collect();
    plan_chunks(out, |rows| {
        rows.plan(&poses, planners.len(), |i| (objects[i], planners[objects[i]]))
    })
}

/// Times [`Planner::plan`] on each row of `hand_poses` (row-major `(N, 7)`) against
/// `object_poses` (`(7,)` or `(N, 7)`), one call at a time on the calling thread with one
/// workspace: nanoseconds per call, `N` values. Each call is timed with [`Instant`] (about 20 ns
/// of each figure is the clock).
///
/// Errors: as [`plan_batch`] ([`BatchError::Row`] for the first row that fails).
pub fn time_plans(
    planner: &Planner,
    hand_poses: &[f64],
    object_poses: &[f64],
) -> Result<Vec<u64>, BatchError> {
    let poses = Poses::new(hand_poses, object_poses)?;
    if planner.orientation_encoding().is_none() {
        return Err(QueryError::NoOrientationEncoding.into());
    }
    let mut ws = Workspace::new(planner);
    (0..poses.n)
        .map(|i| {
            let (hand, object) = poses.row(i);
            let t = Instant::now();
            let g = planner
                .plan(hand, object, &mut ws)
                .map_err(|error| BatchError::Row { row: i, error })?;
            let ns = t.elapsed().as_nanos();
            std::hint::black_box(g);
            Ok(u64::try_from(ns).unwrap_or(u64::MAX))
        })
        .collect()
}

/// The nearest stored grasp of every row of `hand_poses` (row-major `(N, 7)`) against
/// `object_poses` (one pose, or one per row), into `out` (cleared first; its buffer is kept),
/// on the calling thread: [`NearestGrasps::lookup`] per row.
///
/// Errors: [`BatchError::HandPoses`] or [`BatchError::ObjectPoses`] for the slices' lengths;
/// [`BatchError::Row`] for the first row the lookup refuses.
pub fn lookup_batch(
    set: &NearestGrasps,
    hand_poses: &[f64],
    object_poses: &[f64],
    out: &mut Vec<NearestGrasp>,
) -> Result<(), BatchError> {
    let poses = Poses::new(hand_poses, object_poses)?;
    out.clear();
    out.reserve(poses.n);
    for i in 0..poses.n {
        let (hand, object) = poses.row(i);
        out.push(
            set.lookup(hand, object)
                .map_err(|error| BatchError::Row { row: i, error })?,
        );
    }
    Ok(())
}

/// Times [`NearestGrasps::lookup`] on each row, one call at a time on the calling thread:
/// nanoseconds per call. Errors as [`lookup_batch`].
pub fn time_lookups(
    set: &NearestGrasps,
    hand_poses: &[f64],
    object_poses: &[f64],
) -> Result<Vec<u64>, BatchError> {
    let poses = Poses::new(hand_poses, object_poses)?;
    (0..poses.n)
        .map(|i| {
            let (hand, object) = poses.row(i);
            let t = Instant::now();
            let g = set
                .lookup(hand, object)
                .map_err(|error| BatchError::Row { row: i, error })?;
            let ns = t.elapsed().as_nanos();
            std::hint::black_box(g);
            Ok(u64::try_from(ns).unwrap_or(u64::MAX))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{random_plain_model, random_pose_model, toy_geometry, SplitMix64};
    use crate::{OrientationEncoding, PlannerConfig};

    /// `n` hand poses, flat, spread around the synthetic components (some projected, some not).
    fn hands(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = SplitMix64::new(seed);
        let mut v = Vec::with_capacity(n * POSE);
        for _ in 0..n {
            let q = [rng.normal(), rng.normal(), rng.normal(), rng.normal()];
            let m = q.iter().map(|x| x * x).sum::<f64>().sqrt();
            v.extend((0..3).map(|_| 0.15 * rng.normal()));
            v.extend(q.iter().map(|x| x / m));
        }
        v
    }

    /// `n` hand poses at the component means (object at the origin): not projected.
    fn at_means(p: &Planner, n: usize) -> Vec<f64> {
        let (model, enc) = (p.model(), p.orientation_encoding().unwrap());
        let norm = model.normalization();
        let mut v = Vec::with_capacity(n * POSE);
        for i in 0..n {
            let mu = model.mean(i % p.n_components());
            let q: Vec<f64> = (0..p.n_query())
                .map(|j| mu[j] * norm.scale[j] + norm.mean[j])
                .collect();
            let r = enc.decode(&q[3..]).unwrap();
            let r = r.quaternion();
            v.extend_from_slice(&[q[0], q[1], q[2], r.i, r.j, r.k, r.w]);
        }
        v
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// Bit-level equality of two grasps (`PartialEq` on floats would let -0 equal 0).
    fn same_grasp(a: &Grasp, b: &Grasp) -> bool {
        let check = |c: &Option<crate::CheckOutcome>| {
            c.map(|c| {
                (
                    c.collision_free,
                    c.clearance.to_bits(),
                    c.attempt,
                    c.checks,
                    c.component,
                    c.backoff.to_bits(),
                )
            })
        };
        bits(&a.hand_pose) == bits(&b.hand_pose)
            && a.plan.projected == b.plan.projected
            && a.plan.nearest_component == b.plan.nearest_component
            && a.plan.mahalanobis.to_bits() == b.plan.mahalanobis.to_bits()
            && a.plan.membership.to_bits() == b.plan.membership.to_bits()
            && check(&a.check) == check(&b.check)
    }

    /// Plans every row with [`Planner::plan`] and one workspace, and compares with the batch.
    fn assert_batch_is_sequential(p: &Planner, hands: &[f64], objects: &[f64], out: &GraspBatch) {
        let mut ws = Workspace::new(p);
        let poses = Poses::new(hands, objects).unwrap();
        let (dout, tips) = (p.n_outputs(), out.n_fingertips());
        assert_eq!(out.len(), poses.n);
        for i in 0..poses.n {
            let (h, o) = poses.row(i);
            let g = p.plan(h, o, &mut ws).unwrap();
            assert!(same_grasp(&g, &out.grasps()[i]), "row {i}");
            assert_eq!(bits(ws.joints()), bits(&out.joints()[i * dout..(i + 1) * dout]));
            let cov = &out.joints_cov()[i * dout * dout..(i + 1) * dout * dout];
            assert_eq!(bits(ws.joints_cov()), bits(cov));
            let tip = &out.fingertip_distances()[i * tips..(i + 1) * tips];
            assert_eq!(bits(ws.fingertip_distances()), bits(tip));
        }
    }

    #[test]
    fn batch_equals_sequential_plans_bit_for_bit() {
        let p = Planner::new(random_pose_model(12, OrientationEncoding::AxisAngle, 3, 4)).unwrap();
        // More rows than two work items, the last one partial; projected and unprojected rows.
        let mut h = hands(2 * BATCH_CHUNK, 1);
        h.extend(at_means(&p, 37));
        let object = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let mut out = GraspBatch::new();
        plan_batch(&p, &h, &object, &mut out).unwrap();
        assert_eq!(out.n_fingertips(), 0);
        assert!(out.grasps().iter().any(|g| g.plan.projected));
        assert!(out.grasps().iter().any(|g| !g.plan.projected));
        assert_batch_is_sequential(&p, &h, &object, &out);
        // One object pose per row; the same batch reused for fewer rows.
        let objects = hands(300, 2);
        plan_batch(&p, &h[..300 * POSE], &objects, &mut out).unwrap();
        assert_batch_is_sequential(&p, &h[..300 * POSE], &objects, &out);
    }

    #[test]
    fn checked_batch_equals_sequential_plans_bit_for_bit() {
        let model = random_pose_model(20, OrientationEncoding::AxisAngle, 3, 7)
            .with_geometry(Some(toy_geometry(3)))
            .unwrap();
        let config = PlannerConfig {
            max_attempts: 4,
            backoff_steps: 1,
            ..Default::default()
        };
        let p = Planner::with_config(model, config).unwrap();
        let h = hands(BATCH_CHUNK + 200, 3);
        let object = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let mut out = GraspBatch::new();
        plan_batch(&p, &h, &object, &mut out).unwrap();
        let tips = p.geometry().unwrap().fingertip_names().len();
        assert!(tips > 0 && out.n_fingertips() == tips);
        // Both outcomes of the check occur, so that the comparison covers the fallback.
        let checks: Vec<_> = out.grasps().iter().map(|g| g.check.unwrap()).collect();
        assert!(checks.iter().any(|c| c.collision_free) && checks.iter().any(|c| c.attempt > 1));
        assert_batch_is_sequential(&p, &h, &object, &out);
    }

    #[test]
    fn batch_errors_name_the_input_and_the_first_failing_row() {
        let p = Planner::new(random_pose_model(5, OrientationEncoding::Rot6, 2, 9)).unwrap();
        let object = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let mut out = GraspBatch::new();
        let mut h = hands(3 * BATCH_CHUNK, 5);
        assert_eq!(
            plan_batch(&p, &h[..13], &object, &mut out),
            Err(BatchError::HandPoses { found: 13 })
        );
        assert_eq!(
            plan_batch(&p, &h[..14], &h[..21], &mut out),
            Err(BatchError::ObjectPoses {
                per_row: 14,
                found: 21
            })
        );
        // Bad rows in the second and third work items: the lower one is reported.
        h[(2 * BATCH_CHUNK + 5) * POSE] = f64::NAN;
        h[(BATCH_CHUNK + 700) * POSE + 6] = 3.0;
        plan_batch(&p, &hands(10, 6), &object, &mut out).unwrap();
        let e = plan_batch(&p, &h, &object, &mut out).unwrap_err();
        assert!(
            matches!(
                e,
                BatchError::Row {
                    row,
                    error: QueryError::NonUnitQuaternion { field: "hand_pose", .. }
                } if row == BATCH_CHUNK + 700
            ),
            "{e}"
        );
        assert!(
            e.to_string().starts_with(&format!("row {}: ", BATCH_CHUNK + 700)),
            "{e}"
        );
        assert!(out.is_empty(), "a failed batch leaves no rows");
        let e = time_plans(&p, &h, &object).unwrap_err();
        assert!(
            matches!(e, BatchError::Row { row, .. } if row == BATCH_CHUNK + 700),
            "{e}"
        );
        // A plain-vector model has no poses to plan, even for an empty batch.
        let plain = Planner::new(random_plain_model(3, 4, 1, 1)).unwrap();
        for n in [0, 2] {
            assert_eq!(
                plan_batch(&plain, &h[..n * POSE], &object, &mut out),
                Err(BatchError::Query(QueryError::NoOrientationEncoding))
            );
            assert_eq!(
                time_plans(&plain, &h[..n * POSE], &object),
                Err(BatchError::Query(QueryError::NoOrientationEncoding))
            );
        }
    }

    #[test]
    fn empty_batch_and_timing_lengths() {
        let p = Planner::new(random_pose_model(5, OrientationEncoding::Euler, 2, 3)).unwrap();
        let object = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let mut out = GraspBatch::new();
        plan_batch(&p, &[], &object, &mut out).unwrap();
        assert!(out.is_empty() && out.joints().is_empty() && out.joints_of(0).is_none());
        plan_batch(&p, &[], &[], &mut out).unwrap();
        assert!(time_plans(&p, &[], &object).unwrap().is_empty());
        let h = hands(50, 8);
        let ns = time_plans(&p, &h, &h).unwrap();
        assert_eq!(ns.len(), 50);
        plan_batch(&p, &h, &object, &mut out).unwrap();
        assert_eq!(out.joints_of(49).map(<[f64]>::len), Some(2));
        assert!(out.joints_of(50).is_none());
    }
}
