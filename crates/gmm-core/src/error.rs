//! Error types. Every fallible call in the crate returns one of these; nothing panics on bad input.

use thiserror::Error;

/// A number for a message: plain decimals for ordinary magnitudes, scientific notation for huge
/// and tiny ones (`1e308`, not 309 digits), so that every message stays one readable line.
pub(crate) fn num(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || !a.is_finite() || (1e-4..1e6).contains(&a) {
        v.to_string()
    } else {
        format!("{v:e}")
    }
}

/// Why a model could not be built, loaded or saved.
///
/// Returned by [`GmmModel::new`](crate::GmmModel::new), [`GmmModel::from_json`](crate::GmmModel::from_json),
/// [`GmmModel::load`](crate::GmmModel::load), [`GmmModel::save`](crate::GmmModel::save) and
/// [`Planner::new`](crate::Planner::new). The message always names the offending field.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The file could not be read or written.
    #[error("cannot access model file {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The text is not JSON, or a field has the wrong JSON type (NaN and infinity are written as
    /// `null` by most JSON writers and end up here too).
    #[error("model JSON is malformed at `{field}`: {message}")]
    Json { field: String, message: String },
    /// The file was written by a newer, incompatible schema.
    #[error("unsupported model schema_version {found} (this build reads version {supported})")]
    UnsupportedSchema { found: u32, supported: u32 },
    /// An array does not have the length the other fields imply.
    #[error("`{field}` has the wrong shape: expected {expected}, found {found}")]
    Shape {
        field: String,
        expected: String,
        found: String,
    },
    /// A number is NaN or infinite.
    #[error("`{field}{index}` is not finite (NaN or infinity)")]
    NonFinite { field: String, index: String },
    /// The mixture weights are negative, zero everywhere, or do not sum to one.
    #[error("`priors` are invalid: {reason}")]
    Priors { reason: String },
    /// A covariance is not symmetric or not positive definite.
    #[error("`covariances[{component}]` is not symmetric positive definite: {reason}")]
    Covariance { component: usize, reason: String },
    /// The query and output dimension lists are out of range, overlap, or do not fit the encoding.
    #[error("`{field}` is invalid: {reason}")]
    Dims { field: String, reason: String },
    /// The geometry section (hand chain, hulls, object) is inconsistent
    /// (`docs/geometry-format.md`, "Validation").
    #[error("`{field}` is invalid: {reason}")]
    Geometry { field: String, reason: String },
    /// A per-dimension normalization scale is zero or negative.
    #[error("`normalization.scale[{index}]` must be positive, found {}", num(*.value))]
    Scale { index: usize, value: f64 },
    /// A finite number is too large or too small to plan with: a normalization scale outside
    /// [`MIN_SCALE`](crate::model::MIN_SCALE)`..=`[`MAX_SCALE`](crate::model::MAX_SCALE), a
    /// normalization mean or a component mean beyond [`MAX_MEAN`](crate::model::MAX_MEAN) in
    /// magnitude, or a geometry length beyond [`MAX_POSITION`](crate::MAX_POSITION).
    #[error("`{field}{index}` = {} is outside the supported range {range}", num(*.value))]
    OutOfRange {
        field: String,
        index: String,
        value: f64,
        range: String,
    },
    /// A quantity the planner precomputes from a component (inverse Cholesky factor,
    /// log-determinant, regression matrix, conditional covariance, log-weight) is not finite, or
    /// a query within the documented bounds would overflow it.
    #[error("`{field}` cannot be planned with: {reason}")]
    Unplannable { field: String, reason: String },
    /// The file or text is larger than [`MAX_MODEL_BYTES`](crate::model::MAX_MODEL_BYTES); checked
    /// before it is read.
    #[error("model is {size} bytes, more than the limit of {limit} bytes")]
    TooLarge { size: u64, limit: u64 },
}

/// Why a [`PlannerConfig`](crate::PlannerConfig) is refused: a setting out of its documented
/// range. Returned by [`PlannerConfig::validate`](crate::PlannerConfig::validate) and
/// [`Planner::with_config`](crate::Planner::with_config); the model is not at fault.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// `field` is outside `range` (the message states the whole valid range).
    #[error("planner setting `{field}` must be {range}, found {found}")]
    OutOfRange {
        field: &'static str,
        range: String,
        found: String,
    },
}

/// Why a planner could not be built: the model or the settings.
///
/// Returned by [`Planner::with_config`](crate::Planner::with_config).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PlannerError {
    /// The model cannot be planned with (its geometry does not compile, a query block is not
    /// positive definite).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A setting is out of range.
    #[error(transparent)]
    Config(#[from] ConfigError),
}

/// Why a single query could not be planned.
///
/// Returned from the query path ([`Planner::plan`](crate::Planner::plan),
/// [`Planner::plan_query`](crate::Planner::plan_query)) and by
/// [`OrientationEncoding::decode`](crate::OrientationEncoding::decode). Inputs are checked before
/// any arithmetic, so a rejected query costs a few nanoseconds and leaves the workspace usable;
/// [`QueryError::NonFiniteResult`] is the one check made after it.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum QueryError {
    /// A pose or query contains NaN or infinity.
    #[error("`{field}` contains a non-finite value")]
    NonFinite { field: &'static str },
    /// A quaternion is far from unit length (see [`QUATERNION_NORM_TOLERANCE`](crate::QUATERNION_NORM_TOLERANCE)).
    #[error("`{field}` quaternion has norm {}, expected 1 (x, y, z, w)", num(*.norm))]
    NonUnitQuaternion { field: &'static str, norm: f64 },
    /// A slice has the wrong length.
    #[error("`{field}` has length {found}, expected {expected}")]
    Length {
        field: &'static str,
        expected: usize,
        found: usize,
    },
    /// The workspace was made for a planner of other dimensions.
    #[error("workspace was created for another planner (K={ws_k}, query dims {ws_q}, outputs {ws_o}); create one with Workspace::new(&planner)")]
    WorkspaceMismatch { ws_k: usize, ws_q: usize, ws_o: usize },
    /// `plan` needs a model whose query is a hand pose; this one is a plain-vector model.
    #[error("this model has no orientation encoding (a plain-vector model): use plan_query")]
    NoOrientationEncoding,
    /// A geometry query on a planner that does not check geometry (the model has none, or the
    /// config turned the check off).
    #[error("this planner has no geometry: the model carries none or check_geometry is off")]
    NoGeometry,
    /// The projection threshold sigma must be positive and finite.
    #[error("sigma must be positive and finite, found {0}")]
    Sigma(f64),
    /// A control loop's rate and duration must be positive and finite, and their product at most
    /// the tick limit ([`run_control_loop`](crate::control_loop::run_control_loop)).
    #[error("control loop needs a positive finite rate and duration with at most {max_ticks} ticks, found {rate_hz} Hz for {seconds} s")]
    LoopSettings {
        rate_hz: f64,
        seconds: f64,
        max_ticks: usize,
    },
    /// A finite number beyond the documented bound of `field`: a pose position or the hand-object
    /// offset beyond [`MAX_POSITION`](crate::MAX_POSITION) metres, a
    /// [`plan_query`](crate::Planner::plan_query) value beyond
    /// [`MAX_QUERY`](crate::MAX_QUERY) in the model's units.
    #[error("`{field}` has a value {} beyond the supported magnitude {}", num(*.value), num(*.bound))]
    OutOfRange {
        field: &'static str,
        value: f64,
        bound: f64,
    },
    /// An encoded orientation that names no rotation: rot6 columns that are zero or parallel
    /// (within [`ROT6_PARALLEL_TOLERANCE`](crate::encoding::ROT6_PARALLEL_TOLERANCE)).
    #[error("`{field}` does not encode a rotation: {reason}")]
    DegenerateOrientation {
        field: &'static str,
        reason: &'static str,
    },
    /// The plan produced a non-finite `field` (a safety net: inputs within the documented bounds
    /// on a model that loaded never get here). No grasp is reported.
    #[error("the plan's `{field}` is not finite; no grasp is reported")]
    NonFiniteResult { field: &'static str },
}
