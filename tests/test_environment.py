"""The tests run on the pinned set of requirements/lock.txt, so that what they check does not
depend on the day the environment was installed (`make setup` installs exactly that set)."""

from __future__ import annotations

import re
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement

LOCK = Path(__file__).resolve().parent.parent / "requirements" / "lock.txt"
_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;#]+)")


def _pins() -> dict[str, str]:
    pins = {}
    for line in LOCK.read_text().splitlines():
        m = _PIN.match(line)
        if m:
            pins[m.group(1)] = m.group(2)
    return pins


def _normalized(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _applies(req: Requirement) -> bool:
    return req.marker is None or req.marker.evaluate()


def test_lock_pins_every_direct_dependency():
    import tomllib

    pyproject = tomllib.loads((LOCK.parent.parent / "pyproject.toml").read_text())
    project = pyproject["project"]
    wanted = list(project["dependencies"])
    for reqs in project["optional-dependencies"].values():
        wanted += reqs
    # A dependency whose marker leaves out this Python (tomli, for 3.10 only) has no pin.
    names = {_normalized(r.name) for r in map(Requirement, wanted) if _applies(r)}
    names.discard("graspgmm")
    pinned = {_normalized(n) for n in _pins()}
    assert names <= pinned, f"not pinned in {LOCK.name}: {sorted(names - pinned)}"


def test_installed_versions_are_the_pinned_ones():
    # numpy's SIMD kernels, qhull, Bullet and IPOPT's interface decide the floating-point path
    # of generation and judging: another release can move a marginal grasp's verdict.
    wrong = {}
    for name, pinned in _pins().items():
        try:
            installed = metadata.version(name)
        except metadata.PackageNotFoundError:
            installed = "missing"
        if installed != pinned:
            wrong[name] = f"{installed} (pinned {pinned})"
    assert not wrong, f"not the versions of {LOCK.name} (run make setup): {wrong}"
