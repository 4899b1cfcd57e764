#!/usr/bin/env bash
# Installs the wheel in DIST into a fresh venv the way a user would (`pip install graspgmm-*.whl`,
# dependencies from the registry at the versions of LOCK), then checks that planning works there
# with numpy as the only dependency, and that the command line names the extra it lacks.
# Usage: scripts/check-wheel.sh DIST LOCK
set -euo pipefail
dist=$1
lock=$2
python=${PYTHON:-python3}

wheels=("$dist"/graspgmm-*manylinux*.whl)
if [ ! -f "${wheels[0]}" ]; then
  echo "check-wheel: no manylinux wheel in $dist (run make wheel)" >&2
  exit 1
fi
wheel=$(ls -t "${wheels[@]}" | head -n 1)
venv=$(mktemp -d)
trap 'rm -rf "$venv"' EXIT

"$python" -m venv "$venv"
"$venv/bin/python" -m pip install -q --disable-pip-version-check -c "$lock" "$wheel"
echo "check-wheel: installed $(basename "$wheel") ($(du -k "$wheel" | cut -f1) KiB)"

# Nothing but graspgmm and numpy (pip itself and setuptools come with the venv).
extra=$("$venv/bin/python" -m pip list --format=freeze --disable-pip-version-check |
  grep -viE '^(graspgmm|numpy|pip|setuptools)==' || true)
if [ -n "$extra" ]; then
  echo "check-wheel: the base install pulled more than numpy: $extra" >&2
  exit 1
fi
echo "check-wheel: site-packages $(du -sm "$venv/lib" | cut -f1) MB"

# The package's data files are in the wheel: the hand files and the results page's template.
"$python" - "$wheel" <<'PY'
import sys
import zipfile

names = zipfile.ZipFile(sys.argv[1]).namelist()
for want in ("graspgmm/table/results_template.md", "graspgmm/hands/data/"):
    assert any(n.startswith(want) for n in names), f"check-wheel: {want} is not in the wheel"
print("check-wheel: data files present")
PY

# Plan from a model built in memory (no file, no extra): the README's few lines.
(cd "$venv" && "$venv/bin/python" - <<'PY'
import sys

import numpy as np

import graspgmm

from graspgmm.synthetic import random_model

model, _ = random_model(np.random.default_rng(0), k=4, dq=9, dout=1, encoding="rot6")
planner = graspgmm.Planner(model)
grasp = planner.plan(np.array([0.0, 0.05, 0.2, 0, 0, 0, 1.0]), np.array([0, 0, 0, 0, 0, 0, 1.0]))
assert grasp.hand_pose.shape == (7,) and np.all(np.isfinite(grasp.hand_pose)), grasp
assert grasp.joints.shape == (1,) and np.isfinite(grasp.joints[0]), grasp
heavy = {"scipy", "sklearn", "pybullet", "trimesh", "matplotlib"} & set(sys.modules)
assert not heavy, f"planning imported {sorted(heavy)}"
print("check-wheel: planned", np.round(grasp.hand_pose, 4).tolist(), "joints", grasp.joints)
PY
)

"$venv/bin/graspgmm" --version
# A command that needs the simulator says which extra to install, in one line, with status 2.
set +e
msg=$("$venv/bin/graspgmm" generate --hand barrett --object ashtray --candidates 10 --out "$venv/x.npz" 2>&1)
status=$?
set -e
if [ "$status" -ne 2 ] || [ "$(printf '%s\n' "$msg" | wc -l)" -ne 1 ] || ! grep -q "graspgmm\[sim\]" <<<"$msg"; then
  echo "check-wheel: expected one line naming graspgmm[sim] and status 2, got status $status:" >&2
  printf '%s\n' "$msg" >&2
  exit 1
fi
echo "check-wheel: without the sim extra: $msg"
echo "check-wheel: ok"
