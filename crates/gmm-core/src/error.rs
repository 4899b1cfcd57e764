//! Error types. Every fallible call in the crate returns one of these; nothing panics on bad input.

use thiserror::Error;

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
    #[error("`normalization.scale[{index}]` must be positive, found {value}")]
    Scale { index: usize, value: f64 },
}

/// Why a single query could not be planned.
///
/// Returned from the query path ([`Planner::plan`](crate::Planner::plan),
/// [`Planner::plan_query`](crate::Planner::plan_query)). These are checked before any arithmetic,
/// so a rejected query costs a few nanoseconds and leaves the workspace usable.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum QueryError {
    /// A pose or query contains NaN or infinity.
    #[error("`{field}` contains a non-finite value")]
    NonFinite { field: &'static str },
    /// A quaternion is far from unit length (see [`QUATERNION_NORM_TOLERANCE`](crate::QUATERNION_NORM_TOLERANCE)).
    #[error("`{field}` quaternion has norm {norm}, expected 1 (x, y, z, w)")]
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
}
