"""A WorldModel whose part poses come from perception (arch_bt/world.py's protocol).

Every movable part has a :class:`Belief`: its pose, where that pose came from
(:class:`PoseSource`), the confidence of the estimate behind it, when it was made (sim time), how
much of the part the robot itself hid in that frame, and whether it must be looked at again
before the robot acts on it (``stale``). Fixed parts (the board, a base, the fixture) are where
the task file puts them (the paper's assumption 2). Ground truth is read only by :meth:`score`.

Sources, in the order :meth:`part_pose` trusts them:

- ``fixed``: the task file;
- ``hand``: a part in the gripper is tracked by kinematics, as a robot does: GRASP books its
  grasp with :meth:`grasped`, and from then on its pose is the end effector's composed with it;
- ``assembled``: a part INSERT booked home is where the hand put it, at depth in its joint
  (:meth:`assembled`; the arm's kinematics with the booked grasp);
  a camera estimate does not move it (a camera cannot see how deep a prism sits in its socket),
  it can only contradict it (:meth:`contradicted`);
- ``released``: where the hand left a part it let go of, until the camera sees it again;
- ``camera``: the latest accepted estimate.

A new frame (:meth:`refresh`) replaces a part's belief only with a good estimate (not poor) of a
part the robot does not hide (or, when the belief is only a guess, released or stale, with any
estimate from a clear view): the arm's own pixels are known (a robot renders its own links at
its joint angles; here the renderer's segmentation of the robot body), and an estimate of a part
more than ``max_occlusion`` of whose camera-facing surface the arm covers is biased (measured:
a leg under the closing fingers estimated 10 mm low and *not* flagged poor; GRASP booked the
grasp from it and INSERT then pushed the leg's true tip onto the base's rim). A part asked for
but not seen well keeps its belief, marked ``stale``: :meth:`needs_look` tells a primitive to
move the arm out of the view and look again before acting on it. An estimate sunk into the
table top, or floating with nothing under it, is first moved onto it (:mod:`perception.support`).

A part in clear view whose estimate is poor for what the view shows (low fitness, a high
residual, a posed model the image contradicts; not only ``ambiguous``, which a view of a part
lying on its side always is) is looked at again in up to ``relooks`` more frames, and the most
confident estimate kept: the sensor's noise differs from frame to frame (measured: an upright
FMB squarecircle estimated upside down in the first frame, poor with low fitness, an
inconsistent view and ambiguous, was right in the next; the privileged oracle, told the part
was upright, found every grasp of the estimate colliding with itself and gave up, FMB 3057).
"""

from __future__ import annotations

import enum
import logging
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from arch_bt.geometry import Pose
from arch_bt.world import AssemblyState
from perception.errors import PartNotPerceived
from perception.estimator import AMBIGUOUS, PoseEstimate, PoseEstimator
from perception.models import model_from_geometry
from perception.sensor import Sensor
from perception.support import Box, onto_table
from perception.symmetry import add_s, pose_error
from perception.verify import dilate, facing_points
from perception.cloud import project

log = logging.getLogger(__name__)

#: (m, rad) how far a held part's pose may be off: the grasp is booked from one estimate, whose
#: error bound (p95) is 4 mm and 5 deg (bench/pose_eval.py, with the noise model on)
HELD_POSE_UNCERTAINTY = (0.004, math.radians(5.0))
#: fraction of a part's camera-facing surface the robot may hide in a frame whose estimate of
#: that part is still trusted to replace the belief
MAX_OCCLUSION = 0.05
#: more frames asked for a poor estimate of a part in clear view (see the module docstring)
RELOOKS = 2
#: (lateral m, along-axis m, tilt rad) a good, unhidden estimate of an assembled part this far
#: from its booked pose contradicts the booking: the part is not where INSERT left it. The
#: along-axis bound is loose: a camera cannot see how deep a prism sits in its socket (its
#: re-estimates of seated legs slid 5-15 mm along the axis), but a part sprung off its joint is
#: tilted, beside it, or a joint's depth above it.
CONTRADICTION = (0.006, 0.018, math.radians(10.0))
ROBOT_BODY = "robot"
#: (m) how far beyond the open fingers a part may still be in the hand (finger length, the
#: part sticking out of the grasp)
HAND_REACH = 0.05


class PoseSource(str, enum.Enum):
    """Where a belief's pose came from (see the module docstring)."""

    FIXED = "fixed"
    HAND = "hand"
    ASSEMBLED = "assembled"
    RELEASED = "released"
    CAMERA = "camera"


@dataclass(frozen=True)
class Belief:
    """What the robot believes about one part's pose, and why."""

    pose: Pose | None
    source: PoseSource
    confidence: float  # of the estimate behind the pose (1 for fixed and assembled parts)
    stamp: float  # sim time (s) the pose was last set or confirmed
    occlusion: float = 0.0  # fraction the robot hid of the part when it was last looked for
    stale: bool = False  # asked for and not seen well since: look again before acting on it

    def to_json(self) -> dict:
        return {"source": self.source.value, "confidence": round(self.confidence, 3),
                "stamp": round(self.stamp, 3), "occlusion": round(self.occlusion, 3),
                "stale": self.stale}


class _TrackingState(AssemblyState):
    """Assembly state that tells its world the moment ``held`` changes."""

    def __init__(self, on_held_change, base: AssemblyState | None = None):
        super().__init__(set(base.done) if base else set(), base.held if base else None)
        object.__setattr__(self, "_on_held_change", on_held_change)

    def __setattr__(self, key, value):
        old = getattr(self, "held", None) if key == "held" else None
        super().__setattr__(key, value)
        if key == "held" and value != old and hasattr(self, "_on_held_change"):
            self._on_held_change(old, value)


def _box_of_fixed(task, name: str) -> Box:
    lo, hi = task.geometry(name).bounds()
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    return Box.of(task.fixed_pose(name).transform_points(corners))


class PerceptionWorld:
    source = "perception"

    def __init__(self, backend, task, sensor: Sensor | None = None,
                 estimator: PoseEstimator | None = None, state: AssemblyState | None = None,
                 max_occlusion: float = MAX_OCCLUSION, unbook_after: int | None = None,
                 relooks: int = RELOOKS):
        self._backend = backend
        self._task = task
        self.sensor = sensor if sensor is not None else Sensor()
        self.estimator = estimator if estimator is not None else PoseEstimator(
            {n: model_from_geometry(task.geometry(n)) for n in task.movable_parts})
        self.max_occlusion = float(max_occlusion)
        if relooks < 0:
            raise ValueError(f"relooks must be at least 0, got {relooks}")
        self.relooks = int(relooks)  # more frames for a poor estimate in clear view
        #: how many good camera checks in a row must contradict an assembled part before its
        #: booking is withdrawn (None: never). Off by default: measured on the Stool with a
        #: single check, 2 of 10 trials had a seated foot "seen" 88.7 deg tilted or 64.8 mm along
        #: its leg by estimates not flagged poor (both truly home), and the withdrawn bookings
        #: failed the trials; the checks are recorded either way (``camera_checks``)
        if unbook_after is not None and unbook_after < 1:
            raise ValueError(f"unbook_after must be at least 1 or None, got {unbook_after}")
        self.unbook_after = unbook_after
        self._checked: dict[str, tuple[PoseEstimate, float]] = {}  # its last seen check's estimate
        self.state = _TrackingState(self._held_changed, state)
        self._estimates: dict[str, PoseEstimate] = {}
        self._beliefs: dict[str, Belief] = {}
        self._tcp_from_held: Pose | None = None  # grasp of the held part
        self._seen: set[str] = set()  # parts the last refresh observed well
        self._last_check: dict[str, dict] = {}  # assembled parts: the last camera check
        self.frames = 0
        self._first: tuple[Any, list[PoseEstimate]] | None = None  # the first frame, estimates
        #: world boxes of the fixed parts, which a free part may rest on
        self._fixed_boxes = [_box_of_fixed(task, n) for n in task.fixed_parts]
        self.refresh()

    def first_frame_image(self) -> np.ndarray | None:
        """The first camera frame beside the same frame with the first estimates drawn over it
        ((H, 2W + 8, 3) uint8), for a trial's viewer; None before any frame."""
        if self._first is None:
            return None
        from arch_bt.imageio import hstack
        from perception.draw import draw_estimates

        obs, estimates = self._first
        overlay = draw_estimates(obs.rgb, obs.intrinsics, obs.world_from_camera, estimates,
                                 self.estimator.models)
        return hstack([obs.rgb, overlay])

    # ------------------------------------------------------------------ bookkeeping
    def _now(self) -> float:
        return float(getattr(self._backend, "sim_time", 0.0))

    def _held_changed(self, old: str | None, new: str | None) -> None:
        ee = self._backend.ee_pose()
        if old is not None and self._tcp_from_held is not None:
            b = self._beliefs.get(old)
            if b is None or b.source is not PoseSource.ASSEMBLED:
                self._beliefs[old] = Belief(ee @ self._tcp_from_held, PoseSource.RELEASED,
                                            b.confidence if b else 0.0, self._now())
        self._tcp_from_held = None
        if new is not None:
            b = self._beliefs.get(new)
            if b is not None and b.pose is not None:
                self._tcp_from_held = ee.inverse() @ b.pose
            else:
                log.warning("perception: %s is held but was never estimated; using its grasp site",
                            new)
                from arch_bt.grasp import part_in_tcp

                self._tcp_from_held = part_in_tcp(self._task.geometry(new).sites["grasp"])

    def occlusion(self, obs, pose: Pose, name: str) -> float:
        """Fraction of ``name``'s camera-facing surface at ``pose`` that the robot covers in
        ``obs`` (robot pixels in front of the part's surface)."""
        robot = obs.masks.get(ROBOT_BODY)
        if robot is None or not robot.any():
            return 0.0
        model = self.estimator.models[name]
        F = facing_points(model, pose.matrix(), obs.world_from_camera[:3, 3])
        if len(F) == 0:
            return 0.0
        if len(F) > 400:
            F = F[np.linspace(0, len(F) - 1, 400).astype(int)]
        uv, z = project(F, obs.intrinsics, obs.world_from_camera)
        H, W = robot.shape
        col, row = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
        inside = (col >= 0) & (col < W) & (row >= 0) & (row < H) & (z > 0)
        hid = np.zeros(len(F), bool)
        r, c = row[inside], col[inside]
        # the robot's pixels grown by two: a learned segmenter's masks are eroded at the edges
        m = dilate(robot, 2)
        hid[np.nonzero(inside)[0]] = m[r, c] & (obs.depth[r, c] < z[inside] - 0.002)
        return float(hid.mean())

    def refresh(self, names: list[str] | None = None) -> None:
        """Capture a new frame and re-estimate ``names`` (default: every movable part). A part
        in the hand keeps its kinematic pose; an assembled part is only checked (see the module
        docstring)."""
        todo = list(self._task.movable_parts) if names is None else list(names)
        unknown = [n for n in todo if n not in self.estimator.models]
        if unknown:
            raise PartNotPerceived(f"no model for {unknown}; perceivable parts: "
                                   f"{sorted(self.estimator.models)}")
        obs = self.sensor.capture(self._backend)
        self.frames += 1
        now = self._now()
        raw = {n: self.estimator.estimate(obs, n) for n in todo}
        raw = self._look_again(obs, raw)
        if self._first is None:
            self._first = (obs, list(raw.values()))
        bodies = self._support_bodies(raw)
        for n in todo:
            e = self._on_support(raw[n], bodies)
            last = self._beliefs.get(n)
            # how much of the part the arm hides: where the camera found it, else (nothing
            # found) where it was believed to be. Never the old pose of a part found elsewhere:
            # a foot that slipped out of the hand was kept at the hand's pose, 0.5 m away,
            # through eight failed grasps because the arm "hid" that empty spot.
            at = e.pose if e.pose is not None else (last.pose if last is not None else None)
            hidden = self.occlusion(obs, at, n) if at is not None else 0.0
            good = e.pose is not None and not e.poor and hidden <= self.max_occlusion
            if good:
                self._seen.add(n)
            else:
                self._seen.discard(n)
            if n == self.state.held and self._tcp_from_held is not None:
                continue  # tracked by the hand
            if last is not None and last.source is PoseSource.ASSEMBLED:
                self._check_assembled(n, e, hidden, good)
                continue
            clear_but_poor = (e.pose is not None and e.poor and hidden <= self.max_occlusion
                              and last is not None and (last.stale or last.source
                                                        is PoseSource.RELEASED))
            if clear_but_poor:
                # a clear view gives only a poor estimate, but what it replaces is a guess (where
                # the hand let go, or a pose asked for and not confirmed): the part may have
                # fallen since (an FMB peg tipped over in the fixture was grasped, and missed,
                # four times at the pose where the hand had released it); the camera's pose,
                # with its low confidence, is the better one, and looking again would not help
                log.info("perception: %s seen clearly but poorly (%s); taking the camera's pose "
                         "over its %s one", n, ", ".join(e.reasons), last.source.value)
                self._estimates[n] = e
                self._beliefs[n] = Belief(e.pose, PoseSource.CAMERA, e.confidence, now, hidden)
                continue
            if not good and last is not None and last.pose is not None:
                # Not seen, seen too little to trust, or hidden by the arm: keep what was known,
                # as a tracker holds its last pose under occlusion, and say it must be looked at
                # again (a poor estimate of a leg half hidden by the fingers was 40-60 mm off).
                why = list(e.reasons) + ([f"robot hides {hidden:.0%}"]
                                         if hidden > self.max_occlusion else [])
                log.info("perception: %s not seen well (%s); keeping its %s pose", n,
                         ", ".join(why), last.source.value)
                self._beliefs[n] = replace(last, occlusion=hidden, stale=True)
                continue
            self._estimates[n] = e
            self._beliefs[n] = Belief(e.pose, PoseSource.CAMERA, e.confidence, now, hidden,
                                      stale=not good)
            if e.poor:
                log.warning("perception: %s is a poor estimate (%s)", n, ", ".join(e.reasons))

    def _look_again(self, obs, raw: dict[str, PoseEstimate]) -> dict[str, PoseEstimate]:
        """``raw`` with each poor estimate of a free part in clear view replaced by the most
        confident of up to ``relooks`` more frames' (see the module docstring)."""
        raw = dict(raw)

        def again(n: str) -> bool:
            e, last = raw[n], self._beliefs.get(n)
            return (e.pose is not None and e.poor and set(e.reasons) - {AMBIGUOUS}
                    and n != self.state.held
                    and not (last is not None and last.source is PoseSource.ASSEMBLED)
                    and self.occlusion(obs, e.pose, n) <= self.max_occlusion)

        for _ in range(self.relooks):
            todo = [n for n in raw if again(n)]
            if not todo:
                break
            frame = self.sensor.capture(self._backend)
            self.frames += 1
            for n in todo:
                e = self.estimator.estimate(frame, n)
                if e.pose is not None and e.confidence > raw[n].confidence:
                    log.info("perception: %s looked at again: confidence %.2f -> %.2f (%s)", n,
                             raw[n].confidence, e.confidence, ", ".join(e.reasons) or "good")
                    raw[n] = e
        return raw

    def _support_bodies(self, frame: dict[str, PoseEstimate]) -> dict[str, Box]:
        """Each movable part's box as this frame estimates it (else as believed), once a
        frame, for :meth:`_on_support`."""
        out: dict[str, Box] = {}
        for n in self._task.movable_parts:
            f = frame.get(n)
            pose = f.pose if f is not None and f.pose is not None else (
                self._beliefs[n].pose if n in self._beliefs else None)
            if pose is not None:
                out[n] = Box.of(pose.transform_points(self.estimator.models[n].points))
        return out

    def _on_support(self, e: PoseEstimate, bodies: dict[str, Box]) -> PoseEstimate:
        """A free part's estimate moved onto the table top when it sank into it, or floats
        with nothing under it (:mod:`perception.support`); what it may rest on, or hang from,
        is the fixed parts, the hand's reach and the other parts' ``bodies``."""
        last = self._beliefs.get(e.name)
        if e.pose is None or e.name == self.state.held or (
                last is not None and last.source is PoseSource.ASSEMBLED):
            return e
        others = list(self._fixed_boxes) + [self._hand_box()] + [
            b for n, b in bodies.items() if n != e.name]
        pose, dz = onto_table(e.pose, self.estimator.models[e.name].points, others)
        if dz == 0.0:
            return e
        log.info("perception: %s estimated %.1f mm %s the table top; moved onto it", e.name,
                 abs(dz) * 1e3, "into" if dz > 0 else "above, with nothing under it,")
        return replace(e, pose=pose, support_dz_m=dz)

    def _hand_box(self) -> Box:
        """The gripper's reach around the TCP: a part there may hang in the fingers (GRASP
        looks at a part it has lifted before booking it held; measured: lowered "onto the table"
        from 77 mm up, it was judged left behind, 13 times in a row on one Stool trial)."""
        w = self._task.workcell.gripper.max_width
        half = np.array([w / 2 + HAND_REACH, w / 2 + HAND_REACH, HAND_REACH])
        c = self._backend.ee_pose().p
        return Box(c - half, c + half)

    def _check_assembled(self, name: str, e: PoseEstimate, hidden: float, good: bool) -> None:
        b = self._beliefs[name]
        # contradicting checks in a row: a check that does not see the part keeps the count
        in_a_row = self._last_check.get(name, {}).get("in_a_row", 0)
        check = {"seen": good, "occlusion": round(hidden, 3), "in_a_row": in_a_row}
        if good:
            d = e.pose.p - b.pose.p
            axis = b.pose.rotation[:, 2]
            along = float(d @ axis)
            lateral = float(np.linalg.norm(d - along * axis))
            tilt = float(np.arccos(np.clip(e.pose.rotation[:, 2] @ axis, -1.0, 1.0)))
            bad = lateral > CONTRADICTION[0] or abs(along) > CONTRADICTION[1] \
                or tilt > CONTRADICTION[2]
            check.update(lateral_m=round(lateral, 4), along_m=round(along, 4),
                         tilt_rad=round(tilt, 4), contradicts=bool(bad))
            self._checked[name] = (e, hidden)
            in_a_row = in_a_row + 1 if bad else 0
            check["in_a_row"] = in_a_row
            if bad and self.unbook_after is not None and in_a_row >= self.unbook_after:
                # the part is not where INSERT left it: the booking is withdrawn, and the
                # camera's pose is the belief from now on
                log.warning("perception: %s booked home but seen %.1f mm beside, %.1f mm along "
                            "and %.1f deg tilted from its goal (%d checks in a row): not "
                            "assembled", name, lateral * 1e3, along * 1e3, math.degrees(tilt),
                            in_a_row)
                self._withdraw(name, e, hidden)
            elif bad:
                log.info("perception: %s booked home, seen %.1f mm beside, %.1f mm along, "
                         "%.1f deg tilted (%d in a row; the booking stands)", name,
                         lateral * 1e3, along * 1e3, math.degrees(tilt), in_a_row)
            else:
                self._beliefs[name] = replace(b, stamp=self._now(), occlusion=hidden)
        self._last_check[name] = check

    def _withdraw(self, name: str, e: PoseEstimate, hidden: float) -> None:
        self.state.mark_undone(name)
        self._estimates[name] = e
        self._beliefs[name] = Belief(e.pose, PoseSource.CAMERA, e.confidence, self._now(), hidden)

    def withdraw(self, name: str) -> None:
        """Withdraw the booking of an assembled part the camera contradicts (its last check):
        not assembled any more, and the camera's pose is the belief from now on."""
        check = self._last_check.get(name)
        if name not in self.state.done or not check or not check.get("contradicts"):
            raise ValueError(f"{name!r} is not a booked part that the camera contradicts")
        self._withdraw(name, *self._checked[name])

    def contradicted(self, name: str) -> dict | None:
        """The last camera check of an assembled part when it contradicted the booking (the
        part is not where INSERT left it), else None."""
        c = self._last_check.get(name)
        return c if c and c.get("contradicts") else None

    def camera_checks(self) -> dict[str, dict]:
        """The last camera check of each part booked home since its booking: seen well or not,
        and if seen, how far from its goal (lateral, along the axis, tilt) and whether that
        contradicts the booking. Goes into the trace's snapshots, so that the check's hits and
        false alarms can be counted against the truth."""
        return {n: dict(c) for n, c in self._last_check.items()}

    def assembled(self, name: str, pose: Pose) -> None:
        """Book ``name`` home at ``pose`` (its goal on the receptacle, as INSERT computed it)."""
        self._beliefs[name] = Belief(pose, PoseSource.ASSEMBLED, 1.0, self._now())
        self._last_check.pop(name, None)
        self._checked.pop(name, None)

    def disassembled(self, name: str) -> None:
        """Withdraw an assembly booking: the part must be found again."""
        b = self._beliefs.get(name)
        if b is not None and b.source is PoseSource.ASSEMBLED:
            self._beliefs[name] = replace(b, source=PoseSource.RELEASED, confidence=0.0,
                                          stale=True)

    def needs_look(self, name: str) -> bool:
        """Whether the robot should look at ``name`` again (the arm out of the view) before
        acting on its pose: never seen, only where the hand left it, or asked for and not seen
        well since."""
        if name in self._task.fixed_parts or name == self.state.held:
            return False
        b = self._beliefs.get(name)
        return b is None or b.pose is None or b.stale or b.source is PoseSource.RELEASED

    def invalidate(self, names: list[str] | None = None) -> None:
        """Mark the camera beliefs of ``names`` (default: every movable part not held and not
        assembled) as needing a new look: something may have moved them."""
        for n in self._task.movable_parts if names is None else names:
            b = self._beliefs.get(n)
            if b is not None and b.source is PoseSource.CAMERA and n != self.state.held:
                self._beliefs[n] = replace(b, stale=True)

    def seen(self, name: str) -> bool:
        """Whether the last refresh of ``name`` gave a usable (seen, not poor, not hidden by the
        robot) estimate."""
        return name in self._seen

    def grasped(self, name: str, tcp_from_part: Pose) -> None:
        """Book ``name`` held with the grasp GRASP measured (see the module docstring)."""
        self.state.held = name
        self._tcp_from_held = tcp_from_part

    @property
    def held_pose_uncertainty(self) -> tuple[float, float]:
        return HELD_POSE_UNCERTAINTY

    def estimate(self, name: str) -> PoseEstimate:
        """The latest accepted camera estimate with its confidence and ``poor`` flag."""
        if name not in self._estimates:
            raise PartNotPerceived(f"no estimate of {name!r}; estimated: {sorted(self._estimates)}")
        return self._estimates[name]

    def belief(self, name: str) -> Belief:
        """The pose of ``name`` the robot acts on, with its source (see the module docstring)."""
        if name in self._task.fixed_parts:
            return Belief(self._task.fixed_pose(name), PoseSource.FIXED, 1.0, 0.0)
        if name == self.state.held and self._tcp_from_held is not None:
            b = self._beliefs.get(name)
            return Belief(self._backend.ee_pose() @ self._tcp_from_held, PoseSource.HAND,
                          b.confidence if b else 0.0, self._now())
        b = self._beliefs.get(name)
        if b is None or b.pose is None:
            e = self._estimates.get(name)
            raise PartNotPerceived(f"{name!r} was not seen" + (
                f" ({', '.join(e.reasons)})" if e is not None and e.reasons else ""))
        return b

    def pose_source(self, name: str) -> str:
        try:
            return self.belief(name).source.value
        except PartNotPerceived:
            return "unknown"

    def part_pose(self, name: str) -> Pose:
        """The believed pose of a part (:meth:`belief`). Raises PartNotPerceived for a part
        never seen."""
        return self.belief(name).pose

    def score(self) -> dict[str, dict[str, float]]:
        """Errors of every belief against the simulator's ground truth (evaluation only)."""
        out = {}
        for n in self._task.movable_parts:
            try:
                b = self.belief(n)
            except PartNotPerceived:
                continue
            truth = self._backend.body_pose(n)
            model = self.estimator.models[n]
            t, r = pose_error(b.pose, truth, model)
            e = self._estimates.get(n)
            out[n] = {"t_m": t, "r_rad": r, "add_s_m": add_s(b.pose, truth, model),
                      "poor": float(e.poor) if e is not None else 1.0, "source": b.source.value}
        return out


__all__ = ["PerceptionWorld", "Belief", "PoseSource", "MAX_OCCLUSION", "CONTRADICTION"]
