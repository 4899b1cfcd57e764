//! `graspgmm.run_control_loop`: the core's fixed-rate re-planning loop, run without the GIL.

use gmm_core::control_loop::{conveyor, run_control_loop as core_loop};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::query_error;
use crate::planner::PyPlanner;

/// Run `planner` at `rate` Hz for `seconds` against a moving scene (the object drifts and turns
/// on a conveyor, the hand approaches from above), one plan per tick, and time every plan.
///
/// Returns a dict: ``ticks``, ``elapsed_s``, ``projected``, ``errors`` (plans that failed),
/// ``last_joints`` (float64, shape (n_out,); empty when no plan succeeded) and ``latency_ns``
/// (uint64, shape (ticks,), sorted). Raises QueryError when the rate or duration is not positive
/// and finite or the loop would exceed 1e8 ticks.
#[pyfunction]
#[pyo3(signature = (planner, seconds = 3.0, rate = 1000.0))]
pub fn run_control_loop<'py>(
    py: Python<'py>,
    planner: &PyPlanner,
    seconds: f64,
    rate: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let core = planner.core();
    let report = py
        .detach(|| core_loop(&core, rate, seconds, conveyor))
        .map_err(query_error)?;
    let d = PyDict::new(py);
    d.set_item("ticks", report.ticks)?;
    d.set_item("elapsed_s", report.elapsed_s)?;
    d.set_item("projected", report.projected)?;
    d.set_item("errors", report.errors)?;
    d.set_item("last_joints", PyArray1::from_slice(py, &report.last_joints))?;
    d.set_item("latency_ns", PyArray1::from_slice(py, &report.latency_ns))?;
    Ok(d)
}
