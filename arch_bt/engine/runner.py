"""Run one episode: tick the tree at the control rate, one ``backend.step()`` per tick, until
the root succeeds or fails or the horizon (default 25,000 ticks = 200 s at 125 Hz) is reached.

An expected failure anywhere ends as a FAILURE with a reason in the result and the trace. An
unexpected exception in the engine loop is also recorded (reason ``engine_error``) and logged
with its traceback, so one broken episode does not kill a suite.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from py_trees import common

from arch_bt.engine.arbiter import Arbiter, ArbiterPolicy
from arch_bt.engine.build import EngineTree
from arch_bt.engine.context import EngineContext
from arch_bt.engine.trace import TRACE_SCHEMA, TraceWriter, code_version
from arch_bt.reasons import Reason

log = logging.getLogger(__name__)
Status = common.Status

DEFAULT_HORIZON = 25_000


@dataclass(frozen=True)
class EpisodeResult:
    status: str  # "success" | "failure"
    reason: str  # "" on success; e.g. "horizon", "engine_error", or the root's feedback
    ticks: int
    sim_time: float
    wall_s: float
    decisions: int
    primitives: int

    @property
    def ok(self) -> bool:
        return self.status == "success"


#: ticks between two compact ``state`` lines (12.5 Hz at 125 Hz control: an insertion of 2 s
#: gets 25 points, where the 1 Hz snapshots give it two)
STATE_EVERY = 10


class Tracer:
    """Watches the tree after every tick: status transitions of every node, the nodes' events,
    periodic world snapshots and a compact robot state. Hooks in from outside; nodes never
    write the trace."""

    def __init__(self, writer: TraceWriter | None, tree: EngineTree, ctx: EngineContext,
                 snapshot_every: int = 125, state_every: int = STATE_EVERY):
        self.writer, self.tree, self.ctx = writer, tree, ctx
        self.snapshot_every = snapshot_every
        self.state_every = state_every
        self._nodes = [tree.behaviours[i] for i in sorted(tree.behaviours)]
        self._last = [Status.INVALID] * len(self._nodes)
        self.counts = {"decision": 0, "primitive_start": 0}

    def header(self, **info: Any) -> None:
        if self.writer is None:
            return
        nodes = [{"id": n.id, "name": n.name, "type": n.type, "parent": n.parent,
                  "detail": n.detail, "where": n.where} for n in self.tree.info.values()]
        self.writer.write({"type": "header", "schema": TRACE_SCHEMA, "tree": self.tree.definition.file,
                           "tree_name": self.tree.definition.name, "task": self.ctx.task.name,
                           "control_dt": self.ctx.clock.dt, "world": getattr(
                               self.ctx.world, "source", "?"), "code": code_version(),
                           "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **info,
                           "goals": self._goals(), "nodes": nodes})

    def _goals(self) -> dict[str, Any]:
        """Each movable part's nominal goal pose (what a viewer measures distances to)."""
        task = self.ctx.task
        try:
            return {n: task.goal_pose(n) for n in task.movable_parts}
        except Exception as e:  # noqa: BLE001 - a header must never end an episode
            log.warning("trace header without goal poses: %s", e)
            return {}

    def after_tick(self) -> None:
        clock = self.ctx.clock
        statuses = [b.status for b in self._nodes]
        w = self.writer
        if statuses != self._last:
            for i, (a, b) in enumerate(zip(self._last, statuses)):
                if a is not b and w is not None:
                    beh = self._nodes[i]
                    w.write({"type": "status", "tick": clock.tick, "t": round(clock.time, 4),
                             "node": i, "from": a.name, "to": b.name,
                             "msg": beh.feedback_message})
            self._last = statuses
        for ev in self.ctx.events.drain():
            if ev.kind in self.counts:
                self.counts[ev.kind] += 1
            if w is not None:
                w.write({"type": ev.kind, "tick": ev.tick, "t": round(ev.tick * clock.dt, 4),
                         "node": self.tree.ids.get(id(ev.node)), **ev.data})
                if ev.kind in ("primitive_start", "primitive_end"):
                    # what the robot believed, and the truth, as each primitive starts and ends
                    # (the report's estimation-error table reads these)
                    self.snapshot(at=f"{ev.data.get('skill')} {ev.kind.split('_')[1]}",
                                  part=(ev.data.get("params") or {}).get("part"))
        if w is not None and self.snapshot_every and clock.tick % self.snapshot_every == 0:
            self.snapshot()
        if w is not None and self.state_every and clock.tick % self.state_every == 0:
            self.state()

    def state(self) -> None:
        """A compact ``state`` line: EE position (m, 0.1 mm), gripper width (m), force (N) and
        the held part's position; about 100 bytes."""
        if self.writer is None:
            return
        be, ctx = self.ctx.backend, self.ctx
        rec: dict[str, Any] = {"type": "state", "tick": ctx.clock.tick,
                               "t": round(ctx.clock.time, 4)}
        try:
            f = be.wrench()
            rec.update(xyz=[round(float(x), 4) for x in be.ee_pose().position],
                       g=round(float(be.gripper_width()), 5),
                       f=[round(float(x), 2) for x in f[:3]])
            held = ctx.world.state.held
            if held is not None:
                rec.update(held=held,
                           hp=[round(float(x), 4) for x in be.body_pose(held).position])
        except Exception as e:  # noqa: BLE001 - a state line must never end an episode
            rec["error"] = f"{type(e).__name__}: {e}"
        self.writer.write(rec)

    def snapshot(self, at: str | None = None, part: str | None = None) -> None:
        if self.writer is None:
            return
        be, ctx = self.ctx.backend, self.ctx
        names = [*ctx.task.movable_parts]
        rec: dict[str, Any] = {"type": "snapshot", "tick": ctx.clock.tick,
                               "t": round(ctx.clock.time, 4)}
        if at is not None:
            rec.update(at=at, part=part)
        try:
            rec.update(parts={n: be.body_pose(n) for n in names}, ee=be.ee_pose(),
                       wrench=be.wrench(), gripper=be.gripper_width(),
                       held=ctx.world.state.held, done=sorted(ctx.world.state.done))
            if getattr(ctx.world, "source", "ground_truth") != "ground_truth":
                rec["estimated"] = {n: ctx.world.part_pose(n) for n in names}
                rec["sources"] = {n: ctx.world.pose_source(n) for n in names}
                checks = ctx.world.camera_checks()
                if checks:
                    rec["checks"] = checks
        except Exception as e:  # noqa: BLE001 - a snapshot must never end an episode
            rec["error"] = f"{type(e).__name__}: {e}"
        self.writer.write(rec)


def run_episode(tree: EngineTree, ctx: EngineContext,
                policies: ArbiterPolicy | Mapping[str, ArbiterPolicy] | None = None, *,
                horizon: int = DEFAULT_HORIZON, trace: TraceWriter | None = None,
                snapshot_every: int = 125, state_every: int = STATE_EVERY,
                observers: Sequence[Callable[[], None]] = (), **header: Any) -> EpisodeResult:
    """Bind ``tree`` to ``ctx`` and tick it to the end. ``header`` goes into the trace header
    (seed, policy name, ...); ``observers`` are called after every tick (a demonstration
    recorder samples the robot there). The tree is shut down (anything running halted) at the
    end."""
    tree.bind(ctx, policies)
    tracer = Tracer(trace, tree, ctx, snapshot_every, state_every)
    if "policy" not in header and policies is not None:
        header["policy"] = (getattr(policies, "name", "?") if not isinstance(policies, Mapping)
                            else {k: getattr(p, "name", "?") for k, p in policies.items()})
    tracer.header(horizon=horizon, **header)
    root, be, clock = tree.root, ctx.backend, ctx.clock
    t0 = time.perf_counter()
    status, reason = "failure", ""
    try:
        while True:
            for _ in root.tick():
                pass
            tracer.after_tick()
            for observe in observers:
                observe()
            if root.status == Status.SUCCESS:
                status = "success"
                break
            if root.status == Status.FAILURE:
                reason = root.feedback_message or _deepest_failure(tree)
                break
            if clock.tick + 1 >= horizon:
                reason = f"{Reason.HORIZON}: still running after {horizon} ticks"
                root.stop(Status.INVALID)  # halts the running primitive: the arm stops
                tracer.after_tick()
                break
            be.step()
            clock.tick += 1
    except Exception as e:  # noqa: BLE001 - recorded, logged, and the suite goes on
        log.exception("engine loop failed at tick %d", clock.tick)
        reason = f"{Reason.ENGINE_ERROR}: {type(e).__name__}: {e}"
        try:
            if root.status == Status.RUNNING:
                root.stop(Status.INVALID)
        except Exception:  # noqa: BLE001
            log.exception("halting the tree after an engine error failed")
    finally:
        tree.shutdown()
    wall = time.perf_counter() - t0
    result = EpisodeResult(status, reason, clock.tick + 1, round(clock.time, 4), wall,
                           tracer.counts["decision"], tracer.counts["primitive_start"])
    if trace is not None:
        tracer.snapshot()
        trace.write({"type": "result", "status": status, "reason": reason, "ticks": result.ticks,
                     "t": result.sim_time, "wall_s": round(wall, 3),
                     "decisions": result.decisions, "primitives": result.primitives,
                     "done": sorted(ctx.world.state.done)})
    return result


def _deepest_failure(tree: EngineTree) -> str:
    """The reason of the failure that failed the root: follow the failed child down."""
    node, msg = tree.root, ""
    while True:
        if node.feedback_message:
            msg = f"{node.name}: {node.feedback_message}"
        failed = [c for c in node.children if c.status == Status.FAILURE]
        if not failed:
            return msg
        cur = getattr(node, "current_child", None)
        if cur is None and isinstance(node, Arbiter):
            # the arbiter failed on its own account (its policy gave up, or a budget ran out):
            # options still FAILED from earlier attempts are not why
            return msg
        node = cur if cur in failed else failed[-1]
