"""The dataset format: round trip, determinism of the file, validation errors."""

import json
import zipfile

import numpy as np
import pytest

from graspgmm.dataset import FORMAT_VERSION, DatasetError, GraspDataset, GraspRecord

META = {
    "format_version": FORMAT_VERSION,
    "hand": "barrett",
    "object": "sphere",
    "scale": 1.0,
    "seed": 3,
    "output_joints": ["bh_f1_spread"],
}


def records(n, rng, extras=False):
    out = []
    for _ in range(n):
        q = rng.normal(size=4)
        m = int(rng.integers(2, 6))
        nrm = rng.normal(size=(m, 3))
        out.append(
            GraspRecord(
                hand_pose=np.r_[rng.normal(size=3), q / np.linalg.norm(q)],
                joints=rng.uniform(0, np.pi, 1),
                joint_angles=rng.uniform(0, 1, 8),
                contact_points=rng.normal(size=(m, 3)),
                contact_normals=nrm / np.linalg.norm(nrm, axis=1)[:, None],
                epsilon=float(rng.uniform()),
                quality_q=float(rng.uniform()),
                extras={"solve_time": float(rng.uniform())} if extras else {},
            )
        )
    return out


def test_round_trip_is_exact_and_the_file_deterministic(tmp_path):
    rng = np.random.default_rng(0)
    recs = records(7, rng, extras=True)
    ds = GraspDataset.from_records(recs, META, 1, 8)
    ds.save(tmp_path / "a.npz")
    GraspDataset.from_records(recs, META, 1, 8).save(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    back = GraspDataset.load(tmp_path / "a.npz")
    assert len(back) == 7 and back.metadata == META
    for name in (
        "hand_pose",
        "joints",
        "joint_angles",
        "contact_offsets",
        "contact_points",
        "contact_normals",
        "epsilon",
        "quality_q",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(ds, name))
    np.testing.assert_array_equal(back.extras["solve_time"], ds.extras["solve_time"])
    p, n = back.contacts(3)
    np.testing.assert_array_equal(p, recs[3].contact_points)
    np.testing.assert_array_equal(n, recs[3].contact_normals)
    # Plain npz: numpy reads it without pickle.
    with np.load(tmp_path / "a.npz", allow_pickle=False) as z:
        assert json.loads(str(z["metadata"]))["hand"] == "barrett"


def test_empty_dataset_round_trips(tmp_path):
    ds = GraspDataset.from_records([], META, 1, 8)
    ds.save(tmp_path / "e.npz")
    back = GraspDataset.load(tmp_path / "e.npz")
    assert len(back) == 0 and back.joints.shape == (0, 1)


def test_validation_errors():
    rng = np.random.default_rng(1)
    good = GraspDataset.from_records(records(3, rng), META, 1, 8)
    fields = {
        k: getattr(good, k)
        for k in (
            "hand_pose",
            "joints",
            "joint_angles",
            "contact_offsets",
            "contact_points",
            "contact_normals",
            "epsilon",
            "quality_q",
        )
    }

    def build(**over):
        return GraspDataset(**(fields | over), metadata=over.pop("metadata", META))

    bad_pose = good.hand_pose.copy()
    bad_pose[0, 0] = np.nan
    with pytest.raises(DatasetError, match="non-finite"):
        build(hand_pose=bad_pose)
    with pytest.raises(DatasetError, match="hand_pose"):
        build(hand_pose=good.hand_pose[:, :6])
    unnorm = good.hand_pose.copy()
    unnorm[:, 3:] *= 2
    with pytest.raises(DatasetError, match="unit norm"):
        build(hand_pose=unnorm)
    with pytest.raises(DatasetError, match="contact_points"):
        build(contact_points=good.contact_points[:-1])
    with pytest.raises(DatasetError, match="metadata lacks"):
        GraspDataset(**fields, metadata={"hand": "x"})
    with pytest.raises(DatasetError, match="output_joints"):
        GraspDataset(**fields, metadata=META | {"output_joints": ["a", "b"]})


def test_load_rejects_bad_files(tmp_path):
    with pytest.raises(DatasetError, match="no dataset file"):
        GraspDataset.load(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(DatasetError, match="not a readable"):
        GraspDataset.load(junk)
    partial = tmp_path / "partial.npz"
    np.savez(partial, hand_pose=np.zeros((0, 7)))
    with pytest.raises(DatasetError, match="lacks arrays"):
        GraspDataset.load(partial)
    # An object array would need pickle to load: refused, not executed.
    ds = GraspDataset.from_records([], META, 1, 8)
    ds.save(tmp_path / "ok.npz")
    evil = tmp_path / "evil.npz"
    with zipfile.ZipFile(tmp_path / "ok.npz") as src, zipfile.ZipFile(evil, "w") as dst:
        for item in src.namelist():
            if item != "epsilon.npy":
                dst.writestr(item, src.read(item))
        import io

        buf = io.BytesIO()
        np.lib.format.write_array(buf, np.array([object()], dtype=object), allow_pickle=True)
        dst.writestr("epsilon.npy", buf.getvalue())
    with pytest.raises(DatasetError):
        GraspDataset.load(evil)


def test_timings_live_beside_the_archive(tmp_path):
    """Wall-clock extras go to a sidecar: the archive does not change when only they do."""
    from graspgmm.dataset import timings_path

    rng = np.random.default_rng(1)
    recs = records(5, rng, extras=True)
    for r in recs:
        r.extras["iterations"] = 40.0
    ds = GraspDataset.from_records(recs, META, 1, 8)
    ds.save(tmp_path / "a.npz")
    for r in recs:
        r.extras["solve_time"] += 1.0  # another run: other timings, same grasps
    GraspDataset.from_records(recs, META, 1, 8).save(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    with np.load(tmp_path / "a.npz", allow_pickle=False) as z:
        assert "extra_iterations" in z.files and "extra_solve_time" not in z.files
    side = json.loads(timings_path(tmp_path / "a.npz").read_text())
    assert timings_path(tmp_path / "a.npz").name == "a.timings.json"
    assert side["summary"]["solve_time"]["n"] == 5
    assert set(side["summary"]["solve_time"]) == {"n", "median", "p10", "p90", "max", "mean"}
    back = GraspDataset.load(tmp_path / "a.npz")
    np.testing.assert_array_equal(back.extras["solve_time"], ds.extras["solve_time"])
    np.testing.assert_array_equal(back.extras["iterations"], ds.extras["iterations"])
    # a sidecar that belongs to another file is ignored; without one, no timings
    timings_path(tmp_path / "b.npz").write_text(json.dumps(dict(side, dataset_sha256="0" * 64)))
    assert "solve_time" not in GraspDataset.load(tmp_path / "b.npz").extras
    timings_path(tmp_path / "b.npz").unlink()
    assert set(GraspDataset.load(tmp_path / "b.npz").extras) == {"iterations"}
    # saving without timings removes a stale sidecar
    GraspDataset.from_records(records(2, rng), META, 1, 8).save(tmp_path / "a.npz")
    assert not timings_path(tmp_path / "a.npz").exists()


def test_quality_quantile_keeps_the_strongest_grasps_whole():
    recs = records(40, np.random.default_rng(5), extras=True)
    ds = GraspDataset.from_records(recs, META, 1, 8)
    kept = ds.above_quality_quantile(0.25)
    threshold = np.quantile(ds.epsilon, 0.25)
    want = [i for i in range(len(ds)) if ds.epsilon[i] >= threshold]
    assert len(kept) == len(want) == 30
    for j, i in enumerate(want):  # in order, each grasp with its own contacts and extras
        np.testing.assert_array_equal(kept.hand_pose[j], ds.hand_pose[i])
        for a, b in zip(kept.contacts(j), ds.contacts(i), strict=True):
            np.testing.assert_array_equal(a, b)
        assert kept.extras["solve_time"][j] == ds.extras["solve_time"][i]
    assert kept.metadata["quality_filter"] == {
        "quantile": 0.25,
        "min_epsilon": float(threshold),
        "kept": 30,
        "of": 40,
    }
    assert "quality_filter" not in ds.metadata  # the source is not changed
    assert len(ds.above_quality_quantile(0.0)) == 40


@pytest.mark.parametrize("quantile", [1.0, -0.1, float("nan"), 2])
def test_bad_quality_quantiles_are_errors(quantile):
    ds = GraspDataset.from_records(records(5, np.random.default_rng(0)), META, 1, 8)
    with pytest.raises(DatasetError, match=r"quantile must be in \[0, 1\)"):
        ds.above_quality_quantile(quantile)
    with pytest.raises(DatasetError, match="empty dataset"):
        GraspDataset.from_records([], META, 1, 8).above_quality_quantile(0.5)
