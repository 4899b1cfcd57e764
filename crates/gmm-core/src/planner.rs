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
//! The kernels are compiled twice, for the build target and for AVX2 + FMA, and the planner picks
//! one at construction from what the CPU reports. Results of the two agree to rounding (about
//! 1e-15 relative), and each is bit-for-bit reproducible on its own.

// Lane loops index several arrays in lockstep; `for l in 0..LANES` says that more plainly than zips.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::math::{Pose, Rotation, Vector};

use crate::collision::{CheckWorkspace, HandObjectGeometry};
use crate::encoding::{pose_from_slice, pose_to_array, OrientationEncoding, MAX_POSITION};
use crate::error::{ConfigError, ModelError, PlannerError, QueryError};
use crate::fastmath;
use crate::linalg;
use crate::model::GmmModel;

/// Number of entries of the lower triangle (diagonal included) of an `n × n` matrix.
#[inline]
const fn tri(n: usize) -> usize {
    n * (n + 1) / 2
}

/// The instruction set of the query path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Simd {
    /// Whatever the build target guarantees (SSE2 on x86-64).
    Baseline,
    /// 256-bit vectors and fused multiply-add, detected at run time.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Avx2Fma,
}

impl Simd {
    fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            return Self::Avx2Fma;
        }
        Self::Baseline
    }
}

/// Most tries the geometry check may take per query ([`PlannerConfig::max_attempts`]).
pub const MAX_ATTEMPTS: usize = 16;
/// Most back-off repairs per try ([`PlannerConfig::backoff_steps`]).
pub const MAX_BACKOFF_STEPS: usize = 8;
/// Largest value (m) of the distance settings [`PlannerConfig::max_penetration`],
/// [`PlannerConfig::clearance_horizon`] and [`PlannerConfig::backoff_margin`].
pub const MAX_DISTANCE_SETTING: f64 = 1e6;
/// Largest magnitude of a [`Planner::plan_query`] value, in the model's units (metres and the
/// encoding's numbers for a pose model). Pose queries built by [`Planner::plan`] always stay
/// within it ([`MAX_POSITION`]); a model that loads is checked to plan any query within it
/// without overflow.
pub const MAX_QUERY: f64 = 1e6;

/// Planner settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerConfig {
    /// A query is *valid* (left where it is) when its Mahalanobis distance to some component is at
    /// most `sigma`; otherwise it is projected onto the `sigma`-boundary of the nearest component.
    /// The paper uses 1.
    pub sigma: f64,
    /// Check every planned grasp against the model's hand and object geometry and fall back when
    /// it collides. No effect for a model without geometry. Default `true`.
    pub check_geometry: bool,
    /// Tries per query, `1..=MAX_ATTEMPTS`: the paper's plan, then projections onto the
    /// next-nearest components in Mahalanobis order. Default 4.
    pub max_attempts: usize,
    /// Penetration (m) up to which a placement still counts as collision-free. Default 0.5 mm:
    /// half the evaluator's 1 mm, leaving room for the exported hulls, which may lie up to
    /// about 0.5 mm inside the true shapes (`docs/geometry-format.md`).
    pub max_penetration: f64,
    /// Clearances are measured exactly up to this distance (m) and reported as this value beyond
    /// it; a larger horizon costs more distance queries. Default 5 mm.
    pub clearance_horizon: f64,
    /// Back-off repairs per try, `0..=MAX_BACKOFF_STEPS`: a colliding palm is moved back along
    /// its approach axis (palm −z) by the penetration depth plus `backoff_margin` and checked
    /// again. Default 0.
    pub backoff_steps: usize,
    /// Extra distance (m) of each back-off step. Default 2 mm.
    pub backoff_margin: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            sigma: 1.0,
            check_geometry: true,
            max_attempts: 4,
            max_penetration: 5e-4,
            clearance_horizon: 5e-3,
            backoff_steps: 0,
            backoff_margin: 2e-3,
        }
    }
}

impl PlannerConfig {
    /// The default configuration with the σ `model` was validated with
    /// ([`Metadata::planner_sigma`](crate::model::Metadata::planner_sigma)), else the paper's 1:
    /// what [`Planner::new`] uses.
    pub fn for_model(model: &GmmModel) -> Self {
        Self {
            sigma: model.metadata().planner_sigma.unwrap_or(1.0),
            ..Self::default()
        }
    }

    /// Checks every setting against its documented range.
    ///
    /// Errors: [`ConfigError::OutOfRange`] naming the first setting out of range, with the whole
    /// valid range: `sigma` positive and finite, `max_attempts` an integer from 1 to
    /// [`MAX_ATTEMPTS`], `backoff_steps` from 0 to [`MAX_BACKOFF_STEPS`], the distances from 0 to
    /// [`MAX_DISTANCE_SETTING`] metres.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field: &'static str, range: String, found: String| {
            Err(ConfigError::OutOfRange { field, range, found })
        };
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return bad(
                "sigma",
                "a positive finite number".into(),
                crate::error::num(self.sigma),
            );
        }
        if !(1..=MAX_ATTEMPTS).contains(&self.max_attempts) {
            return bad(
                "max_attempts",
                format!("an integer from 1 to {MAX_ATTEMPTS}"),
                self.max_attempts.to_string(),
            );
        }
        if self.backoff_steps > MAX_BACKOFF_STEPS {
            return bad(
                "backoff_steps",
                format!("an integer from 0 to {MAX_BACKOFF_STEPS}"),
                self.backoff_steps.to_string(),
            );
        }
        for (name, v) in [
            ("max_penetration", self.max_penetration),
            ("clearance_horizon", self.clearance_horizon),
            ("backoff_margin", self.backoff_margin),
        ] {
            if !(v.is_finite() && (0.0..=MAX_DISTANCE_SETTING).contains(&v)) {
                return bad(
                    name,
                    format!("a distance from 0 to {MAX_DISTANCE_SETTING:e} m"),
                    crate::error::num(v),
                );
            }
        }
        Ok(())
    }
}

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

/// What a query plan reports besides the joints (which stay in the [`Workspace`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QueryPlan {
    /// Whether the query was moved onto a component's `sigma`-boundary.
    pub projected: bool,
    /// Index of the component nearest to the query in Mahalanobis distance.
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

/// Scratch memory for one thread's queries. Create it once with [`Workspace::new`] and pass it to
/// every call: the query path then allocates nothing.
#[derive(Debug, Clone)]
pub struct Workspace {
    k: usize,
    dq: usize,
    dout: usize,
    /// Squared Mahalanobis distances, `K` rounded up to a block.
    d2: Vec<Block>,
    /// Per-component accumulator, `K`.
    acc: Vec<Block>,
    /// Per-component exponentials, then GMR weights β, `K`.
    beta: Vec<Block>,
    /// β², `K`.
    beta2: Vec<Block>,
    /// Normalized query, then normalized projected query, `dq`.
    q: Vec<f64>,
    /// Projected query in physical units, `dq`.
    q_star: Vec<f64>,
    /// Predicted joints, physical units, `dout`.
    joints: Vec<f64>,
    /// Predicted joint covariance, physical units, row-major `dout × dout`.
    joints_cov: Vec<f64>,
    /// Lower triangle of the covariance before denormalization, `tri(dout)`.
    cov_tri: Vec<f64>,
    /// The normalized query before projection, `dq` (fallback tries start from it).
    q0: Vec<f64>,
    /// The nearest components in Mahalanobis order and their squared distances (first
    /// `max_attempts` entries are used).
    order: [usize; MAX_ATTEMPTS],
    order_d2: [f64; MAX_ATTEMPTS],
    /// The least-penetrating try so far: joints, covariance and query.
    best_joints: Vec<f64>,
    best_cov: Vec<f64>,
    best_q_star: Vec<f64>,
    /// Geometry scratch, present when the planner checks.
    check: Option<CheckWorkspace>,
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

/// Components are processed in blocks of this many lanes: one or two SIMD registers per
/// accumulator, no scalar remainder loop (the last block is padded with inert components).
const LANES: usize = 8;
/// A padded component sits this far from every query (in whitened units), so that its
/// exponentials underflow to exactly 0 and it is never the nearest.
const PAD_FAR: f64 = 1e100;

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

/// One entry of a block of [`LANES`] components.
type Block = [f64; LANES];

#[cfg(target_arch = "x86_64")]
use crate::avx2;

/// Entry `e` (of `per` entries) of component `c` in a block-major buffer.
#[inline]
fn blocked(buf: &mut [Block], c: usize, e: usize, per: usize) -> &mut f64 {
    &mut buf[(c / LANES) * per + e][c % LANES]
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
        }
        .with_fallback_penalties())
    }

    /// Flags the components whose mean placement (mean pose, mean joints) collides.
    fn with_fallback_penalties(mut self) -> Self {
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

    /// The bounded fallback (issue 7): check the paper's plan; while the placement collides, try
    /// the next-nearest components (projected onto, then regressed), each optionally backed off
    /// along the approach axis. At most `max_attempts · (backoff_steps + 1)` checks; returns the
    /// first collision-free placement, else the least-penetrating one, with its joints in `ws`.
    fn check_and_fall_back(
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
        self.mahalanobis_sq::<false>(&ws.q, &mut ws.d2);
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

    /// The query path proper, on a query known to be finite and of the right length; runs the
    /// kernel compiled for the best instruction set found at construction.
    #[inline]
    fn plan_checked(&self, query: &[f64], ws: &mut Workspace) -> QueryPlan {
        #[cfg(target_arch = "x86_64")]
        if self.simd == Simd::Avx2Fma {
            // SAFETY: `Simd::detect` found AVX2 and FMA on this CPU.
            return unsafe { self.plan_avx2_fma(query, ws) };
        }
        self.plan_kernel::<false>(query, ws)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn plan_avx2_fma(&self, query: &[f64], ws: &mut Workspace) -> QueryPlan {
        self.plan_kernel::<true>(query, ws)
    }

    /// Squared Mahalanobis distances with the best kernel available.
    #[inline(always)]
    fn mahalanobis_sq_fast<const FMA: bool>(&self, q: &[f64], d2: &mut [Block]) {
        #[cfg(target_arch = "x86_64")]
        if FMA {
            // SAFETY: FMA kernels are only instantiated from `plan_avx2_fma`, after detection.
            return unsafe { avx2::mahalanobis_sq(&self.whitening, &self.neg_white_mean, q, d2) };
        }
        self.mahalanobis_sq::<FMA>(q, d2)
    }

    /// GMR mean and covariance with the best kernel available.
    #[inline(always)]
    fn regress_fast<const FMA: bool>(
        &self,
        q: &[f64],
        beta: &[Block],
        beta2: &[Block],
        joints: &mut [f64],
        joints_cov: &mut [f64],
        cov_tri: &mut [f64],
    ) {
        #[cfg(target_arch = "x86_64")]
        if FMA {
            let dout = self.dout;
            // SAFETY: FMA kernels are only instantiated from `plan_avx2_fma`, after detection.
            unsafe {
                avx2::regress(
                    &self.regression,
                    &self.offset,
                    &self.cond_cov,
                    q,
                    beta,
                    beta2,
                    joints,
                    cov_tri,
                )
            };
            for o in 0..dout {
                joints[o] = joints[o] * self.o_scale[o] + self.o_shift[o];
            }
            let mut t = 0;
            for o in 0..dout {
                for p in 0..=o {
                    let v = cov_tri[t] * self.o_scale[o] * self.o_scale[p];
                    joints_cov[o * dout + p] = v;
                    joints_cov[p * dout + o] = v;
                    t += 1;
                }
            }
            return;
        }
        let _ = cov_tri;
        self.regress::<FMA>(q, beta, beta2, joints, joints_cov)
    }

    #[inline(always)]
    fn plan_kernel<const FMA: bool>(&self, query: &[f64], ws: &mut Workspace) -> QueryPlan {
        let Workspace {
            d2,
            acc,
            beta,
            beta2,
            q,
            q0,
            q_star,
            joints,
            joints_cov,
            cov_tri,
            order,
            order_d2,
            ..
        } = ws;
        let dq = self.dq;
        self.normalize_query(query, q);

        // Membership (eq. 6–7) and the nearest component.
        self.mahalanobis_sq_fast::<FMA>(q, d2);
        let (mut nearest, mut best) = (0, f64::INFINITY);
        for (c, &v) in d2.as_flattened()[..self.k].iter().enumerate() {
            if v < best {
                best = v;
                nearest = c;
            }
        }
        if self.n_order > 0 {
            self.record_order(d2, nearest, q, q0, order, order_d2);
        }
        exp_neg_half::<FMA>(beta, d2);
        let membership = block_sum::<FMA>(beta);
        let distance = best.sqrt();
        let sigma = self.config.sigma;

        // Projection (eq. 8–10): on the segment from the component mean to q, at distance sigma.
        let projected = distance > sigma;
        if projected {
            let ratio = sigma / distance;
            let mu = &self.mean_q[nearest * dq..(nearest + 1) * dq];
            for (qi, &m) in q.iter_mut().zip(mu) {
                *qi = m + ratio * (*qi - m);
            }
            self.mahalanobis_sq_fast::<FMA>(q, d2);
            exp_neg_half::<FMA>(beta, d2);
            for ((s, &x), (&m, &sc)) in q_star
                .iter_mut()
                .zip(q.iter())
                .zip(self.q_shift.iter().zip(&self.q_scale))
            {
                *s = x * sc + m;
            }
        } else {
            for (s, &x) in q_star.iter_mut().zip(query) {
                *s = x;
            }
        }

        self.gmr_at::<FMA>(d2, acc, beta, beta2, q, joints, joints_cov, cov_tri);
        QueryPlan {
            projected,
            nearest_component: nearest,
            mahalanobis: distance,
            membership,
        }
    }

    /// GMR at the normalized query `q`, with `beta` holding `exp(−½ d_k²)` at `q` and `d2` the
    /// squared distances.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn gmr_at<const FMA: bool>(
        &self,
        d2: &[Block],
        acc: &mut [Block],
        beta: &mut [Block],
        beta2: &mut [Block],
        q: &[f64],
        joints: &mut [f64],
        joints_cov: &mut [f64],
        cov_tri: &mut [f64],
    ) {
        // GMR weights (eq. 16): β_k ∝ p_k N(q*; μ_q,k, Σ_qq,k) = weight_k · exp(−½ d_k²) up to a
        // common factor; `beta` holds exp(−½ d_k²) at q*.
        let mut total = weigh::<FMA>(beta, &self.weight);
        if total.is_nan() || total <= 1e-280 {
            // Every term underflowed (only far beyond sigma = 37): log-sum-exp,
            // β_k = exp(l_k − m) / Σ_j exp(l_j − m), l_k = log weight_k − ½ d_k², m = max_k l_k.
            let mut max_l = f64::NEG_INFINITY;
            for (a, (lw, v)) in acc.iter_mut().zip(self.log_weight.iter().zip(d2.iter())) {
                for l in 0..LANES {
                    a[l] = lw[l] - 0.5 * v[l];
                    max_l = max_l.max(a[l]);
                }
            }
            for (e, a) in beta.iter_mut().zip(acc.iter()) {
                for l in 0..LANES {
                    e[l] = fastmath::exp::<false>(a[l] - max_l);
                }
            }
            total = fastmath::sum(beta.as_flattened());
        }
        normalize::<FMA>(beta, beta2, 1.0 / total);

        self.regress_fast::<FMA>(q, beta, beta2, joints, joints_cov, cov_tri);
    }

    /// Fallback try: the query (kept normalized in `ws.q0`) projected onto the `sigma`-boundary
    /// of component `c` (squared distance `d2c`), or onto its mean when it is already inside,
    /// then regressed. Writes `ws.q_star`, `ws.joints` and `ws.joints_cov`.
    #[inline]
    fn plan_component(&self, c: usize, d2c: f64, ws: &mut Workspace) {
        #[cfg(target_arch = "x86_64")]
        if self.simd == Simd::Avx2Fma {
            // SAFETY: `Simd::detect` found AVX2 and FMA on this CPU.
            return unsafe { self.plan_component_avx2_fma(c, d2c, ws) };
        }
        self.plan_component_kernel::<false>(c, d2c, ws)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn plan_component_avx2_fma(&self, c: usize, d2c: f64, ws: &mut Workspace) {
        self.plan_component_kernel::<true>(c, d2c, ws)
    }

    #[inline(always)]
    fn plan_component_kernel<const FMA: bool>(&self, c: usize, d2c: f64, ws: &mut Workspace) {
        let Workspace {
            d2,
            acc,
            beta,
            beta2,
            q,
            q0,
            q_star,
            joints,
            joints_cov,
            cov_tri,
            ..
        } = ws;
        let dq = self.dq;
        let mu = &self.mean_q[c * dq..(c + 1) * dq];
        let distance = d2c.sqrt();
        // Inside the sigma-ball already (only possible when try 1 kept the query): the mean.
        let ratio = if distance > self.config.sigma {
            self.config.sigma / distance
        } else {
            0.0
        };
        for ((qi, &x), &m) in q.iter_mut().zip(q0.iter()).zip(mu) {
            *qi = m + ratio * (x - m);
        }
        self.mahalanobis_sq_fast::<FMA>(q, d2);
        exp_neg_half::<FMA>(beta, d2);
        for ((s, &x), (&m, &sc)) in q_star
            .iter_mut()
            .zip(q.iter())
            .zip(self.q_shift.iter().zip(&self.q_scale))
        {
            *s = x * sc + m;
        }
        self.gmr_at::<FMA>(d2, acc, beta, beta2, q, joints, joints_cov, cov_tri);
    }

    /// Records the tries' components: the nearest first (the paper's plan), then the next-nearest
    /// in Mahalanobis order among components whose own mean placement is collision-free, then
    /// (only to fill the tries) the others; insertion into a sorted array of at most
    /// [`MAX_ATTEMPTS`]. Keeps the normalized query for the fallback tries.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn record_order(
        &self,
        d2: &[Block],
        nearest: usize,
        q: &[f64],
        q0: &mut [f64],
        order: &mut [usize; MAX_ATTEMPTS],
        order_d2: &mut [f64; MAX_ATTEMPTS],
    ) {
        let m = self.n_order;
        let d = d2.as_flattened();
        order[0] = nearest;
        order_d2[0] = d[nearest];
        if m < 2 {
            // No fallback tries: nothing else is read, and slot 0 must stay the nearest.
            return;
        }
        q0.copy_from_slice(q);
        let mut key = [f64::INFINITY; MAX_ATTEMPTS];
        for (c, (&v, &penalty)) in d[..self.k].iter().zip(&self.fallback_penalty).enumerate() {
            let kv = v + penalty;
            if c == nearest || kv >= key[m - 1] {
                continue;
            }
            let mut i = m - 1;
            while i > 1 && key[i - 1] > kv {
                key[i] = key[i - 1];
                order_d2[i] = order_d2[i - 1];
                order[i] = order[i - 1];
                i -= 1;
            }
            key[i] = kv;
            order_d2[i] = v;
            order[i] = c;
        }
    }

    /// Squared Mahalanobis distance of the normalized query `q` to every component,
    /// `d_k² = |W_k q − W_k μ_k|²`, one block of components at a time.
    #[inline(always)]
    fn mahalanobis_sq<const FMA: bool>(&self, q: &[f64], d2: &mut [Block]) {
        let dq = self.dq;
        let blocks = self
            .whitening
            .chunks_exact(tri(dq))
            .zip(self.neg_white_mean.chunks_exact(dq));
        for (out, (w, m)) in d2.iter_mut().zip(blocks) {
            let mut sum = [0.0f64; LANES];
            let mut rows = w.iter();
            for (i, shift) in m.iter().enumerate() {
                let mut acc = *shift;
                for (&qj, row) in q[..=i].iter().zip(&mut rows) {
                    for l in 0..LANES {
                        acc[l] = fastmath::fmadd::<FMA>(row[l], qj, acc[l]);
                    }
                }
                for l in 0..LANES {
                    sum[l] = fastmath::fmadd::<FMA>(acc[l], acc[l], sum[l]);
                }
            }
            *out = sum;
        }
    }

    /// GMR mean (eq. 12, 14) `Σ_k β_k (c_k + A_k q*)` and covariance (eq. 13, 15)
    /// `Σ_k β_k² Σ̂_θθ,k`, denormalized into `joints` and `joints_cov`.
    #[inline(always)]
    fn regress<const FMA: bool>(
        &self,
        q: &[f64],
        beta: &[Block],
        beta2: &[Block],
        joints: &mut [f64],
        joints_cov: &mut [f64],
    ) {
        let (dq, dout) = (self.dq, self.dout);
        for o in 0..dout {
            let mut lanes = [0.0f64; LANES];
            let blocks = self
                .regression
                .chunks_exact(dout * dq)
                .zip(self.offset.chunks_exact(dout))
                .zip(beta);
            for ((a, c), b) in blocks {
                let mut acc = c[o];
                for (&qj, row) in q.iter().zip(&a[o * dq..(o + 1) * dq]) {
                    for l in 0..LANES {
                        acc[l] = fastmath::fmadd::<FMA>(row[l], qj, acc[l]);
                    }
                }
                for l in 0..LANES {
                    lanes[l] = fastmath::fmadd::<FMA>(b[l], acc[l], lanes[l]);
                }
            }
            joints[o] = fastmath::sum(&lanes) * self.o_scale[o] + self.o_shift[o];
        }
        let to = tri(dout);
        let mut t = 0;
        for o in 0..dout {
            for p in 0..=o {
                let mut lanes = [0.0f64; LANES];
                for (s, b2) in self.cond_cov.chunks_exact(to).zip(beta2) {
                    let sv = &s[t];
                    for l in 0..LANES {
                        lanes[l] = fastmath::fmadd::<FMA>(b2[l], sv[l], lanes[l]);
                    }
                }
                let v = fastmath::sum(&lanes) * self.o_scale[o] * self.o_scale[p];
                joints_cov[o * dout + p] = v;
                joints_cov[p * dout + o] = v;
                t += 1;
            }
        }
    }
}

/// `e = exp(−½ d²)` lane by lane (membership terms, eq. 7).
#[inline(always)]
fn exp_neg_half<const FMA: bool>(e: &mut [Block], d2: &[Block]) {
    #[cfg(target_arch = "x86_64")]
    if FMA {
        // SAFETY: FMA kernels are only instantiated from `plan_avx2_fma`, after detection.
        return unsafe { avx2::exp_neg_half(e, d2) };
    }
    for (eb, db) in e.iter_mut().zip(d2) {
        for l in 0..LANES {
            eb[l] = fastmath::exp::<FMA>(-0.5 * db[l]);
        }
    }
}

/// `Σ` of all lanes.
#[inline(always)]
fn block_sum<const FMA: bool>(v: &[Block]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if FMA {
        // SAFETY: FMA kernels are only instantiated from `plan_avx2_fma`, after detection.
        return unsafe { avx2::sum(v) };
    }
    fastmath::sum(v.as_flattened())
}

/// `β_k ← β_k w_k`, returning `Σ_k β_k`.
#[inline(always)]
fn weigh<const FMA: bool>(beta: &mut [Block], weight: &[Block]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if FMA {
        // SAFETY: FMA kernels are only instantiated from `plan_avx2_fma`, after detection.
        return unsafe { avx2::weigh(beta, weight) };
    }
    for (b, w) in beta.iter_mut().zip(weight) {
        for l in 0..LANES {
            b[l] *= w[l];
        }
    }
    fastmath::sum(beta.as_flattened())
}

/// `β_k ← β_k · scale`, `β²_k ← β_k²`.
#[inline(always)]
fn normalize<const FMA: bool>(beta: &mut [Block], beta2: &mut [Block], scale: f64) {
    #[cfg(target_arch = "x86_64")]
    if FMA {
        // SAFETY: FMA kernels are only instantiated from `plan_avx2_fma`, after detection.
        return unsafe { avx2::normalize(beta, beta2, scale) };
    }
    for (b, b2) in beta.iter_mut().zip(beta2.iter_mut()) {
        for l in 0..LANES {
            b[l] *= scale;
            b2[l] = b[l] * b[l];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{random_plain_model, random_pose_model, SplitMix64};
    use nalgebra::{Quaternion, UnitQuaternion};
    use proptest::prelude::*;

    fn planner(k: usize, enc: OrientationEncoding, seed: u64) -> Planner {
        Planner::new(random_pose_model(k, enc, 2, seed)).unwrap()
    }

    /// Squared Mahalanobis distance computed the slow way: solve Σ x = (q − μ) by Gaussian
    /// elimination and take (q − μ)ᵀ x.
    fn naive_mahalanobis(model: &GmmModel, c: usize, qn: &[f64]) -> f64 {
        let qd = model.query_dims();
        let d = model.n_dims();
        let n = qd.len();
        let cov = model.covariance(c);
        let mu = model.mean(c);
        let mut a: Vec<Vec<f64>> = (0..n)
            .map(|i| (0..n).map(|j| cov[qd[i] * d + qd[j]]).collect())
            .collect();
        let r: Vec<f64> = (0..n).map(|i| qn[i] - mu[qd[i]]).collect();
        let mut b = r.clone();
        for col in 0..n {
            let piv = (col..n)
                .max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))
                .unwrap();
            a.swap(col, piv);
            b.swap(col, piv);
            for row in col + 1..n {
                let f = a[row][col] / a[col][col];
                for j in col..n {
                    a[row][j] -= f * a[col][j];
                }
                b[row] -= f * b[col];
            }
        }
        let mut x = vec![0.0; n];
        for i in (0..n).rev() {
            let s: f64 = (i + 1..n).map(|j| a[i][j] * x[j]).sum();
            x[i] = (b[i] - s) / a[i][i];
        }
        r.iter().zip(&x).map(|(u, v)| u * v).sum()
    }

    #[test]
    fn mahalanobis_matches_direct_solve() {
        let p = planner(6, OrientationEncoding::AxisAngle, 5);
        let mut ws = Workspace::new(&p);
        let mut rng = SplitMix64::new(7);
        let mut out = vec![0.0; 6];
        for _ in 0..20 {
            let q: Vec<f64> = (0..7).map(|_| 0.3 * rng.normal()).collect();
            p.mahalanobis_all(&q, &mut ws, &mut out).unwrap();
            let norm = p.model().normalization();
            let qn: Vec<f64> = (0..7).map(|i| (q[i] - norm.mean[i]) / norm.scale[i]).collect();
            for c in 0..6 {
                let direct = naive_mahalanobis(p.model(), c, &qn).sqrt();
                assert!(
                    (out[c] - direct).abs() < 1e-9 * direct.max(1.0),
                    "{} vs {}",
                    out[c],
                    direct
                );
            }
        }
    }

    #[test]
    fn simd_and_baseline_kernels_agree() {
        for enc in OrientationEncoding::ALL {
            let fast = Planner::new(random_pose_model(21, enc, 3, 8)).unwrap();
            let mut slow = fast.clone();
            slow.simd = Simd::Baseline;
            let (mut w1, mut w2) = (Workspace::new(&fast), Workspace::new(&slow));
            let mut rng = SplitMix64::new(1);
            for _ in 0..200 {
                let q: Vec<f64> = (0..fast.n_query()).map(|_| rng.normal()).collect();
                let a = fast.plan_query(&q, &mut w1).unwrap();
                let b = slow.plan_query(&q, &mut w2).unwrap();
                assert_eq!(a.nearest_component, b.nearest_component);
                assert_eq!(a.projected, b.projected);
                assert!((a.membership - b.membership).abs() <= 1e-12 * a.membership.max(1e-300));
                for (x, y) in w1
                    .joints()
                    .iter()
                    .chain(w1.joints_cov())
                    .zip(w2.joints().iter().chain(w2.joints_cov()))
                {
                    assert!((x - y).abs() <= 1e-11 * x.abs().max(1.0), "{x} vs {y}");
                }
            }
        }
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

        /// A projected point lies on the σ-boundary of its component, on the segment from the
        /// query to the component's mean.
        #[test]
        fn projection_lands_on_sigma_boundary(seed in 0u64..1000, sigma in 0.3..3.0f64, scale in 0.5..20.0f64) {
            let model = random_plain_model(5, 4, 2, seed);
            let p = Planner::with_config(model, PlannerConfig { sigma, ..Default::default() }).unwrap();
            let mut ws = Workspace::new(&p);
            let mut rng = SplitMix64::new(seed ^ 0xABCD);
            let q: Vec<f64> = (0..4).map(|_| scale * rng.normal()).collect();
            let plan = p.plan_query(&q, &mut ws).unwrap();
            let q_star = ws.query_star().to_vec();
            let mut d = vec![0.0; 5];
            p.mahalanobis_all(&q_star, &mut ws, &mut d).unwrap();
            if plan.projected {
                prop_assert!(plan.mahalanobis > sigma);
                prop_assert!((d[plan.nearest_component] - sigma).abs() < 1e-9 * sigma.max(1.0));
                // On the segment: q* − μ = t (q − μ) with the same t in every coordinate, 0 < t < 1.
                let norm = p.model().normalization();
                let mu = p.model().mean(plan.nearest_component);
                let phys_mu: Vec<f64> = (0..4).map(|i| mu[i] * norm.scale[i] + norm.mean[i]).collect();
                let t = sigma / plan.mahalanobis;
                for i in 0..4 {
                    let expect = phys_mu[i] + t * (q[i] - phys_mu[i]);
                    prop_assert!((q_star[i] - expect).abs() < 1e-9 * (1.0 + q[i].abs()));
                }
            } else {
                prop_assert!(plan.mahalanobis <= sigma);
                prop_assert_eq!(&q_star, &q);
            }
            let min = d.iter().cloned().fold(f64::INFINITY, f64::min);
            prop_assert!(min <= sigma * (1.0 + 1e-9));
        }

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
