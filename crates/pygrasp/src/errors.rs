//! Python exceptions for the core's errors. Every one subclasses `ValueError` and carries the
//! core's message, which names the offending field.
//!
//! The types are declared in module `graspgmm` (where the package re-exports them), so that
//! `pickle` finds them by name: an error raised in a `multiprocessing` worker arrives intact.

use gmm_core::QueryError as CoreQueryError;
use pyo3::create_exception;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::PyErr;

create_exception!(
    graspgmm,
    GraspGmmError,
    PyValueError,
    "Base class of graspgmm's errors; a ValueError.\n\n\
     Raised directly when a pickled Grasp or GraspBatch is inconsistent; otherwise one of its \
     subclasses is raised: ModelError, QueryError or ConfigError."
);
create_exception!(
    graspgmm,
    ModelError,
    GraspGmmError,
    "A model is malformed; a ValueError.\n\n\
     Raised by GmmModel(...), GmmModel.load/from_json/with_geometry and Planner(...)/Planner.load \
     for bad JSON, wrong shapes, non-finite numbers, priors not summing to 1, covariances not \
     symmetric positive definite, bad dimension lists or an inconsistent geometry. A file that \
     cannot be read raises OSError (FileNotFoundError when missing) instead."
);
create_exception!(
    graspgmm,
    QueryError,
    GraspGmmError,
    "A query is malformed; a ValueError.\n\n\
     Raised by the Planner's query methods (plan, plan_batch, plan_query, mahalanobis, \
     check_placement, link_poses, time_plans) and the orientation encoding functions for a wrong \
     shape, NaN or infinity, a quaternion far from unit norm, a pose query to a plain-vector \
     model, or a geometry query to a planner without geometry."
);
create_exception!(
    graspgmm,
    ConfigError,
    GraspGmmError,
    "A planner setting is invalid; a ValueError. The model is fine.\n\n\
     Raised by Planner(...) and Planner.load for a setting of the wrong type or outside its \
     range (sigma, max_attempts, max_penetration, clearance_horizon, backoff_steps, \
     backoff_margin); the message names the setting and states its whole valid range."
);

/// Maps a planner construction error: settings to ConfigError, the model's faults as
/// [`model_error`].
pub fn planner_error(e: gmm_core::PlannerError) -> PyErr {
    match e {
        gmm_core::PlannerError::Config(e) => ConfigError::new_err(e.to_string()),
        gmm_core::PlannerError::Model(e) => model_error(e),
        other => ModelError::new_err(other.to_string()),
    }
}

/// Maps a model error; unreadable files become OSError (FileNotFoundError when missing).
pub fn model_error(e: gmm_core::ModelError) -> PyErr {
    match &e {
        gmm_core::ModelError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(e.to_string())
        }
        gmm_core::ModelError::Io { .. } => PyOSError::new_err(e.to_string()),
        _ => ModelError::new_err(e.to_string()),
    }
}

/// Maps a query error.
pub fn query_error(e: CoreQueryError) -> PyErr {
    QueryError::new_err(e.to_string())
}

/// Maps a batch error, raised as QueryError; a failed row's message starts with `row i: `.
pub fn batch_error(e: gmm_core::BatchError) -> PyErr {
    QueryError::new_err(e.to_string())
}

/// Maps a catalogue error: a bad catalogue or model file as ModelError (an unreadable file as
/// OSError), a bad object name or query as QueryError.
pub fn catalog_error(e: gmm_core::CatalogError) -> PyErr {
    use gmm_core::CatalogError as E;
    match e {
        E::Load { unreadable: true, .. } => PyOSError::new_err(e.to_string()),
        E::Empty | E::Name { .. } | E::Mixed { .. } | E::Load { .. } => ModelError::new_err(e.to_string()),
        _ => QueryError::new_err(e.to_string()),
    }
}

/// A shape or type problem with an argument, raised as QueryError.
pub fn bad_argument(message: String) -> PyErr {
    QueryError::new_err(message)
}

/// A shape or type problem with a model argument, raised as ModelError.
pub fn bad_model_argument(message: String) -> PyErr {
    ModelError::new_err(message)
}

/// A planner setting of the wrong type or out of range, raised as ConfigError.
pub fn bad_config(message: String) -> PyErr {
    ConfigError::new_err(message)
}

/// Inconsistent fields given to a result's pickle constructor, raised as GraspGmmError.
pub fn bad_state(message: String) -> PyErr {
    GraspGmmError::new_err(message)
}
