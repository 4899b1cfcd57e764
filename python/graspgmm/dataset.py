"""The grasp dataset: one file format, read and written by every generator and by the CLI.

A dataset is an ``.npz`` archive (read with ``allow_pickle=False``; see ``docs/dataset-format.md``)
holding N grasps in the object frame. :class:`GraspDataset` validates shapes, finiteness and
metadata on construction, so a loaded dataset is always well-formed.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from graspgmm.hands.icub import OUTPUT_JOINTS as ICUB_OUTPUT_JOINTS
from graspgmm.outputs import write_bytes, write_text

__all__ = [
    "ARRAYS",
    "FORMAT_VERSION",
    "HAND_COLUMNS",
    "TIMING_EXTRAS",
    "DatasetError",
    "GraspDataset",
    "GraspRecord",
    "timings_path",
]

FORMAT_VERSION = 1
_REQUIRED_META = ("format_version", "hand", "object", "scale", "seed", "output_joints")
#: The arrays of a dataset, in the order of docs/dataset-format.md.
ARRAYS = (
    "hand_pose",
    "joints",
    "joint_angles",
    "contact_offsets",
    "contact_points",
    "contact_normals",
    "epsilon",
    "quality_q",
)
_EXTRA_PREFIX = "extra_"
#: Built-in hand -> (output joints, number of joints): the columns of ``joints`` and
#: ``joint_angles`` a dataset of that hand has. Constants rather than
#: :func:`graspgmm.hands.get_hand`, which reads and checks the hand file and its URDF (a test
#: checks they agree).
HAND_COLUMNS: dict[str, tuple[tuple[str, ...], int]] = {
    "barrett": (("bh_f1_spread",), 8),
    "icub": (ICUB_OUTPUT_JOINTS, 11),
    "panda": (("panda_finger_joint1",), 2),
    "pr2": (("left_gripper_joint",), 2),
}
#: Extras that measure the machine rather than the grasp (wall-clock and CPU seconds). They
#: are kept in memory like any extra but saved beside the archive, in :func:`timings_path`,
#: so that the archive itself is a function of the seed alone (byte-identical between runs).
TIMING_EXTRAS = ("solve_time", "solve_cpu_time")


def timings_path(path: str | os.PathLike) -> Path:
    """The timing sidecar of a dataset file: ``name.npz`` -> ``name.timings.json``."""
    path = Path(path)
    return path.with_name(path.stem + ".timings.json")


def _summary(t: np.ndarray) -> dict:
    if not len(t):
        return {"n": 0}
    q = np.percentile(t, [10, 50, 90])
    return {
        "n": len(t),
        "median": float(q[1]),
        "p10": float(q[0]),
        "p90": float(q[2]),
        "max": float(t.max()),
        "mean": float(t.mean()),
    }


class DatasetError(ValueError):
    """A dataset file or array set is malformed."""


@dataclass
class GraspRecord:
    """One grasp, as a generator produces it.

    Attributes
    ----------
    hand_pose : ndarray, shape (7,)
        Palm pose in the object frame (x, y, z, qx, qy, qz, qw).
    joints : ndarray, shape (n_out,)
        Model-output joints (Barrett: the spread).
    joint_angles : ndarray, shape (n_all,)
        All joints at contact.
    contact_points, contact_normals : ndarray, shape (m, 3)
        Contacts on the object; normals point into the object.
    epsilon : float
        Ferrari–Canny L1 quality.
    quality_q : float
        The paper's Q (eq. 3).
    extras : dict of str to float
        Optional per-grasp scalars (e.g. ``solve_time``); every record of a dataset has the
        same keys.
    """

    hand_pose: np.ndarray
    joints: np.ndarray
    joint_angles: np.ndarray
    contact_points: np.ndarray
    contact_normals: np.ndarray
    epsilon: float
    quality_q: float
    extras: dict[str, float] = field(default_factory=dict)


def _fail(msg: str) -> None:
    raise DatasetError(msg)


@dataclass
class GraspDataset:
    """N force-closure grasps with their contacts, qualities and metadata.

    Attributes
    ----------
    hand_pose : ndarray, shape (N, 7)
    joints : ndarray, shape (N, n_out)
    joint_angles : ndarray, shape (N, n_all)
    contact_offsets : ndarray of int64, shape (N + 1,)
        Grasp ``i`` owns contacts ``contact_offsets[i]:contact_offsets[i + 1]``.
    contact_points, contact_normals : ndarray, shape (M, 3)
    epsilon, quality_q : ndarray, shape (N,)
    extras : dict of str to ndarray, shape (N,)
    metadata : dict
        JSON-serialisable; must hold ``format_version``, ``hand``, ``object``, ``scale``,
        ``seed`` and ``output_joints``.
    """

    hand_pose: np.ndarray
    joints: np.ndarray
    joint_angles: np.ndarray
    contact_offsets: np.ndarray
    contact_points: np.ndarray
    contact_normals: np.ndarray
    epsilon: np.ndarray
    quality_q: np.ndarray
    metadata: dict
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ARRAYS:
            arr = np.asarray(getattr(self, name))
            if name == "contact_offsets":
                if arr.dtype.kind not in "iu":
                    _fail(f"contact_offsets must be integers, got {arr.dtype}")
                arr = arr.astype(np.int64)
            else:
                if arr.dtype.kind not in "fiu":
                    _fail(f"{name} must be numeric, got {arr.dtype}")
                arr = arr.astype(np.float64)
                if not np.all(np.isfinite(arr)):
                    _fail(f"{name} contains non-finite values")
            setattr(self, name, arr)
        n = len(self.hand_pose)
        shapes = {
            "hand_pose": (n, 7),
            "epsilon": (n,),
            "quality_q": (n,),
            "contact_offsets": (n + 1,),
        }
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                _fail(f"{name} has shape {getattr(self, name).shape}, expected {shape}")
        for name in ("joints", "joint_angles"):
            a = getattr(self, name)
            if a.ndim != 2 or a.shape[0] != n:
                _fail(f"{name} must be (N, k) with N = {n}, got {a.shape}")
        m = self.contact_offsets[-1]
        if self.contact_offsets[0] != 0 or np.any(np.diff(self.contact_offsets) < 0):
            _fail("contact_offsets must start at 0 and never decrease")
        for name in ("contact_points", "contact_normals"):
            if getattr(self, name).shape != (m, 3):
                _fail(f"{name} has shape {getattr(self, name).shape}, expected ({m}, 3)")
        qn = np.linalg.norm(self.hand_pose[:, 3:], axis=1)
        if n and np.max(np.abs(qn - 1)) > 1e-6:
            _fail("hand_pose quaternions must have unit norm")
        if m and np.max(np.abs(np.linalg.norm(self.contact_normals, axis=1) - 1)) > 1e-6:
            _fail("contact_normals must be unit vectors")
        if not isinstance(self.metadata, dict):
            _fail("metadata must be a dict")
        missing = [k for k in _REQUIRED_META if k not in self.metadata]
        if missing:
            _fail(f"metadata lacks {missing}")
        if len(self.metadata["output_joints"]) != self.joints.shape[1]:
            _fail("metadata output_joints does not match the joints columns")
        self._check_hand_columns()
        try:
            json.dumps(self.metadata, allow_nan=False)
        except (TypeError, ValueError) as exc:
            _fail(f"metadata is not plain JSON: {exc}")
        extras = {}
        for k, v in self.extras.items():
            a = np.asarray(v, dtype=np.float64)
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                _fail(f"extra {k!r} must be a finite (N,) array")
            extras[str(k)] = a
        self.extras = extras

    def _check_hand_columns(self) -> None:
        """A built-in hand's dataset has its joint columns, so that a file whose metadata names
        one hand and whose arrays are another's is refused instead of fitted."""
        hand = self.metadata["hand"]
        if not isinstance(hand, str) or hand not in HAND_COLUMNS:
            return  # another hand: nothing known to check against
        outputs, n_all = HAND_COLUMNS[hand]
        if tuple(self.metadata["output_joints"]) != outputs:
            _fail(
                f"metadata names the {hand!r} hand, whose output joints are {list(outputs)}, "
                f"but output_joints is {list(self.metadata['output_joints'])}"
            )
        if self.joint_angles.shape[1] != n_all:
            _fail(
                f"metadata names the {hand!r} hand, which has {n_all} joints, but "
                f"joint_angles has {self.joint_angles.shape[1]} columns"
            )

    def __len__(self) -> int:
        return len(self.hand_pose)

    def contacts(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Contact points and normals of grasp ``i``, two arrays of shape (m_i, 3)."""
        a, b = self.contact_offsets[i], self.contact_offsets[i + 1]
        return self.contact_points[a:b], self.contact_normals[a:b]

    @classmethod
    def from_records(
        cls, records: list[GraspRecord], metadata: dict, n_out: int, n_all: int
    ) -> GraspDataset:
        """Build a dataset from records (possibly none), with the column counts given."""
        n = len(records)
        counts = [len(r.contact_points) for r in records]
        keys = sorted(records[0].extras) if records else []
        for r in records:
            if sorted(r.extras) != keys:
                _fail("all records must have the same extras keys")

        def stack(attr, width):
            if not n:
                return np.zeros((0, width))
            return np.stack(
                [np.asarray(getattr(r, attr), dtype=float).reshape(width) for r in records]
            )

        def cat(attr):
            parts = [np.asarray(getattr(r, attr), dtype=float).reshape(-1, 3) for r in records]
            return np.concatenate(parts) if parts else np.zeros((0, 3))

        return cls(
            hand_pose=stack("hand_pose", 7),
            joints=stack("joints", n_out),
            joint_angles=stack("joint_angles", n_all),
            contact_offsets=np.r_[0, np.cumsum(counts)].astype(np.int64),
            contact_points=cat("contact_points"),
            contact_normals=cat("contact_normals"),
            epsilon=np.array([r.epsilon for r in records], dtype=float),
            quality_q=np.array([r.quality_q for r in records], dtype=float),
            metadata=dict(metadata),
            extras={k: np.array([r.extras[k] for r in records], dtype=float) for k in keys},
        )

    def records(self) -> list[GraspRecord]:
        """The grasps as a list of :class:`GraspRecord`."""
        out = []
        for i in range(len(self)):
            p, nrm = self.contacts(i)
            out.append(
                GraspRecord(
                    self.hand_pose[i],
                    self.joints[i],
                    self.joint_angles[i],
                    p,
                    nrm,
                    float(self.epsilon[i]),
                    float(self.quality_q[i]),
                    {k: float(v[i]) for k, v in self.extras.items()},
                )
            )
        return out

    @classmethod
    def concatenate(cls, parts: list[GraspDataset], metadata: dict) -> GraspDataset:
        """Join datasets in order (same columns) under new metadata."""
        recs = [r for p in parts for r in p.records()]
        if not parts:
            _fail("nothing to concatenate")
        return cls.from_records(
            recs, metadata, parts[0].joints.shape[1], parts[0].joint_angles.shape[1]
        )

    def above_quality_quantile(self, quantile: float) -> GraspDataset:
        """The grasps whose epsilon is at least its ``quantile`` quantile, in order.

        Weak force closure (small epsilon) is force closure all the same, but it does not hold
        a real object: replayed through the lift test, the lowest quarter of the Barrett shoe's
        training grasps held 4 of 20, the highest quarter 19 of 20 (docs/results.md). A model
        fitted to the kept grasps plans stronger ones. The metadata gain ``quality_filter``:
        ``{quantile, min_epsilon, kept, of}``.

        Raises
        ------
        DatasetError
            When ``quantile`` is not in [0, 1), or the dataset is empty.
        """
        q = float(quantile)
        if not (0.0 <= q < 1.0):
            _fail(f"the quality quantile must be in [0, 1), got {quantile!r}")
        if len(self) == 0:
            _fail("an empty dataset has no quality quantile")
        threshold = float(np.quantile(self.epsilon, q))
        keep = [r for r, e in zip(self.records(), self.epsilon, strict=True) if e >= threshold]
        meta = dict(self.metadata)
        meta["quality_filter"] = {
            "quantile": q,
            "min_epsilon": threshold,
            "kept": len(keep),
            "of": len(self),
        }
        return GraspDataset.from_records(
            keep, meta, self.joints.shape[1], self.joint_angles.shape[1]
        )

    # ------------------------------------------------------------ files

    def save(self, path: str | os.PathLike) -> None:
        """Write the dataset atomically (temporary file, then rename).

        The archive is byte-for-byte a function of the contents: members in a fixed order with
        a fixed timestamp, so that equal datasets give equal files.
        """
        path = Path(path)
        arrays = {name: getattr(self, name) for name in ARRAYS}
        timing = {k: v for k, v in sorted(self.extras.items()) if k in TIMING_EXTRAS}
        arrays |= {
            _EXTRA_PREFIX + k: v for k, v in sorted(self.extras.items()) if k not in TIMING_EXTRAS
        }
        meta = json.dumps(self.metadata, sort_keys=True, allow_nan=False)
        arrays["metadata"] = np.array(meta)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name, arr in arrays.items():
                member = io.BytesIO()
                np.lib.format.write_array(member, np.asarray(arr, order="C"), allow_pickle=False)
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, member.getvalue())
        archive = buf.getvalue()
        side = timings_path(path)
        # The sidecar first: a crash between the two renames leaves a stale sidecar, which the
        # loader ignores (its hash is not the file's), never a dataset with wrong timings.
        if timing:
            doc = {
                "dataset": path.name,
                "dataset_sha256": hashlib.sha256(archive).hexdigest(),
                "summary": {k: _summary(v) for k, v in timing.items()},
                "per_grasp": {k: v.tolist() for k, v in timing.items()},
            }
            write_text(side, json.dumps(doc, indent=1, allow_nan=False))
        else:
            side.unlink(missing_ok=True)
        write_bytes(path, archive)

    @classmethod
    def load(cls, path: str | os.PathLike) -> GraspDataset:
        """Read and validate a dataset file; raises :class:`DatasetError` when malformed."""
        path = Path(path)
        if not path.is_file():
            raise DatasetError(f"no dataset file at {path}")
        # np.load guesses the format from the first bytes and calls anything it does not
        # recognize pickled data; a dataset is always a zip archive of .npy members.
        if not zipfile.is_zipfile(path):
            raise DatasetError(
                f"{path} is not a readable dataset archive: not an npz file (a zip archive of "
                ".npy arrays, docs/dataset-format.md)"
            )
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
            raise DatasetError(f"{path} is not a readable dataset archive: {exc}") from None
        missing = [k for k in (*ARRAYS, "metadata") if k not in data]
        if missing:
            raise DatasetError(f"{path} lacks arrays {missing}")
        raw = np.asarray(data["metadata"])
        if raw.dtype.kind != "U" or raw.size != 1:
            raise DatasetError(f"{path}: metadata must be one JSON string")
        try:
            meta = json.loads(str(raw.reshape(-1)[0]))
        except json.JSONDecodeError as exc:
            raise DatasetError(f"{path}: metadata is not JSON: {exc}") from None
        if meta.get("format_version") != FORMAT_VERSION:
            raise DatasetError(
                f"{path}: format_version {meta.get('format_version')!r}, "
                f"this reader knows {FORMAT_VERSION}"
            )
        extras = {
            k[len(_EXTRA_PREFIX) :]: v for k, v in data.items() if k.startswith(_EXTRA_PREFIX)
        }
        extras |= _load_timings(path, len(data["hand_pose"]))
        return cls(**{k: data[k] for k in ARRAYS}, metadata=meta, extras=extras)


def _load_timings(path: Path, n: int) -> dict[str, np.ndarray]:
    """The timing extras of ``path`` from its sidecar, when it belongs to this very file.

    A missing, unreadable or stale sidecar (its ``dataset_sha256`` is not the file's) gives
    no timings: they are measurements, never needed to use the dataset.
    """
    side = timings_path(path)
    if not side.is_file():
        return {}
    try:
        doc = json.loads(side.read_text())
        if doc.get("dataset_sha256") != hashlib.sha256(path.read_bytes()).hexdigest():
            return {}
        out = {k: np.asarray(v, dtype=float) for k, v in doc["per_grasp"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}
    return {k: v for k, v in out.items() if k in TIMING_EXTRAS and v.shape == (n,)}
