"""graspgmm: real-time grasp planning from a Gaussian mixture of stable grasps.

The real-time core (membership, projection, Gaussian Mixture Regression) is Rust, exposed here:

>>> import graspgmm
>>> planner = graspgmm.Planner.load("model.json")          # doctest: +SKIP
>>> grasp = planner.plan(hand_pose, object_pose)            # doctest: +SKIP
>>> grasp.hand_pose, grasp.joints                            # doctest: +SKIP

Data generation, fitting and evaluation live in the submodules (``graspgmm.generation``,
``graspgmm.fitting``, ``graspgmm.evaluation``) and the ``graspgmm`` command line.

Every error of the core is a ``ValueError`` subclass of :class:`GraspGmmError`:
:class:`ModelError` (a malformed model), :class:`QueryError` (a malformed query) and
:class:`ConfigError` (a planner setting out of range). They, the models, planners and results
(:class:`GmmModel`, :class:`Planner`, :class:`Grasp`, :class:`GraspBatch`) live in this module
and pickle, so they cross ``multiprocessing`` pools.
"""

from graspgmm._core import (
    ENCODINGS,
    MAX_ATTEMPTS,
    MAX_BACKOFF_STEPS,
    QUATERNION_NORM_TOLERANCE,
    SCHEMA_VERSION,
    CatalogPlanner,
    ConfigError,
    GmmModel,
    Grasp,
    GraspBatch,
    GraspGmmError,
    ModelError,
    NearestGrasps,
    Planner,
    QueryError,
    decode_orientation,
    encode_orientation,
    encoding_dim,
    run_control_loop,
)

__version__ = "0.1.0"

__all__ = [
    "ENCODINGS",
    "MAX_ATTEMPTS",
    "MAX_BACKOFF_STEPS",
    "QUATERNION_NORM_TOLERANCE",
    "SCHEMA_VERSION",
    "CatalogPlanner",
    "ConfigError",
    "GmmModel",
    "Grasp",
    "GraspBatch",
    "GraspGmmError",
    "ModelError",
    "NearestGrasps",
    "Planner",
    "QueryError",
    "decode_orientation",
    "encode_orientation",
    "encoding_dim",
    "run_control_loop",
]
