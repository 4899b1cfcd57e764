//! The real-time step of the paper (section III.C): membership (eq. 6–7), closed-form projection
//! onto the nearest Gaussian (eq. 8–10) and Gaussian Mixture Regression of the fingers
//! (eq. 12–16).
//!
//! [`Planner::new`] does all factorizations once. A query then costs one pass over the `K`
//! components in the query dimensions (two when it is projected), one regression pass and `K`
//! exponentials (`2K` when projected); it allocates nothing and has no loop whose trip count
//! depends on the data. Scratch memory lives in a caller-owned [`Workspace`], created once per
//! thread and reused for every query.
//!
//! The rooms: [`config`](PlannerConfig) holds the settings, `workspace` the caller's scratch
//! memory, `kernel` the arithmetic of the query path (scalar and AVX2 + FMA), `check` the
//! plan-time geometry check and its fallback; this file precomputes and runs a query.

mod check;
mod config;
mod kernel;
mod workspace;

pub use check::{CheckOutcome, WorkBound, NARROW_PHASE_ITERATIONS};
pub use config::{
    PlannerConfig, DEFAULT_NARROW_PHASE, MAX_ATTEMPTS, MAX_BACKOFF_STEPS, MAX_DISTANCE_SETTING,
    MAX_NARROW_PHASE, MAX_QUERY,
};
pub use workspace::Workspace;

use nalgebra::{Isometry3, Translation3, Vector3};

use self::kernel::{blocked, Block, Simd, LANES, PAD_FAR};
use crate::collision::HandObjectGeometry;
use crate::encoding::{pose_from_slice, pose_to_array, OrientationEncoding, MAX_POSITION};
use crate::error::{ModelError, PlannerError, QueryError};
use crate::linalg;
use crate::model::GmmModel;

/// Number of entries of the lower triangle (diagonal included) of an `n × n` matrix.
#[inline]
const fn tri(n: usize) -> usize {
    n * (n + 1) / 2
}

/// What a query plan reports besides the joints (which stay in the [`Workspace`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QueryPlan {
    /// Whether the query was moved onto a component's boundary (`sigma`, or its trust radius).
    pub projected: bool,
    /// Index of the component nearest to the query in Mahalanobis distance (with trust radii:
    /// in Mahalanobis distance over the component's radius, `d_k / σ_k`).
    pub nearest_component: usize,
    /// Mahalanobis distance from the (unprojected) query to that component, normalized space.
    pub mahalanobis: f64,
    /// The paper's membership `f(q) = Σ_k exp(−½ d_k²)` of the unprojected query (eq. 6–7).
    pub membership: f64,
}

/// A planned grasp in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grasp {
    /// Planned hand pose `(x, y, z, qx, qy, qz, qw)` in the world frame, `qw ≥ 0`. Equal to the
    /// given hand pose when the query was not projected.
    pub hand_pose: [f64; 7],
    /// Projection and membership details.
    pub plan: QueryPlan,
    /// The geometry check's result; `None` when the planner does not check (no geometry in the
    /// model, or [`PlannerConfig::check_geometry`] off). Fingertip distances are in
    /// [`Workspace::fingertip_distances`].
    pub check: Option<CheckOutcome>,
}

/// A planner: a validated model and everything precomputed from it.
///
/// Per-component constants are stored block-major: block `b` holds components
/// `8b .. 8b + 8`, and entry `e` of the block's components is contiguous,
/// `buf[(b · E + e) · 8 + lane]`. A query walks each block once with its accumulators in registers.
#[derive(Debug, Clone)]
pub struct Planner {
    model: GmmModel,
    config: PlannerConfig,
    k: usize,
    /// `K` rounded up to a multiple of [`LANES`].
    kp: usize,
    dq: usize,
    dout: usize,
    /// `W_k = L_k⁻¹` lower triangle (row-major over `j ≤ i`), `tri(dq)` entries per component.
    whitening: Vec<Block>,
    /// `−W_k μ_q,k`, `dq` entries per component.
    neg_white_mean: Vec<Block>,
    /// `log p_k − ½ log det(2π Σ_qq,k)`, `Kp` (−∞ for padding).
    log_weight: Vec<Block>,
    /// `exp(log_weight_k − max_j log_weight_j)`, `Kp` (0 for padding): GMR weights are then
    /// `weight_k e^{−½d_k²}` normalized, reusing the membership's exponentials.
    weight: Vec<Block>,
    /// `A_k = Σ_θq Σ_qq⁻¹` (eq. 12), `dout · dq` entries per component, row-major.
    regression: Vec<Block>,
    /// `μ_θ,k − A_k μ_q,k`, `dout` entries per component, so that eq. 12 reads `c_k + A_k q`.
    offset: Vec<Block>,
    /// Conditional covariance (eq. 13) lower triangle, `tri(dout)` entries per component.
    cond_cov: Vec<Block>,
    /// `μ_q,k`, row-major `K × dq` (one row is read, by the projection).
    mean_q: Vec<f64>,
    /// `W_k (μ_b − μ_k)` for every pair: row `b` holds `Kp / 8` blocks of `dq` entries (padding
    /// lanes at [`PAD_FAR`]). A query projected onto component `b` reads one row.
    pair_white: Vec<Block>,
    /// Normalization of the query dimensions and output dimensions.
    q_shift: Vec<f64>,
    q_scale: Vec<f64>,
    o_shift: Vec<f64>,
    o_scale: Vec<f64>,
    /// Which instruction set the query path runs with, detected once at construction.
    simd: Simd,
    /// Compiled hand and object geometry, when the model has it and the config checks.
    geometry: Option<HandObjectGeometry>,
    /// Nearest components to record per query: `max_attempts` capped at `K` when checking, else 0.
    n_order: usize,
    /// Added to a component's squared distance when ranking fallback tries: large for components
    /// whose own mean placement collides (a mean that averages grasps from two sides of the
    /// object lies inside it), 0 otherwise.
    fallback_penalty: Vec<f64>,
    /// The projection radius `σ_k` of each component: the model's trust radii when the config
    /// uses them, else `sigma` for all.
    radius: Vec<f64>,
    /// `1 / σ_k²`, the factor that ranks components by `d_k / σ_k`; exactly 1 for one global
    /// `sigma`, so that the ranking is then the paper's `d_k`, bit for bit.
    rank_scale: Vec<f64>,
}

/// A caller's isometry: finite, positions within [`MAX_POSITION`].
#[inline]
fn check_isometry(field: &'static str, p: &Isometry3<f64>) -> Result<(), QueryError> {
    let t = &p.translation.vector;
    if !(t.iter().all(|x| x.is_finite()) && p.rotation.coords.iter().all(|x| x.is_finite())) {
        return Err(QueryError::NonFinite { field });
    }
    if let Some(&value) = t.iter().find(|x| x.abs() > MAX_POSITION) {
        return Err(QueryError::OutOfRange {
            field,
            value,
            bound: MAX_POSITION,
        });
    }
    Ok(())
}

/// The last check of the query path: nothing non-finite is returned as an answer.
#[inline]
fn check_result(plan: &QueryPlan, ws: &Workspace) -> Result<(), QueryError> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if !(plan.mahalanobis.is_finite() && plan.membership.is_finite()) {
        return Err(QueryError::NonFiniteResult { field: "membership" });
    }
    if !finite(&ws.q_star) {
        return Err(QueryError::NonFiniteResult { field: "query_star" });
    }
    if !(finite(&ws.joints) && finite(&ws.joints_cov)) {
        return Err(QueryError::NonFiniteResult { field: "joints" });
    }
    Ok(())
}

impl Planner {
    /// Precomputes a planner with the default configuration, and the σ the model was
    /// validated with ([`Metadata::planner_sigma`](crate::model::Metadata::planner_sigma); 1,
    /// the paper's, when it has none).
    ///
    /// Errors: as [`with_config`](Self::with_config), a [`ModelError`] (the default settings are
    /// valid, and the model's σ was checked when it loaded).
    pub fn new(model: GmmModel) -> Result<Self, ModelError> {
        let config = PlannerConfig::for_model(&model);
        Self::with_config(model, config).map_err(|e| match e {
            PlannerError::Model(e) => e,
            PlannerError::Config(e) => ModelError::Dims {
                field: "metadata.planner_sigma".into(),
                reason: e.to_string(),
            },
        })
    }

    /// Precomputes a planner.
    ///
    /// Errors: [`PlannerError::Config`] when a setting is out of range
    /// ([`PlannerConfig::validate`]); [`PlannerError::Model`] with [`ModelError::Covariance`] when
    /// a query block is not positive definite, [`ModelError::Geometry`] when the model's geometry
    /// cannot be compiled. (A [`GmmModel`] has already been checked to be plannable:
    /// [`ModelError::Unplannable`] is raised when it is built or loaded.)
    // The block layout indexes several arrays in lockstep; index loops say that most plainly.
    #[allow(clippy::needless_range_loop)]
    pub fn with_config(model: GmmModel, config: PlannerConfig) -> Result<Self, PlannerError> {
        config.validate()?;
        let geometry = match model.geometry() {
            Some(spec) if config.check_geometry => Some(HandObjectGeometry::new(spec)?),
            _ => None,
        };
        let (k, d) = (model.n_components(), model.n_dims());
        let kp = k.div_ceil(LANES) * LANES;
        let qd = model.query_dims().to_vec();
        let od = model.output_dims().to_vec();
        let (dq, dout) = (qd.len(), od.len());
        let (tq, to) = (tri(dq), tri(dout));
        let nb = kp / LANES;
        let mut whitening = vec![[0.0; LANES]; tq * nb];
        let mut neg_white_mean = vec![[0.0; LANES]; dq * nb];
        let mut log_weight = vec![[f64::NEG_INFINITY; LANES]; nb];
        let mut regression = vec![[0.0; LANES]; dout * dq * nb];
        let mut offset = vec![[0.0; LANES]; dout * nb];
        let mut cond_cov = vec![[0.0; LANES]; to * nb];
        let mut mean_q = vec![0.0; k * dq];
        let log_2pi = (2.0 * std::f64::consts::PI).ln();
        for c in 0..k {
            let cond = linalg::condition(model.covariance(c), d, &qd, &od)
                .map_err(|reason| ModelError::Covariance { component: c, reason })?;
            let mu = model.mean(c);
            let mu_q: Vec<f64> = qd.iter().map(|&i| mu[i]).collect();
            mean_q[c * dq..(c + 1) * dq].copy_from_slice(&mu_q);
            let mut t = 0;
            for i in 0..dq {
                let mut wm = 0.0;
                for j in 0..=i {
                    let w = cond.whitening[i * dq + j];
                    *blocked(&mut whitening, c, t, tq) = w;
                    wm += w * mu_q[j];
                    t += 1;
                }
                *blocked(&mut neg_white_mean, c, i, dq) = -wm;
            }
            *blocked(&mut log_weight, c, 0, 1) =
                model.priors()[c].ln() - 0.5 * (dq as f64 * log_2pi + cond.log_det);
            for o in 0..dout {
                let mut a_mu = 0.0;
                for j in 0..dq {
                    let a = cond.regression[o * dq + j];
                    *blocked(&mut regression, c, o * dq + j, dout * dq) = a;
                    a_mu += a * mu_q[j];
                }
                *blocked(&mut offset, c, o, dout) = mu[od[o]] - a_mu;
            }
            let mut t = 0;
            for o in 0..dout {
                for p in 0..=o {
                    *blocked(&mut cond_cov, c, t, to) = cond.conditional_cov[o * dout + p];
                    t += 1;
                }
            }
        }
        for c in k..kp {
            *blocked(&mut neg_white_mean, c, 0, dq) = PAD_FAR;
        }
        // W_k (μ_b − μ_k), entry i = Σ_{j ≤ i} W_k[i][j] (μ_b − μ_k)[j].
        let mut pair_white = vec![[0.0; LANES]; k * nb * dq];
        for b in 0..k {
            let row = &mut pair_white[b * nb * dq..(b + 1) * nb * dq];
            for c in 0..kp {
                if c >= k {
                    *blocked(row, c, 0, dq) = PAD_FAR;
                    continue;
                }
                let mut t = 0;
                for i in 0..dq {
                    let mut v = 0.0;
                    for j in 0..=i {
                        let w = whitening[(c / LANES) * tq + t][c % LANES];
                        v += w * (mean_q[b * dq + j] - mean_q[c * dq + j]);
                        t += 1;
                    }
                    *blocked(row, c, i, dq) = v;
                }
            }
        }
        let max_lw = log_weight
            .as_flattened()
            .iter()
            .cloned()
            .fold(f64::NEG_INFINITY, f64::max);
        let weight = log_weight.iter().map(|b| b.map(|l| (l - max_lw).exp())).collect();
        let norm = model.normalization();
        let q_shift = qd.iter().map(|&i| norm.mean[i]).collect();
        let q_scale = qd.iter().map(|&i| norm.scale[i]).collect();
        let o_shift = od.iter().map(|&i| norm.mean[i]).collect();
        let o_scale = od.iter().map(|&i| norm.scale[i]).collect();
        let (radius, rank_scale) = match &model.metadata().component_sigma {
            Some(r) if config.trust_radii => (r.clone(), r.iter().map(|s| 1.0 / (s * s)).collect()),
            _ => (vec![config.sigma; k], vec![1.0; k]),
        };
        Ok(Self {
            model,
            config,
            k,
            kp,
            dq,
            dout,
            whitening,
            neg_white_mean,
            log_weight,
            weight,
            regression,
            offset,
            cond_cov,
            mean_q,
            pair_white,
            q_shift,
            q_scale,
            o_shift,
            o_scale,
            simd: Simd::detect(),
            n_order: if geometry.is_some() {
                config.max_attempts.min(k)
            } else {
                0
            },
            geometry,
            fallback_penalty: vec![0.0; k],
            radius,
            rank_scale,
        }
        .with_fallback_penalties())
    }

    /// The projection radius `σ_k` of each component, shape `(K,)`: the model's trust radii
    /// ([`PlannerConfig::trust_radii`]) or the config's `sigma` for every component.
    #[inline]
    pub fn radii(&self) -> &[f64] {
        &self.radius
    }

    /// Whether this planner projects onto the model's per-component trust radii.
    #[inline]
    pub fn uses_trust_radii(&self) -> bool {
        self.config.trust_radii && self.model.metadata().component_sigma.is_some()
    }

    /// The model this planner was built from.
    #[inline]
    pub fn model(&self) -> &GmmModel {
        &self.model
    }
    /// The configuration.
    #[inline]
    pub fn config(&self) -> PlannerConfig {
        self.config
    }
    /// Number of query dimensions.
    #[inline]
    pub fn n_query(&self) -> usize {
        self.dq
    }
    /// Number of output dimensions (predicted joints).
    #[inline]
    pub fn n_outputs(&self) -> usize {
        self.dout
    }
    /// Number of mixture components.
    #[inline]
    pub fn n_components(&self) -> usize {
        self.k
    }
    /// The orientation encoding, `None` for a plain-vector model.
    #[inline]
    pub fn orientation_encoding(&self) -> Option<OrientationEncoding> {
        self.model.orientation_encoding()
    }

    /// Plans a grasp from world-frame poses `(x, y, z, qx, qy, qz, qw)` of the hand and the object.
    ///
    /// The hand pose is expressed in the object frame, encoded, planned with
    /// [`plan_query`](Self::plan_query), decoded, and returned in the world frame. Joints are in
    /// `ws.joints()` and `ws.joints_cov()`.
    ///
    /// Errors: [`QueryError`] for malformed poses (wrong length, non-finite, non-unit quaternion,
    /// [`QueryError::OutOfRange`] for a position or a hand-object offset coordinate beyond
    /// [`MAX_POSITION`] metres), a plain-vector model, or a workspace of another planner;
    /// [`QueryError::NonFiniteResult`] instead of a grasp with a non-finite number in it. Never
    /// panics. After an error the workspace's outputs are unspecified.
    #[inline]
    pub fn plan(
        &self,
        hand_pose: &[f64],
        object_pose: &[f64],
        ws: &mut Workspace,
    ) -> Result<Grasp, QueryError> {
        let hand = pose_from_slice("hand_pose", hand_pose)?;
        let object = pose_from_slice("object_pose", object_pose)?;
        self.plan_isometry(&hand, &object, ws)
    }

    /// [`plan`](Self::plan) for callers that already hold nalgebra isometries (their rotations
    /// unit quaternions). Errors as [`plan`](Self::plan).
    pub fn plan_isometry(
        &self,
        hand: &Isometry3<f64>,
        object: &Isometry3<f64>,
        ws: &mut Workspace,
    ) -> Result<Grasp, QueryError> {
        let encoding = self
            .model
            .orientation_encoding()
            .ok_or(QueryError::NoOrientationEncoding)?;
        self.check_workspace(ws)?;
        check_isometry("hand_pose", hand)?;
        check_isometry("object_pose", object)?;
        let relative = object.inv_mul(hand);
        // Each position within the bound still leaves an offset of up to twice it.
        check_isometry("hand-object offset", &relative)?;
        let mut query = [0.0f64; 9];
        let t = relative.translation.vector;
        query[..3].copy_from_slice(&[t.x, t.y, t.z]);
        encoding.encode(&relative.rotation, &mut query[3..])?;
        let plan = self.plan_checked(&query[..self.dq], ws);
        let planned = if plan.projected {
            self.decode_query_star(encoding, ws)?
        } else {
            relative
        };
        let (placed, check) = match self.geometry.as_ref() {
            None => (planned, None),
            Some(geometry) => {
                let (placed, outcome) = self.check_and_fall_back(geometry, encoding, planned, &plan, ws)?;
                (placed, Some(outcome))
            }
        };
        let grasp = Grasp {
            hand_pose: pose_to_array(&(object * placed)),
            plan,
            check,
        };
        check_result(&grasp.plan, ws)?;
        if !grasp.hand_pose.iter().all(|x| x.is_finite()) {
            return Err(QueryError::NonFiniteResult { field: "hand_pose" });
        }
        if let Some(c) = &grasp.check {
            if !(c.clearance.is_finite() && c.backoff.is_finite()) {
                return Err(QueryError::NonFiniteResult { field: "clearance" });
            }
        }
        Ok(grasp)
    }

    /// The palm pose (object frame) of the query in `ws.q_star`.
    #[inline]
    fn decode_query_star(
        &self,
        encoding: OrientationEncoding,
        ws: &Workspace,
    ) -> Result<Isometry3<f64>, QueryError> {
        let qs = &ws.q_star;
        let rotation = encoding.decode_lenient(&qs[3..])?;
        Ok(Isometry3::from_parts(
            Translation3::from(Vector3::new(qs[0], qs[1], qs[2])),
            rotation,
        ))
    }

    /// Plans from a query already in the model's query dimensions (object frame, encoded
    /// orientation, physical units, not normalized). The projected query is in `ws.query_star()`,
    /// the joints in `ws.joints()` and `ws.joints_cov()`.
    ///
    /// Errors: [`QueryError::Length`], [`QueryError::NonFinite`], [`QueryError::OutOfRange`] for
    /// a value beyond [`MAX_QUERY`] in magnitude, [`QueryError::WorkspaceMismatch`];
    /// [`QueryError::NonFiniteResult`] instead of a plan with a non-finite number in it.
    #[inline]
    pub fn plan_query(&self, query: &[f64], ws: &mut Workspace) -> Result<QueryPlan, QueryError> {
        self.check_workspace(ws)?;
        self.check_query(query)?;
        let plan = self.plan_checked(query, ws);
        check_result(&plan, ws)?;
        Ok(plan)
    }

    /// The Mahalanobis distances (normalized space) of a query in physical units to every
    /// component, written into `out` (`K`). Allocation-free like the query path.
    pub fn mahalanobis_all(
        &self,
        query: &[f64],
        ws: &mut Workspace,
        out: &mut [f64],
    ) -> Result<(), QueryError> {
        self.check_workspace(ws)?;
        self.check_query(query)?;
        if out.len() != self.k {
            return Err(QueryError::Length {
                field: "out",
                expected: self.k,
                found: out.len(),
            });
        }
        self.normalize_query(query, &mut ws.q);
        self.mahalanobis_sq::<false>(&ws.q, &mut ws.d2, &mut ws.resid);
        for (o, &v) in out.iter_mut().zip(ws.d2.as_flattened()) {
            *o = v.sqrt();
        }
        Ok(())
    }

    #[inline]
    fn check_workspace(&self, ws: &Workspace) -> Result<(), QueryError> {
        let geometry_fits = match (&self.geometry, &ws.check) {
            (Some(g), Some(c)) => c.fits(g),
            (None, _) => true,
            (Some(_), None) => false,
        };
        if ws.k != self.k || ws.dq != self.dq || ws.dout != self.dout || !geometry_fits {
            return Err(QueryError::WorkspaceMismatch {
                ws_k: ws.k,
                ws_q: ws.dq,
                ws_o: ws.dout,
            });
        }
        Ok(())
    }

    #[inline]
    fn check_query(&self, query: &[f64]) -> Result<(), QueryError> {
        if query.len() != self.dq {
            return Err(QueryError::Length {
                field: "query",
                expected: self.dq,
                found: query.len(),
            });
        }
        if !query.iter().all(|x| x.is_finite()) {
            return Err(QueryError::NonFinite { field: "query" });
        }
        if let Some(&value) = query.iter().find(|x| x.abs() > MAX_QUERY) {
            return Err(QueryError::OutOfRange {
                field: "query",
                value,
                bound: MAX_QUERY,
            });
        }
        Ok(())
    }

    #[inline(always)]
    fn normalize_query(&self, query: &[f64], q: &mut [f64]) {
        for ((qi, &x), (&m, &s)) in q
            .iter_mut()
            .zip(query)
            .zip(self.q_shift.iter().zip(&self.q_scale))
        {
            *qi = (x - m) / s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{random_plain_model, random_pose_model};
    use nalgebra::{Quaternion, UnitQuaternion};
    use proptest::prelude::*;

    fn planner(k: usize, enc: OrientationEncoding, seed: u64) -> Planner {
        Planner::new(random_pose_model(k, enc, 2, seed)).unwrap()
    }

    #[test]
    fn inside_query_is_not_moved() {
        let p = planner(4, OrientationEncoding::Rot6, 11);
        let mut ws = Workspace::new(&p);
        let norm = p.model().normalization();
        // The mean of component 2, in physical units, is at distance 0 of it.
        let mu = p.model().mean(2);
        let q: Vec<f64> = (0..9).map(|i| mu[i] * norm.scale[i] + norm.mean[i]).collect();
        let plan = p.plan_query(&q, &mut ws).unwrap();
        assert!(!plan.projected);
        assert_eq!(plan.nearest_component, 2);
        assert!(plan.mahalanobis < 1e-6);
        assert_eq!(ws.query_star(), &q[..]);
    }

    #[test]
    fn bad_queries_are_errors_not_panics() {
        let p = planner(3, OrientationEncoding::Euler, 2);
        let mut ws = Workspace::new(&p);
        let ident = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        assert!(matches!(
            p.plan_query(&[0.0; 5], &mut ws),
            Err(QueryError::Length { .. })
        ));
        assert!(matches!(
            p.plan_query(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0], &mut ws),
            Err(QueryError::NonFinite { .. })
        ));
        let nan_pose = [0.0, f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 1.0];
        assert!(matches!(
            p.plan(&nan_pose, &ident, &mut ws),
            Err(QueryError::NonFinite { field: "hand_pose" })
        ));
        let long = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5];
        assert!(matches!(
            p.plan(&ident, &long, &mut ws),
            Err(QueryError::NonUnitQuaternion {
                field: "object_pose",
                ..
            })
        ));
        let other = planner(5, OrientationEncoding::Euler, 2);
        let mut ws_other = Workspace::new(&other);
        assert!(matches!(
            p.plan(&ident, &ident, &mut ws_other),
            Err(QueryError::WorkspaceMismatch { .. })
        ));
        let plain = Planner::new(random_plain_model(3, 4, 1, 1)).unwrap();
        let mut ws_plain = Workspace::new(&plain);
        assert!(matches!(
            plain.plan(&ident, &ident, &mut ws_plain),
            Err(QueryError::NoOrientationEncoding)
        ));
        // Huge but finite queries are refused; at the bound they plan.
        assert!(matches!(
            p.plan_query(&[1e300, -1e300, 1e300, 0.0, 0.0, 0.0], &mut ws),
            Err(QueryError::OutOfRange { field: "query", .. })
        ));
        let plan = p
            .plan_query(&[MAX_QUERY, -MAX_QUERY, MAX_QUERY, 0.0, 0.0, 0.0], &mut ws)
            .unwrap();
        assert!(plan.projected);
        assert!(ws.joints().iter().all(|v| v.is_finite()));
        assert!(Planner::with_config(
            random_plain_model(2, 2, 1, 1),
            PlannerConfig {
                sigma: 0.0,
                ..Default::default()
            }
        )
        .is_err());
    }

    fn arb_pose() -> impl Strategy<Value = [f64; 7]> {
        (
            proptest::array::uniform3(-0.5..0.5f64),
            proptest::array::uniform4(-1.0..1.0f64)
                .prop_filter("nonzero", |q| q.iter().map(|v| v * v).sum::<f64>() > 0.01),
        )
            .prop_map(|(t, q)| {
                let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                [t[0], t[1], t[2], q[0] / n, q[1] / n, q[2] / n, q[3] / n]
            })
    }

    fn iso(p: &[f64; 7]) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(p[0], p[1], p[2]),
            UnitQuaternion::new_normalize(Quaternion::new(p[6], p[3], p[4], p[5])),
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// Moving hand and object together by any rigid transform moves the grasp with them and
        /// leaves the joints unchanged.
        #[test]
        fn rigid_motion_equivariance(hand in arb_pose(), object in arb_pose(), motion in arb_pose(), enc_index in 0usize..3) {
            let enc = OrientationEncoding::ALL[enc_index];
            let p = planner(6, enc, 3);
            let mut ws = Workspace::new(&p);
            let g1 = p.plan(&hand, &object, &mut ws).unwrap();
            let j1 = ws.joints().to_vec();
            let c1 = ws.joints_cov().to_vec();
            let m = iso(&motion);
            let hand2 = pose_to_array(&(m * iso(&hand)));
            let object2 = pose_to_array(&(m * iso(&object)));
            let g2 = p.plan(&hand2, &object2, &mut ws).unwrap();
            prop_assert_eq!(g1.plan.projected, g2.plan.projected);
            prop_assert_eq!(g1.plan.nearest_component, g2.plan.nearest_component);
            prop_assert!((g1.plan.mahalanobis - g2.plan.mahalanobis).abs() < 1e-6 * g1.plan.mahalanobis.max(1.0));
            for (a, b) in j1.iter().zip(ws.joints()) {
                prop_assert!((a - b).abs() < 1e-6 * a.abs().max(1.0));
            }
            for (a, b) in c1.iter().zip(ws.joints_cov()) {
                prop_assert!((a - b).abs() < 1e-6 * a.abs().max(1.0));
            }
            let expected = m * iso(&g1.hand_pose);
            let got = iso(&g2.hand_pose);
            prop_assert!((expected.translation.vector - got.translation.vector).norm() < 1e-9);
            prop_assert!(expected.rotation.angle_to(&got.rotation) < 1e-6);
        }
    }
}
