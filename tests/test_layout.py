"""The package's layout: imports run one way, from the ground floor up, and rooms stay small.

Every ``import`` of a ``graspgmm`` module is read from the source (function-level imports
included), so a lazy import cannot hide an arrow that runs back up.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "python" / "graspgmm"

#: Floors, lowest first: a module imports only from its own floor or lower ones.
FLOORS = (
    (
        "graspgmm",
        "graspgmm._core",
        "graspgmm.argtypes",
        "graspgmm.extras",
        "graspgmm.outputs",
        "graspgmm.poses",
    ),
    ("graspgmm.console", "graspgmm.errors", "graspgmm.parallel", "graspgmm.synthetic"),
    ("graspgmm.hands", "graspgmm.objects", "graspgmm.superquadric", "graspgmm.quality"),
    ("graspgmm.dataset", "graspgmm.geometry"),
    ("graspgmm.scenario",),
    ("graspgmm.sim", "graspgmm.view"),
    ("graspgmm.generation", "graspgmm.fitting", "graspgmm.evaluation"),
    ("graspgmm.selection", "graspgmm.trust_radii"),
    ("graspgmm.pipeline",),
    (
        "graspgmm.table",
        "graspgmm.catalog",
        "graspgmm.demo",
        "graspgmm.moving",
        "graspgmm.moving_media",
        "graspgmm.bench",
    ),
    ("graspgmm.commands", "graspgmm.cli", "graspgmm.__main__"),
)
#: Rooms of one floor that must not know of each other.
APART = {
    "graspgmm.fitting": ("graspgmm.sim", "graspgmm.scenario", "graspgmm.evaluation"),
    "graspgmm.generation": ("graspgmm.fitting", "graspgmm.evaluation"),
    "graspgmm.evaluation": ("graspgmm.fitting", "graspgmm.generation"),
}
MAX_LINES = 850


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _floor(module: str) -> int:
    best, floor = -1, None
    for i, names in enumerate(FLOORS):
        for n in names:
            if (module == n or module.startswith(n + ".")) and len(n) > best:
                best, floor = len(n), i
    if floor is None:
        raise AssertionError(f"{module} is on no floor: add it to FLOORS")
    return floor


def _imports(module: str) -> list[tuple[str, list[str], int]]:
    """``(imported module, imported names, line)`` for every graspgmm import of ``module``."""
    tree = ast.parse(MODULES[module].read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module.split(".")[0] == "graspgmm":
                names = [a.name for a in node.names]
                sub = [f"{node.module}.{n}" for n in names if f"{node.module}.{n}" in MODULES]
                if sub:  # `from graspgmm.sim import judge`: the submodules
                    out += [(s, [], node.lineno) for s in sub]
                else:
                    out.append((node.module, names, node.lineno))
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "graspgmm":
                    out.append((a.name, [], node.lineno))
    return out


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_import_runs_up_a_floor(module: str) -> None:
    own = _floor(module)
    up = [
        f"line {line}: {target} (floor {_floor(target)} > {own})"
        for target, _, line in _imports(module)
        if _floor(target) > own
    ]
    assert not up, f"{module} imports a higher floor: {up}"


@pytest.mark.parametrize("room,others", sorted(APART.items()))
def test_rooms_that_know_nothing_of_each_other(room: str, others: tuple) -> None:
    bad = [
        f"{m} line {line}: {target}"
        for m in MODULES
        if m == room or m.startswith(room + ".")
        for target, _, line in _imports(m)
        if any(target == o or target.startswith(o + ".") for o in others)
    ]
    assert not bad, bad


def test_no_module_reads_another_modules_private_names() -> None:
    bad = [
        f"{m} line {line}: {target}.{n}"
        for m in MODULES
        for target, names, line in _imports(m)
        for n in names
        if n.startswith("_") and not n.startswith("__") and target != m
    ]
    assert not bad, bad


def test_no_module_reads_another_objects_private_fields() -> None:
    # `obj._x` only on self or cls: other objects offer public accessors.
    bad = []
    for m, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Attribute)
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
                and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))
            ):
                bad.append(f"{m} line {node.lineno}: .{node.attr}")
    assert not bad, bad


def test_no_import_cycle() -> None:
    graph = {
        m: {t for t, _, _ in _imports(m) if t in MODULES and t != m and not m.startswith(t + ".")}
        for m in MODULES
    }
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for t in sorted(graph[m]):
            if state.get(t) == 1:
                cycle = [*path[path.index(t) :], t] if t in path else [m, t]
                raise AssertionError(f"import cycle: {' -> '.join(cycle)}")
            if t not in state:
                visit(t, [*path, t])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])


@pytest.mark.parametrize("module", sorted(MODULES))
def test_every_module_is_one_room(module: str) -> None:
    n = len(MODULES[module].read_text().splitlines())
    assert n <= MAX_LINES, f"{module}: {n} lines; a module this long usually holds two concepts"


def test_the_layer_check_catches_an_upward_import(tmp_path) -> None:
    # The check itself: a higher floor is detected, a lower one is not.
    assert _floor("graspgmm.sim.judge") > _floor("graspgmm.scenario")
    assert _floor("graspgmm.commands.fit") > _floor("graspgmm.pipeline")
    assert _floor("graspgmm.fitting.em") == _floor("graspgmm.evaluation.evaluate")
    with pytest.raises(AssertionError, match="on no floor"):
        _floor("graspgmm_other.module")
