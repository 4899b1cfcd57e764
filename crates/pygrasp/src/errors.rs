//! Python exceptions for the core's errors. Every one subclasses `ValueError` and carries the
//! core's message, which names the offending field.

use gmm_core::QueryError as CoreQueryError;
use pyo3::create_exception;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::PyErr;

create_exception!(
    _core,
    GraspGmmError,
    PyValueError,
    "Base class of graspgmm's errors; a ValueError."
);
create_exception!(
    _core,
    ModelError,
    GraspGmmError,
    "A model is malformed: bad JSON, wrong shapes, non-finite numbers, priors not summing to 1, \
     covariances not symmetric positive definite, bad dimension lists."
);
create_exception!(
    _core,
    QueryError,
    GraspGmmError,
    "A query is malformed: wrong shape, NaN or infinity, a quaternion far from unit norm, or a \
     pose query to a plain-vector model."
);

create_exception!(
    _core,
    ConfigError,
    GraspGmmError,
    "A planner setting is out of range (sigma, max_attempts, backoff_steps, the distances); the \
     message states the valid range. The model is fine."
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

/// A shape or type problem with an argument, raised as QueryError.
pub fn bad_argument(message: String) -> PyErr {
    QueryError::new_err(message)
}

/// A shape or type problem with a model argument, raised as ModelError.
pub fn bad_model_argument(message: String) -> PyErr {
    ModelError::new_err(message)
}
