"""The hand's closing program run in the scene: approach the object, close the fingers stage by
stage until contact (conservative advancement, see :mod:`graspgmm.sim.scene`).

:class:`ClosingProgram` is the part of :class:`graspgmm.sim.scene.Scene` that moves the hand; the
scene provides the distances it steps by.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from graspgmm.hands.base import HandError

__all__ = ["ClosingProgram"]


def _rotate(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate ``v`` (3,) by the unit quaternion ``quat`` (x, y, z, w)."""
    m = np.asarray(pb.getMatrixFromQuaternion(list(map(float, quat)))).reshape(3, 3)
    return m @ v


class ClosingProgram:
    """Approach and finger closing of a :class:`~graspgmm.sim.scene.Scene` (its base class)."""

    def approach(self, max_travel: float = 0.1, max_retreat: float = 0.05) -> float | None:
        """Move the palm along its z axis until the hand touches the object (GraspIt!-style).

        If the hand starts in penetration it first backs off along -z, by at most
        ``max_retreat``, to the nearest free pose; then it advances by at most ``max_travel``
        until a link is within ``contact_tolerance``. Joints do not move.

        Returns
        -------
        float or None
            Signed travel along z (m; negative = net retreat), or None when no free pose lies
            within ``max_retreat``.
        """
        pose = self.palm_pose()
        z = _rotate(pose[3:], np.array([0.0, 0, 1]))
        links = list(self._link_index.values())
        tol, step_min = self.contact_tolerance, self.max_step_travel

        def at(t: float) -> float:
            self.set_palm_pose(np.r_[pose[:3] + t * z, pose[3:]])
            return self._min_link_distance(links)

        t = 0.0
        if at(0.0) < 0:
            lo = None
            for back in np.arange(1, int(np.ceil(max_retreat / step_min)) + 1) * step_min:
                if at(-min(back, max_retreat)) >= 0:
                    lo = -min(back, max_retreat)
                    break
            if lo is None:
                at(0.0)
                return None
            hi = lo + step_min  # penetrating
            while hi - lo > 0.25 * tol:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if at(mid) >= 0 else (lo, mid)
            at(lo)
            return lo
        lo, hi = 0.0, None
        for _ in range(200):
            d = at(t)
            if d < 0:
                hi = t
            elif d <= tol:
                return t
            else:
                lo = t
            if hi is not None:
                if hi - lo < 0.25 * tol:
                    at(lo)
                    return lo
                t = 0.5 * (lo + hi)
            elif t >= max_travel:
                return t
            else:
                t = min(t + max(d - 0.5 * tol, step_min), max_travel)
        at(lo)
        return lo

    def close_fingers(self, max_rounds: int = 300) -> np.ndarray:
        """Close every finger by its closing program until contact or joint limits.

        Returns
        -------
        ndarray, shape (n_all,)
            Joint angles at the end.
        """
        hand = self.hand
        q = self._q.copy()
        lower, upper = hand.lower, hand.upper
        tol = self.contact_tolerance
        fingers = []
        for f in hand.fingers:
            fingers.append({"f": f, "stage": -1, "done": False})
        for st in fingers:
            self._next_stage(st, q)
        for _ in range(max_rounds):
            active = [st for st in fingers if not st["done"]]
            if not active:
                break
            for st in active:
                q[st["idx"]] = self._stage_joints(st, lower, upper)
            self.set_joints(q)
            bound = self.link_distances(hull=True)
            # Only links within tol of the hull can be within tol of the object; the exact
            # concave-mesh query is the expensive one, so ask it link by link for those only.
            exact: dict[int, float] = {}
            for st in active:
                for li in st["moving"]:
                    if bound.get(li, np.inf) <= tol:
                        for _, _, _, dc in self.closest_points(tol, link=li):
                            exact[li] = min(exact.get(li, np.inf), dc)
            for st in active:
                # Exact distance where within tol, otherwise the hull's lower bound (at least
                # tol, since the exact query found nothing nearer).
                dl = {
                    li: exact[li]
                    if li in exact
                    else max(bound.get(li, self.query_margin), 1.5 * tol)
                    for li in st["moving"]
                }
                dmin = min(dl.values())
                if dmin < 0 or (st["hi"] is not None and dmin > tol):
                    # Bisection between the last free parameter and a penetrating one.
                    if dmin < 0:
                        st["hi"], st["hit"] = st["s"], [li for li, d in dl.items() if d < 0]
                    else:
                        st["lo"] = st["s"]
                    if st["hi"] - st["lo"] < st["bis_tol"]:
                        st["s"] = st["lo"]
                        q[st["idx"]] = self._stage_joints(st, lower, upper)
                        self._event(st, q, st["hit"])
                    else:
                        st["s"] = 0.5 * (st["lo"] + st["hi"])
                    continue
                if dmin <= tol:
                    self._event(st, q, [li for li, d in dl.items() if d <= tol])
                    continue
                st["lo"] = st["s"]
                if st["s"] >= st["smax"]:
                    self._next_stage(st, q)  # joint limit reached without contact
                    continue
                step = min((d - 0.5 * tol) / st["v"][li] for li, d in dl.items())
                step = max(step, st["min_step"])
                st["s"] = min(st["s"] + step, st["smax"])
        self.set_joints(np.clip(q, lower, upper))
        return self._q.copy()

    @staticmethod
    def _stage_joints(st: dict, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """The stage's joints at its parameter ``s``: ``q0 + rates * s`` within the limits."""
        idx = st["idx"]
        return np.clip(st["q0"] + st["rates"] * st["s"], lower[idx], upper[idx])

    def _event(self, st: dict, q: np.ndarray, touching: list[int]) -> None:
        stage = st["f"].stages[st["stage"]]
        halt = {self._link_index[n] for n in stage.halt_links}
        switch = {self._link_index[n] for n in stage.switch_links}
        if any(li in halt or li not in switch for li in touching):
            st["done"] = True
        else:
            self._next_stage(st, q)

    def _next_stage(self, st: dict, q: np.ndarray) -> None:
        st["stage"] += 1
        f = st["f"]
        if st["stage"] >= len(f.stages):
            st["done"] = True
            return
        stage = f.stages[st["stage"]]
        names = list(stage.rates)
        idx = np.array([self.hand.joint_index(n) for n in names])
        rates = np.array([stage.rates[n] for n in names])
        # Each joint runs towards the limit its rate's sign points at.
        limit = np.where(rates > 0, self.hand.upper[idx], self.hand.lower[idx])
        q0 = q[idx].copy()
        smax = float(np.min((limit - q0) / rates))
        if smax <= 1e-9:
            self._next_stage(st, q)
            return
        pb_joints = {self._jidx[i]: r for i, r in zip(idx, rates, strict=True)}
        moving, v = [], {}
        for ln in f.links:
            li = self._link_index[ln]
            # A revolute joint moves a point of the link by at most |rate| * (its distance
            # from the joint); a prismatic one by |rate| exactly.
            bound = sum(
                abs(r) * (1.0 if j in self._prismatic else self._reach[li][j])
                for j, r in pb_joints.items()
                if j in self._reach[li]
            )
            if bound > 0:
                moving.append(li)
                v[li] = bound
        if not moving:
            raise HandError(f"finger {f.name!r}: closing stage moves none of its links")
        st.update(
            idx=idx,
            rates=rates,
            q0=q0,
            s=0.0,
            lo=0.0,
            hi=None,
            hit=[],
            smax=smax,
            moving=moving,
            v=v,
            min_step=self.max_step_travel / max(v.values()),
            bis_tol=0.25 * self.contact_tolerance / max(v.values()),
        )

    # ---------------------------------------------------------------- lifecycle
