"""A catalogue of objects: one validated model per object, and an index of them.

:func:`build_catalog` runs :func:`graspgmm.pipeline.run_pipeline` (generate -> fit -> evaluate,
each step resumable) for every object of a hand, and writes ``DIR/catalog.json``: per object
its source, mesh hash, the model, dataset and evaluation files, and the evaluation's headline
figures. Inside :func:`graspgmm.parallel.ray_tasks` the objects' chunks (generation, the
executions of selection and evaluation, the EM fits) are Ray tasks, so that one object also
spreads over a cluster; up to ``parallel_objects`` objects are driven at once from this process,
which writes every file.

An object that cannot be used (a mesh that does not load, one without a single force-closure
grasp for the hand) is recorded ``failed`` with a one-line reason, and the others go on. A run
killed or cut off from its cluster is started again with the same arguments: finished objects
and steps are skipped, and a generation resumes from its finished chunks.

Layout of ``DIR``: ``catalog.json``, and the pipeline's ``data/``, ``models/``, ``eval/``,
``state/`` (:meth:`graspgmm.pipeline.PipelinePaths.in_folder`).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

from graspgmm.errors import TooFewGraspsError
from graspgmm.outputs import sha256_file, write_json
from graspgmm.parallel import ClusterError
from graspgmm.pipeline import (
    EvalSettings,
    FitSettings,
    PipelineError,
    PipelinePaths,
    StepLog,
    run_pipeline,
)

__all__ = [
    "CATALOG_FORMAT",
    "INDEX_NAME",
    "MESH_SUFFIXES",
    "CatalogError",
    "CatalogObject",
    "ObjectOptions",
    "build_catalog",
    "check_folder",
    "load_index",
    "load_planner",
    "read_object_options",
    "resolve_objects",
]

#: Format of ``catalog.json``.
CATALOG_FORMAT = "graspgmm-catalog-1"
#: The index's file name inside the catalogue folder.
INDEX_NAME = "catalog.json"
#: File suffixes a folder of meshes is searched for (what trimesh reads).
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf")
#: Keys a per-object options file may set, with their types.
OPTION_TYPES: dict[str, tuple[type, ...]] = {
    "scale": (int, float),
    "candidates": (int,),
    "approach": (bool,),
    "aim": (str,),
    "mu": (int, float),
    "mass": (int, float),
}


class CatalogError(ValueError):
    """Bad objects or options for a catalogue, or an index that cannot be read."""


@dataclass(frozen=True)
class ObjectOptions:
    """Per-object settings (the options file's entries; None: the catalogue's)."""

    scale: float | None = None
    candidates: int | None = None
    approach: bool | None = None
    aim: str | None = None
    mu: float | None = None
    mass: float | None = None


@dataclass(frozen=True)
class CatalogObject:
    """One object of the catalogue.

    Attributes
    ----------
    name : str
        Built-in name or the mesh file's stem; names the outputs (``models/NAME.json``).
    source : str
        Built-in name or the mesh file's absolute path.
    builtin : bool
    options : ObjectOptions
    """

    name: str
    source: str
    builtin: bool
    options: ObjectOptions = field(default_factory=ObjectOptions)


def resolve_objects(
    specs: Sequence[str], options: Mapping[str, ObjectOptions] | None = None
) -> list[CatalogObject]:
    """The objects named by built-in names, mesh files and folders of meshes.

    Raises
    ------
    CatalogError
        A name that is neither built-in nor a file or folder, a folder without meshes, two
        objects of one name, or options for an object that is not in the list.
    """
    from graspgmm.objects import BUILTIN_OBJECTS

    options = dict(options or {})
    found: list[tuple[str, str, bool]] = []
    for spec in specs:
        path = Path(spec)
        if spec in BUILTIN_OBJECTS:
            found.append((spec, spec, True))
        elif path.is_dir():
            meshes = sorted(p for p in path.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
            if not meshes:
                raise CatalogError(f"{spec}: a folder without meshes ({', '.join(MESH_SUFFIXES)})")
            found += [(p.stem, str(p.resolve()), False) for p in meshes]
        elif path.is_file():
            found.append((path.stem, str(path.resolve()), False))
        else:
            raise CatalogError(
                f"{spec!r} is neither a built-in object ({', '.join(BUILTIN_OBJECTS)}), a mesh "
                "file nor a folder of meshes"
            )
    names = [n for n, _, _ in found]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise CatalogError(f"two objects are named {twice[0]!r}: rename one of the files")
    unknown = sorted(set(options) - set(names))
    if unknown:
        raise CatalogError(f"the options file names {unknown[0]!r}, which is not an object here")
    return [CatalogObject(n, s, b, options.get(n, ObjectOptions())) for n, s, b in found]


def read_object_options(path: str | os.PathLike) -> dict[str, ObjectOptions]:
    """Per-object options from a TOML or JSON file: ``{object name: {key: value}}``.

    Keys: ``scale``, ``candidates``, ``approach``, ``aim``, ``mu``, ``mass`` (as the
    ``graspgmm generate`` options).

    Raises
    ------
    CatalogError
        An unreadable file, an unknown key or a value of the wrong type (named).
    """
    import json

    path = Path(path)
    try:
        text = path.read_text()
        if path.suffix.lower() == ".toml":
            import tomllib

            raw = tomllib.loads(text)
        else:
            raw = json.loads(text)
    except (OSError, ValueError) as exc:
        raise CatalogError(f"cannot read the options file {path}: {exc}") from None
    if not isinstance(raw, dict):
        raise CatalogError(f"{path}: expected a table of objects, got {type(raw).__name__}")
    out = {}
    for name, entry in raw.items():
        if not isinstance(entry, dict):
            raise CatalogError(f"{path}: {name}: expected a table of options")
        for key, value in entry.items():
            kinds = OPTION_TYPES.get(key)
            if kinds is None:
                raise CatalogError(
                    f"{path}: {name}.{key}: unknown option; options: {', '.join(OPTION_TYPES)}"
                )
            if isinstance(value, bool) != (bool in kinds) or not isinstance(value, kinds):
                raise CatalogError(f"{path}: {name}.{key}: expected {kinds[0].__name__}")
            if key in ("scale", "candidates", "mass") and not value > 0:
                raise CatalogError(f"{path}: {name}.{key}: must be positive, got {value}")
        out[name] = ObjectOptions(**entry)
    return out


def _figures(summary: Mapping, fit: Mapping, grasps: int | None) -> dict:
    keys = ("success_rate", "success_rate_ci95", "robust_success_rate", "lift_rate")
    figures = {k: summary.get(k) for k in keys}
    figures.update(
        components=summary.get("components"),
        k=fit.get("k"),
        training_grasps=grasps,
        queries=summary.get("queries"),
        check_geometry=summary.get("check_geometry"),
    )
    return figures


def _entry(obj: CatalogObject, out: Path, step: str, status: str, **extra) -> dict:
    paths = PipelinePaths.in_folder(out, obj.name)
    rel = {"model": paths.model, "dataset": paths.dataset, "evaluation": paths.evaluations[step]}
    return {
        "name": obj.name,
        "source": obj.source,
        "mesh_sha256": None if obj.builtin else sha256_file(obj.source),
        "status": status,
        **{k: str(p.relative_to(out)) for k, p in rel.items()},
        **extra,
    }


@dataclass
class _Index:
    """``catalog.json``, rewritten whole (atomically) as each object ends."""

    path: Path
    header: dict
    entries: dict[str, dict]
    lock: threading.Lock = field(default_factory=threading.Lock)

    def put(self, entry: dict) -> None:
        with self.lock:
            self.entries[entry["name"]] = entry
            self.write()

    def write(self) -> None:
        write_json(self.path, {**self.header, "objects": list(self.entries.values())})


def build_catalog(
    objects: Sequence[CatalogObject],
    hand: str,
    out: str | os.PathLike,
    *,
    candidates: int,
    fit_settings: FitSettings,
    evaluation: EvalSettings,
    scale: float = 1.0,
    seed: int = 0,
    workers: int = 1,
    parallel_objects: int = 1,
    on_step: Callable[[str, StepLog], None] | None = None,
    on_start: Callable[[str, str], None] | None = None,
    on_object: Callable[[dict], None] | None = None,
) -> dict:
    """Generate, fit and evaluate every object, and write ``OUT/catalog.json``.

    Parameters
    ----------
    objects : sequence of CatalogObject
        From :func:`resolve_objects`.
    hand : str
        A built-in hand's name or a hand file's path.
    out : path
        The catalogue folder.
    candidates : int
        Generation work items per object, unless its options say otherwise.
    fit_settings, evaluation : FitSettings, EvalSettings
        Of every object.
    scale, seed, workers : float, int, int
        Mesh units to metres (unless an object's options say), the run seed, and the worker
        processes of each step outside Ray.
    parallel_objects : int
        Objects driven at once (their chunks share the workers or the Ray cluster).
    on_step, on_start : callable, optional
        ``(object name, StepLog)`` after each step, ``(object name, step)`` before it.
    on_object : callable, optional
        Called with each object's index entry when the object ends.

    Returns
    -------
    dict
        The index as written.

    Raises
    ------
    graspgmm.parallel.ClusterError
        The Ray cluster went away; the objects finished before are in the index.
    """
    from graspgmm.generation.tasks import GenerationSpec
    from graspgmm.hands import get_hand

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    hand_obj = get_hand(hand)
    header = {"format": CATALOG_FORMAT, "hand": hand_obj.name, "seed": int(seed)}
    previous = check_folder(out, hand_obj.name, seed)
    index = _Index(
        out / INDEX_NAME,
        header,
        {
            o.name: previous.get(o.name) or _entry(o, out, evaluation.step, "pending")
            for o in objects
        },
    )
    index.write()
    lost: list[ClusterError] = []

    def one(obj: CatalogObject) -> dict:
        if lost:  # the cluster went away: start nothing new
            return _entry(obj, out, evaluation.step, "not run", error=str(lost[0]))
        o = obj.options
        size = o.candidates or candidates
        spec = GenerationSpec(
            hand,
            obj.source,
            scale=o.scale if o.scale is not None else scale,
            mu=o.mu,
            aim=o.aim or "center",
            approach=o.approach if o.approach is not None else hand_obj.defaults.approach,
            mass=o.mass if o.mass is not None else GenerationSpec.mass,
        )
        gen_inputs = (
            {}
            if obj.builtin
            else {
                "object": Path(obj.source).name,
                "object_sha256": sha256_file(obj.source),
            }
        )
        try:
            _check_object(spec)
            result = run_pipeline(
                obj.name,
                spec,
                size,
                PipelinePaths.in_folder(out, obj.name),
                fit_settings=replace(fit_settings, hand=hand),
                evaluations=[evaluation],
                seed=seed,
                workers=workers,
                generate_inputs=gen_inputs,
                quiet=False,  # fd 1 is the process's: threads must not redirect it in turn
                on_step=None if on_step is None else (lambda e: on_step(obj.name, e)),
                on_start=None if on_start is None else (lambda s: on_start(obj.name, s)),
            )
        except ClusterError as exc:
            lost.append(exc)
            entry = _entry(obj, out, evaluation.step, "not run", error=str(exc))
        except (PipelineError, ValueError, OSError) as exc:
            entry = _entry(obj, out, evaluation.step, "failed", error=_why(exc, spec, size))
        else:
            summary = result.summaries[evaluation.step]
            figures = _figures(summary, result.fit, result.grasps)
            entry = _entry(obj, out, evaluation.step, "done", figures=figures)
        index.put(entry)
        if on_object is not None:
            on_object(entry)
        return entry

    with ThreadPoolExecutor(max_workers=max(1, min(parallel_objects, len(objects)))) as pool:
        list(pool.map(one, objects))
    if lost:
        raise lost[0]
    return {**index.header, "objects": [index.entries[o.name] for o in objects]}


def check_folder(out: str | os.PathLike, hand: str, seed: int) -> dict[str, dict]:
    """The entries of the index a killed run left in ``out`` (none when there is none).

    Raises
    ------
    CatalogError
        ``out`` holds an index of another format, hand (by name) or seed.
    """
    path = Path(out) / INDEX_NAME
    if not path.is_file():
        return {}
    index = load_index(path)
    header = {"hand": hand, "seed": int(seed)}
    for key in ("hand", "seed"):
        if index.get(key) != header[key]:
            raise CatalogError(
                f"{path} is a catalogue of {key} {index.get(key)!r}, not {header[key]!r}: use "
                "another --out"
            )
    return {e["name"]: e for e in index.get("objects", []) if isinstance(e, dict) and "name" in e}


def _check_object(spec) -> None:
    """Load the mesh before any work: an unreadable or badly scaled one fails in seconds."""
    from graspgmm.objects import BUILTIN_OBJECTS, load_object

    if spec.object in BUILTIN_OBJECTS or Path(spec.object).is_file():
        load_object(spec.object, spec.scale)


def _why(exc: BaseException, spec, size: int) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if isinstance(exc, TooFewGraspsError):
        return (
            f"{text}: too few force-closure grasps among {size} candidates; the object is too "
            f"small or too large for this hand at scale {spec.scale:g}, or needs more candidates"
        )
    return text


def load_index(path: str | os.PathLike) -> dict:
    """A catalogue's index (``catalog.json``, or the folder holding it).

    Raises
    ------
    CatalogError
        The file is missing, not JSON, or of another format.
    """
    import json

    path = Path(path)
    if path.is_dir():
        path = path / INDEX_NAME
    try:
        index = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise CatalogError(f"cannot read the catalogue index {path}: {exc}") from None
    if not isinstance(index, dict) or index.get("format") != CATALOG_FORMAT:
        raise CatalogError(f"{path} is not a catalogue index of format {CATALOG_FORMAT!r}")
    return index


def load_planner(path: str | os.PathLike):
    """A :class:`graspgmm.CatalogPlanner` of a catalogue's finished objects, each model's
    planner as :meth:`graspgmm.Planner.load` gives it (the geometry check on when the model
    carries its geometry).

    Parameters
    ----------
    path : path
        ``catalog.json`` or its folder.

    Raises
    ------
    CatalogError
        An unreadable index, or one without a finished object.
    """
    import graspgmm

    path = Path(path)
    folder = path if path.is_dir() else path.parent
    index = load_index(path)
    models = {
        e["name"]: str(folder / e["model"]) for e in index["objects"] if e["status"] == "done"
    }
    if not models:
        raise CatalogError(f"{path}: no object of the catalogue is done")
    return graspgmm.CatalogPlanner.load(models)
