"""The live 3D viewer in the browser (``graspgmm view``), served with viser.

:class:`GraspViewer` shows a model's object, the hand at a draggable query pose and the grasp
the planner returns for it, re-planned at every move; docs/viewer.md describes the page and
this API. Needs the ``view`` extra (viser, trimesh, scipy).
"""

from graspgmm.view.viewer import (
    COLORS,
    GHOST_COLOR,
    OBJECT_COLOR,
    QUERY_COLOR,
    GraspViewer,
    ViewedPlan,
    ViewError,
    plan_status,
)

__all__ = [
    "COLORS",
    "GHOST_COLOR",
    "OBJECT_COLOR",
    "QUERY_COLOR",
    "GraspViewer",
    "ViewError",
    "ViewedPlan",
    "plan_status",
]
