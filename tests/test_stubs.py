"""The `.pyi` stubs describe the compiled module exactly: same names, same parameters."""

from __future__ import annotations

import ast
import inspect
import subprocess
import sys
from pathlib import Path

import pytest

import graspgmm
from graspgmm import _core

STUB = Path(graspgmm.__file__).with_name("_core.pyi")


def _params(fn: ast.FunctionDef) -> list[str]:
    names = [a.arg for a in fn.args.posonlyargs + fn.args.args + fn.args.kwonlyargs]
    return [n for n in names if n not in ("self", "cls")]


def _runtime_params(obj) -> list[str]:
    sig = inspect.signature(obj)
    return [p for p in sig.parameters if p not in ("self", "cls", "$self", "$cls")]


def test_stub_matches_compiled_module() -> None:
    tree = ast.parse(STUB.read_text())
    stub_names = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            stub_names.add(node.name)
            assert _params(node) == _runtime_params(getattr(_core, node.name)), node.name
        elif isinstance(node, ast.ClassDef):
            stub_names.add(node.name)
            cls = getattr(_core, node.name)
            members = {n.name: n for n in node.body if isinstance(n, ast.FunctionDef)}
            runtime_members = {
                name
                for name, value in vars(cls).items()
                if not name.startswith("_") and (callable(value) or inspect.isdatadescriptor(value))
            }
            public = {n for n in members if not n.startswith("_")}
            assert public == runtime_members, node.name
            for name, fn in members.items():
                is_property = any(
                    isinstance(d, ast.Name) and d.id == "property" for d in fn.decorator_list
                )
                if is_property:
                    assert inspect.isdatadescriptor(vars(cls)[name]), f"{node.name}.{name}"
                elif name == "__new__":
                    assert _params(fn) == _runtime_params(cls), node.name
                elif name.startswith("__"):
                    # Protocol methods (__len__, __reduce__, __copy__, ...): the class defines
                    # them itself; their parameters are the protocol's.
                    assert name in vars(cls), f"{node.name}.{name}"
                else:
                    assert _params(fn) == _runtime_params(getattr(cls, name)), f"{node.name}.{name}"
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            stub_names.add(node.target.id)
            assert hasattr(_core, node.target.id), node.target.id
        elif isinstance(node, ast.Assign) and [t.id for t in node.targets] == ["__all__"]:
            assert set(ast.literal_eval(node.value)) == set(_core.__all__)
            stub_names.add("__all__")
    public = {n for n in dir(_core) if not n.startswith("_")} | {"__all__", "__version__"}
    assert stub_names == public


def test_package_reexports_the_core() -> None:
    public = {n for n in dir(_core) if not n.startswith("_")}
    assert set(graspgmm.__all__) == public
    for name in graspgmm.__all__:
        assert getattr(graspgmm, name) is getattr(_core, name)


def test_classes_and_errors_are_named_after_the_package() -> None:
    # pickle finds a class by `__module__` and `__qualname__`: they must name the public path.
    for name in graspgmm.__all__:
        obj = getattr(graspgmm, name)
        if isinstance(obj, type):
            assert obj.__module__ == "graspgmm", name
            assert obj.__qualname__ == name


def test_mypy_stubtest_passes(tmp_path) -> None:
    # stubtest also checks defaults, positional-only markers and @final; mypy is a dev tool.
    pytest.importorskip("mypy.stubtest")
    result = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "graspgmm._core"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr
