"""Optional dependency groups ("extras") and the check a command makes before it needs one.

The base install plans with numpy and the compiled core alone; the simulator, fitting, iCub
and benchmark stacks are extras::

    pip install 'graspgmm[sim]'    # pybullet, trimesh, scipy, tqdm, coacd, manifold3d, ...
    pip install 'graspgmm[fit]'    # scikit-learn, scipy, matplotlib
    pip install 'graspgmm[icub]'   # cyipopt, icub-models
    pip install 'graspgmm[bench]'  # gmr
    pip install 'graspgmm[view]'   # viser, trimesh, scipy: graspgmm view
    pip install 'graspgmm[ray]'    # ray: graspgmm catalog on this machine or a cluster
    pip install 'graspgmm[all]'

:func:`require` looks the modules up without importing them (``importlib.util.find_spec``), so
calling it costs microseconds and loads nothing heavy. A missing module raises
:class:`MissingExtraError`, an :class:`ImportError` (what it is: code that catches
``ImportError`` to fall back keeps working) whose one-line message names the extra and the pip
command.
"""

from __future__ import annotations

import importlib.util

__all__ = ["EXTRAS", "MissingExtraError", "extra_of", "require"]

#: Extra -> the modules (import names) it provides. ``scipy`` is in both ``sim`` and ``fit``.
EXTRAS: dict[str, tuple[str, ...]] = {
    "sim": (
        "pybullet",
        "trimesh",
        "scipy",
        "tqdm",
        "coacd",
        "manifold3d",
        "networkx",
        "rtree",
    ),
    "fit": ("sklearn", "scipy", "matplotlib"),
    "icub": ("cyipopt", "icub_models"),
    "bench": ("gmr", "scipy"),
    # The viewer hulls the link shapes with scipy (trimesh's hull needs it too).
    "view": ("viser", "trimesh", "scipy"),
    # graspgmm catalog's tasks (graspgmm.parallel.ray_tasks).
    "ray": ("ray",),
}

#: Import name -> distribution name, where they differ.
_DISTRIBUTIONS = {"sklearn": "scikit-learn", "icub_models": "icub-models"}


class MissingExtraError(ImportError):
    """A module of an optional extra is not installed.

    Attributes
    ----------
    extra : str
        The extra that provides it (``sim``, ``fit``, ``icub``, ``bench``, ``view``, ``ray``).
    missing : tuple of str
        The import names that were not found (``name`` is the first).
    """

    def __init__(self, extra: str, missing: tuple[str, ...], what: str = "") -> None:
        names = ", ".join(_DISTRIBUTIONS.get(m, m) for m in missing)
        verb = "is" if len(missing) == 1 else "are"
        head = f"{what} needs {names}, not installed" if what else f"{names} {verb} not installed"
        super().__init__(
            f"{head} (the '{extra}' extra): pip install 'graspgmm[{extra}]'",
            name=missing[0] if missing else None,
        )
        self.extra = extra
        self.missing = tuple(missing)
        self.what = what

    def __reduce__(self):
        # ImportError's own reduce drops the constructor arguments.
        return (type(self), (self.extra, self.missing, self.what))


def _installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a broken parent package, or a module set to None
        return False


def require(extra: str, *modules: str, what: str = "") -> None:
    """Check that ``modules`` (default: all of ``extra``'s) can be imported.

    Parameters
    ----------
    extra : str
        A key of :data:`EXTRAS`.
    *modules : str
        Import names to check; none checks every module of the extra.
    what : str
        What needs them, for the message (e.g. ``"graspgmm fit"``).

    Raises
    ------
    MissingExtraError
        Naming the missing packages, the extra and the pip command.
    KeyError
        When ``extra`` is not a known extra (a bug in the caller).
    """
    wanted = modules or EXTRAS[extra]
    missing = tuple(m for m in wanted if not _installed(m))
    if missing:
        raise MissingExtraError(extra, missing, what)


def extra_of(module: str | None) -> str | None:
    """The extra that provides the top-level package of ``module``, or None."""
    if not module:
        return None
    top = module.split(".")[0]
    for extra, names in EXTRAS.items():
        if top in names:
            return extra
    return None
