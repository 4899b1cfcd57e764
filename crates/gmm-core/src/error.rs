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
        /// The path of the file.
        path: String,
        /// What the operating system reported.
        #[source]
        source: std::io::Error,
    },
    /// The text is not JSON, or a field has the wrong JSON type (NaN and infinity are written as
    /// `null` by most JSON writers and end up here too).
    #[error("model JSON is malformed at `{field}`: {message}")]
    Json {
        /// Path of the malformed field, e.g. `means[2]`.
        field: String,
        /// The JSON parser's message.
        message: String,
    },
    /// The file was written by a newer, incompatible schema.
    #[error(
        "unsupported model schema_version {found} (this build reads version {supported}); refit \
         the dataset with `graspgmm fit`"
    )]
    UnsupportedSchema {
        /// The file's `schema_version`.
        found: u32,
        /// The version this build reads ([`SCHEMA_VERSION`](crate::SCHEMA_VERSION)).
        supported: u32,
    },
    /// An array does not have the length the other fields imply.
    #[error("`{field}` has the wrong shape: expected {expected}, found {found}")]
    Shape {
        /// The array.
        field: String,
        /// The shape the other fields imply.
        expected: String,
        /// The shape found.
        found: String,
    },
    /// A number is NaN or infinite.
    #[error("`{field}{index}` is not finite (NaN or infinity)")]
    NonFinite {
        /// The array.
        field: String,
        /// Index of the entry within it, e.g. `[3][1]`.
        index: String,
    },
    /// The mixture weights are negative, zero everywhere, or do not sum to one.
    #[error("`priors` are invalid: {reason}")]
    Priors {
        /// What is wrong with them.
        reason: String,
    },
    /// A covariance is not symmetric or not positive definite.
    #[error("`covariances[{component}]` is not symmetric positive definite: {reason}")]
    Covariance {
        /// Index of the component.
        component: usize,
        /// What failed: asymmetry or the Cholesky factorization.
        reason: String,
    },
    /// The query and output dimension lists are out of range, overlap, or do not fit the encoding.
    #[error("`{field}` is invalid: {reason}")]
    Dims {
        /// The field at fault.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The geometry section (hand chain, hulls, object) is inconsistent
    /// (`docs/geometry-format.md`, "Validation").
    #[error("`{field}` is invalid: {reason}")]
    Geometry {
        /// Path of the field, e.g. `geometry.hand.joints[2].parent`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A per-dimension normalization scale is zero or negative.
    #[error("`normalization.scale[{index}]` must be positive, found {}", num(*.value))]
    Scale {
        /// The dimension.
        index: usize,
        /// The scale found.
        value: f64,
    },
    /// A finite number is too large or too small to plan with: a normalization scale outside
    /// [`MIN_SCALE`](crate::model::MIN_SCALE)`..=`[`MAX_SCALE`](crate::model::MAX_SCALE), a
    /// normalization mean or a component mean beyond [`MAX_MEAN`](crate::model::MAX_MEAN) in
    /// magnitude, or a geometry length beyond [`MAX_POSITION`](crate::MAX_POSITION).
    #[error("`{field}{index}` = {} is outside the supported range {range}", num(*.value))]
    OutOfRange {
        /// The array or field.
        field: String,
        /// Index of the entry within it (empty for a single number).
        index: String,
        /// The number found.
        value: f64,
        /// The supported range.
        range: String,
    },
    /// A quantity the planner precomputes from a component (inverse Cholesky factor,
    /// log-determinant, regression matrix, conditional covariance, log-weight) is not finite, or
    /// a query within the documented bounds would overflow it.
    #[error("`{field}` cannot be planned with: {reason}")]
    Unplannable {
        /// The model field the quantity comes from.
        field: String,
        /// Which quantity, and why.
        reason: String,
    },
    /// The file or text is larger than [`MAX_MODEL_BYTES`](crate::model::MAX_MODEL_BYTES); checked
    /// before it is read.
    #[error("model is {size} bytes, more than the limit of {limit} bytes")]
    TooLarge {
        /// Size of the file or text, in bytes.
        size: u64,
        /// [`MAX_MODEL_BYTES`](crate::model::MAX_MODEL_BYTES).
        limit: u64,
    },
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
        /// The setting, e.g. `max_attempts`.
        field: &'static str,
        /// Its whole valid range.
        range: String,
        /// The value given.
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
    NonFinite {
        /// The argument.
        field: &'static str,
    },
    /// A quaternion is far from unit length (see [`QUATERNION_NORM_TOLERANCE`](crate::QUATERNION_NORM_TOLERANCE)).
    #[error("`{field}` quaternion has norm {}, expected 1 (x, y, z, w)", num(*.norm))]
    NonUnitQuaternion {
        /// The pose argument.
        field: &'static str,
        /// The quaternion's norm.
        norm: f64,
    },
    /// A slice has the wrong length.
    #[error("`{field}` has length {found}, expected {expected}")]
    Length {
        /// The argument.
        field: &'static str,
        /// The length it must have.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// The workspace was made for a planner of other dimensions.
    #[error("workspace was created for another planner (K={ws_k}, query dims {ws_q}, outputs {ws_o}); create one with Workspace::new(&planner)")]
    WorkspaceMismatch {
        /// Number of components the workspace was made for.
        ws_k: usize,
        /// Number of query dimensions it was made for.
        ws_q: usize,
        /// Number of outputs it was made for.
        ws_o: usize,
    },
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
        /// The rate given (Hz).
        rate_hz: f64,
        /// The duration given (s).
        seconds: f64,
        /// Most ticks a loop may run.
        max_ticks: usize,
    },
    /// A finite number beyond the documented bound of `field`: a pose position or the hand-object
    /// offset beyond [`MAX_POSITION`](crate::MAX_POSITION) metres, a
    /// [`plan_query`](crate::Planner::plan_query) value beyond
    /// [`MAX_QUERY`](crate::MAX_QUERY) in the model's units.
    #[error("`{field}` has a value {} beyond the supported magnitude {}", num(*.value), num(*.bound))]
    OutOfRange {
        /// The argument.
        field: &'static str,
        /// The value found.
        value: f64,
        /// The largest magnitude supported.
        bound: f64,
    },
    /// An encoded orientation that names no rotation: rot6 columns that are zero or parallel
    /// (within [`ROT6_PARALLEL_TOLERANCE`](crate::encoding::ROT6_PARALLEL_TOLERANCE)).
    #[error("`{field}` does not encode a rotation: {reason}")]
    DegenerateOrientation {
        /// The argument.
        field: &'static str,
        /// Why the numbers name no rotation.
        reason: &'static str,
    },
    /// The plan produced a non-finite `field` (a safety net: inputs within the documented bounds
    /// on a model that loaded never get here). No grasp is reported.
    #[error("the plan's `{field}` is not finite; no grasp is reported")]
    NonFiniteResult {
        /// The output that is not finite.
        field: &'static str,
    },
}

/// Why a batch could not be planned or timed.
///
/// Returned by [`plan_batch`](crate::batch::plan_batch) and
/// [`time_plans`](crate::batch::time_plans).
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum BatchError {
    /// The hand poses are not rows of 7 numbers.
    #[error("`hand_poses` has length {found}, expected N rows of 7 (x, y, z, qx, qy, qz, qw)")]
    HandPoses {
        /// Length of the slice given.
        found: usize,
    },
    /// The object poses are neither one pose nor one per hand pose.
    #[error(
        "`object_poses` has length {found}, expected 7 (one pose for every row) or {per_row} (one per row)"
    )]
    ObjectPoses {
        /// Length of one pose per row: the length of the hand poses.
        per_row: usize,
        /// Length of the slice given.
        found: usize,
    },
    /// A catalogue batch's object column does not have one entry per row.
    #[error("`objects` has {found} entries, expected one per hand pose ({expected})")]
    Objects {
        /// Number of rows.
        expected: usize,
        /// Entries given.
        found: usize,
    },
    /// A catalogue batch's row names an object position past the catalogue's end.
    #[error("row {row}: object index {index} is out of range for a catalogue of {len}")]
    ObjectIndex {
        /// The first such row.
        row: usize,
        /// Its position.
        index: usize,
        /// Number of objects.
        len: usize,
    },
    /// The planner cannot plan poses at all ([`QueryError::NoOrientationEncoding`]).
    #[error(transparent)]
    Query(#[from] QueryError),
    /// Row `row` was refused by [`Planner::plan`](crate::Planner::plan) (or
    /// [`NearestGrasps::lookup`](crate::NearestGrasps::lookup)): the first failing row, the
    /// lowest index when several fail.
    #[error("row {row}: {error}")]
    Row {
        /// Index of the row.
        row: usize,
        /// Why [`Planner::plan`](crate::Planner::plan) refused it.
        error: QueryError,
    },
}

/// Why a [`CatalogPlanner`](crate::catalog::CatalogPlanner) cannot be built or cannot plan.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum CatalogError {
    /// A catalogue needs at least one object.
    #[error("a catalogue needs at least one object")]
    Empty,
    /// An object name is empty or given twice.
    #[error("object name `{name}` {reason}")]
    Name {
        /// The name.
        name: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A planner's outputs or fingertips differ from the first object's: a catalogue is one
    /// hand's models.
    #[error(
        "object `{name}`: its model has {} outputs and {} fingertips, the catalogue's first {} and {} (one hand per catalogue)",
        found.0, found.1, expected.0, expected.1
    )]
    Mixed {
        /// The object.
        name: String,
        /// The first object's (outputs, fingertips).
        expected: (usize, usize),
        /// This object's.
        found: (usize, usize),
    },
    /// A model file cannot be read, or no planner can be built from it.
    #[error("object `{name}` ({}): {reason}", path.display())]
    Load {
        /// The object.
        name: String,
        /// Its model file.
        path: std::path::PathBuf,
        /// The file could not be read at all (missing, a folder, no permission).
        unreadable: bool,
        /// The model's or planner's error.
        reason: String,
    },
    /// The catalogue has no object of this name.
    #[error("the catalogue has no object `{name}`")]
    UnknownObject {
        /// The name asked for.
        name: String,
    },
    /// An object position past the end.
    #[error("object index {index} is out of range for a catalogue of {len}")]
    Index {
        /// The position asked for.
        index: usize,
        /// Number of objects.
        len: usize,
    },
    /// The workspace was made for another catalogue.
    #[error("the workspace holds {found} planners' scratch, the catalogue has {expected}")]
    Workspace {
        /// Objects of this catalogue.
        expected: usize,
        /// Workspaces in the one given.
        found: usize,
    },
    /// The object's planner refused the query.
    #[error("object `{name}`: {error}")]
    Query {
        /// The object.
        name: String,
        /// The planner's error.
        error: QueryError,
    },
}
