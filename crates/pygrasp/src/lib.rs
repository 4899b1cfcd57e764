//! `graspgmm._core`: Python bindings of gmm-core. One file per core module; the logic lives in
//! the core, this crate only converts arguments, maps errors and releases the GIL in batch calls.

mod batch;
mod catalog;
mod control_loop;
mod convert;
mod encoding;
mod errors;
mod model;
mod nearest;
mod planner;

use pyo3::prelude::*;
use pyo3::types::PyTuple;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("GraspGmmError", py.get_type::<errors::GraspGmmError>())?;
    m.add("ModelError", py.get_type::<errors::ModelError>())?;
    m.add("QueryError", py.get_type::<errors::QueryError>())?;
    m.add("ConfigError", py.get_type::<errors::ConfigError>())?;
    m.add("SCHEMA_VERSION", gmm_core::SCHEMA_VERSION)?;
    m.add(
        "ENCODINGS",
        PyTuple::new(py, gmm_core::OrientationEncoding::ALL.map(|e| e.name()))?,
    )?;
    m.add("QUATERNION_NORM_TOLERANCE", gmm_core::QUATERNION_NORM_TOLERANCE)?;
    m.add("MAX_ATTEMPTS", gmm_core::MAX_ATTEMPTS)?;
    m.add("MAX_BACKOFF_STEPS", gmm_core::MAX_BACKOFF_STEPS)?;
    m.add_class::<model::PyGmmModel>()?;
    m.add_class::<planner::PyPlanner>()?;
    m.add_class::<planner::PyGrasp>()?;
    m.add_class::<batch::PyGraspBatch>()?;
    m.add_class::<nearest::PyNearestGrasps>()?;
    m.add_class::<catalog::PyCatalogPlanner>()?;
    m.add_function(wrap_pyfunction!(control_loop::run_control_loop, m)?)?;
    m.add_function(wrap_pyfunction!(encoding::encode_orientation, m)?)?;
    m.add_function(wrap_pyfunction!(encoding::decode_orientation, m)?)?;
    m.add_function(wrap_pyfunction!(encoding::encoding_dim, m)?)?;
    Ok(())
}
