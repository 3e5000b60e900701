"""How far the robot's beliefs were from the truth when it acted: the estimation-error table of
a perception suite, read from its traces.

Each trace has a snapshot as every primitive starts and ends (``at``: "GRASP start", ...) with
the true poses (``parts``), the believed ones (``estimated``) and where each belief came from
(``sources``: camera, hand, assembled, released, fixed). The table has a row per moment, role
and source:

- ``GRASP start / part``: the pose the grasp is planned on;
- ``GRASP end / part``: the part in the hand, as the grasp booked it;
- ``INSERT start / part``: the held part (its pose in the hand carries the goal's offset);
- ``INSERT start / receptacle``: the part the goal is read from (a fixed base has no error);

with the median and 90th percentile of the position error (mm), its horizontal and vertical
parts, and the rotation error modulo the part's symmetry (deg; a square leg turned a quarter, or
a hexagon peg upside down, is no error; without the task's symmetries, the tilt between the part
axes). Ground truth is read here only to score.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from arch_bt.geometry import Pose, symmetric_rotation_angle

MOMENTS = ("GRASP start", "GRASP end", "INSERT start")


def _pose(v) -> Pose:
    return Pose(tuple(v[:3]), tuple(v[3:7]))


#: a part's symmetry for the rotation error: (z order, flip rotation or None)
Symmetry = tuple[int, "np.ndarray | None"]


def pose_error(belief, truth, symmetry: Symmetry | None = None
               ) -> tuple[float, float, float, float]:
    """(position m, horizontal m, vertical m (believed - true), rotation rad) of one belief;
    the rotation modulo ``symmetry``, or the tilt of the part axes without it."""
    b, t = _pose(belief), _pose(truth)
    d = b.p - t.p
    if symmetry is None:
        c = float(np.clip(b.rotation[:, 2] @ t.rotation[:, 2], -1.0, 1.0))
        rot = float(np.arccos(c))
    else:
        rot = symmetric_rotation_angle(b.rotation, t.rotation, symmetry[0], symmetry[1])
    return float(np.linalg.norm(d)), float(np.linalg.norm(d[:2])), float(d[2]), rot


def trace_samples(path: str | Path, receptacles: Mapping[str, str],
                  symmetries: Mapping[str, Symmetry] | None = None) -> list[dict[str, Any]]:
    """One sample per (snapshot at a moment, role) of a trace."""
    out = []
    for line in Path(path).read_text().splitlines():
        rec = json.loads(line)
        if rec.get("type") != "snapshot" or rec.get("at") not in MOMENTS:
            continue
        part = rec.get("part") or rec.get("held")
        est, truth, src = rec.get("estimated") or {}, rec.get("parts") or {}, rec.get("sources") or {}
        roles = [("part", part)]
        if rec["at"] == "INSERT start" and part in receptacles:
            roles.append(("receptacle", receptacles[part]))
        for role, name in roles:
            if name is None or name not in est or name not in truth:
                continue
            e, h, v, rot = pose_error(est[name], truth[name], (symmetries or {}).get(name))
            out.append({"t": rec.get("t"), "at": rec["at"], "role": role, "part": name,
                        "source": src.get(name, "?"), "err_m": e, "xy_m": h, "z_m": v,
                        "rot_rad": rot})
    return out


def error_table(samples: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = defaultdict(list)
    for s in samples:
        groups[(s["at"], s["role"], s["source"])].append(s)
    rows = []
    order = {m: i for i, m in enumerate(MOMENTS)}
    for (at, role, source), ss in sorted(groups.items(), key=lambda kv: (order[kv[0][0]], kv[0][1], kv[0][2])):
        e = np.array([s["err_m"] for s in ss]) * 1e3
        rows.append({"at": at, "role": role, "source": source, "n": len(ss),
                     "median_mm": float(np.median(e)), "p90_mm": float(np.percentile(e, 90)),
                     "max_mm": float(e.max()),
                     "median_xy_mm": float(np.median([s["xy_m"] * 1e3 for s in ss])),
                     "median_z_mm": float(np.median([s["z_m"] * 1e3 for s in ss])),
                     "median_rot_deg": float(np.degrees(np.median([s["rot_rad"] for s in ss]))),
                     "p90_rot_deg": float(np.degrees(np.percentile([s["rot_rad"] for s in ss], 90)))})
    return rows


def suite_error_table(trace_paths: Iterable[str | Path | None], receptacles: Mapping[str, str],
                      symmetries: Mapping[str, Symmetry] | None = None) -> list[dict[str, Any]]:
    samples = []
    for p in trace_paths:
        if p is not None and Path(p).exists():
            samples += trace_samples(p, receptacles, symmetries)
    return error_table(samples)


def task_symmetries(task: Any) -> dict[str, Symmetry]:
    """Each movable part's (z order, flip rotation) from its geometry."""
    out = {}
    for n in task.movable_parts:
        g = task.geometry(n)
        out[n] = (g.z_symmetry_order, None if g.flip is None else g.flip.rotation)
    return out


__all__ = ["MOMENTS", "error_table", "pose_error", "suite_error_table", "task_symmetries",
           "trace_samples"]
