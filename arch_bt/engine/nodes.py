"""The engine's own py_trees behaviours: the primitive leaf, the condition leaf, a sim-time
timeout and ``for_each``. (The arbiter lives in :mod:`arch_bt.engine.arbiter`.)

Lifecycle (py_trees' template method, see STYLE.md): ``__init__`` holds only what an offline
render needs; the engine context arrives through the shared :class:`Runtime` when the tree is
bound to a scene. A primitive leaf

* ``initialise``: resolves its parameters, checks the skill's preconditions (a violation fails
  the leaf at once, the reason in ``feedback_message``) and starts the skill generator;
* ``update``: advances the generator by exactly one control step (the runner steps the backend
  once per tick); when the skill returns, checks its postconditions;
* ``terminate(INVALID)`` (halted by a parent): ``generator.close()`` runs the skill's clean-up,
  then the engine also holds the arm where it is, so a halt always stops the robot.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import py_trees
from py_trees import common

from arch_bt.engine.context import EngineContext, EngineError
from arch_bt.engine.refs import Ref, resolve
from arch_bt.reasons import Reason
from arch_bt.skill import Skill, SkillResult, Violation

log = logging.getLogger(__name__)
Status = common.Status


@dataclass
class Runtime:
    """State shared by every node of one built tree: the context (None while offline) and the
    tree's private blackboard namespace (so two trees never see each other's keys)."""

    namespace: str
    ctx: EngineContext | None = None
    clients: list[Any] = field(default_factory=list)

    def require(self) -> EngineContext:
        if self.ctx is None:
            raise EngineError("the tree is not bound to a scene: call EngineTree.bind(ctx)")
        return self.ctx

    def client(self, name: str) -> py_trees.blackboard.Client:
        c = py_trees.blackboard.Client(name=name)
        self.clients.append(c)
        return c

    def close(self) -> None:
        for c in self.clients:
            c.unregister(clear=True)
        self.clients.clear()


@dataclass(frozen=True)
class Binding:
    static: str | None = None  # for_each: the part name, fixed when the tree is built
    key: str | None = None  # arbiter: the blackboard key its decision writes


class Scope:
    """Variables a node can reference, nearest binder first."""

    def __init__(self, bindings: Mapping[str, Binding] | None = None):
        self.bindings = dict(bindings or {})

    def with_static(self, var: str, value: str) -> "Scope":
        return Scope({**self.bindings, var: Binding(static=value)})

    def with_keys(self, keys: Mapping[str, str]) -> "Scope":
        return Scope({**self.bindings, **{v: Binding(key=k) for v, k in keys.items()}})

    def statics(self) -> dict[str, str]:
        return {k: b.static for k, b in self.bindings.items() if b.static is not None}


class _Resolving:
    """Shared by leaves: resolves ``{refs}`` in a parameter template."""

    def _setup_resolving(self, runtime: Runtime, scope: Scope, template: Mapping[str, Any],
                         refs: Mapping[str, Ref]) -> None:
        self.runtime, self.scope, self.template, self.refs = runtime, scope, template, refs
        keys = {b.key for r in refs.values() if (b := scope.bindings.get(r.root)) and b.key}
        self._bb = None
        if keys:
            self._bb = runtime.client(f"{runtime.namespace}/{self.__class__.__name__}/{id(self)}")
            for k in keys:
                self._bb.register_key(k, access=common.Access.READ)

    def _lookup(self, overrides: Mapping[str, str] | None) -> Any:
        def lookup(var: str) -> str:
            if overrides and var in overrides:
                return overrides[var]
            b = self.scope.bindings[var]
            if b.static is not None:
                return b.static
            return self._bb.get(b.key)  # type: ignore[union-attr]
        return lookup

    def resolved(self, overrides: Mapping[str, str] | None = None) -> dict[str, Any]:
        ctx = self.runtime.require()
        out = dict(self.template)
        lookup = self._lookup(overrides)
        for k, ref in self.refs.items():
            out[k] = resolve(ref, ctx, lookup)
        return out


class PrimitiveLeaf(py_trees.behaviour.Behaviour, _Resolving):
    """Runs one registered skill, one control step per tick."""

    def __init__(self, name: str, skill_name: str, skill: Skill, template: Mapping[str, Any],
                 refs: Mapping[str, Ref], runtime: Runtime, scope: Scope, where: str = ""):
        super().__init__(name)
        self.skill_name, self.skill, self.where = skill_name, skill, where
        self._setup_resolving(runtime, scope, template, refs)
        self._run: Any = None
        self._result: SkillResult | None = None
        self.last_result: SkillResult | None = None
        self.last_params: dict[str, Any] = {}
        self.steps = 0
        #: continuous parameters an arbiter's decision set for the next run of this leaf
        self.param_overrides: dict[str, Any] = {}

    # --- helpers used by the arbiter ---------------------------------------------------------
    def make_params(self, overrides: Mapping[str, str] | None = None) -> Any:
        values = self.resolved(overrides)
        values.update(self.param_overrides)
        return self.skill.Params(**values)

    def feasibility(self, overrides: Mapping[str, str] | None = None) -> list[Violation]:
        """Preconditions for the given variable values, without starting anything."""
        try:
            params = self.make_params(overrides)
        except Exception as e:  # noqa: BLE001 - a bad value is a reason, not a crash
            return [Violation(Reason.BAD_PARAMS, f"{type(e).__name__}: {e}")]
        return list(self.skill.preconditions(self.runtime.require(), params))

    # --- lifecycle -----------------------------------------------------------------------------
    def initialise(self) -> None:
        ctx = self.runtime.require()
        self._run, self._result, self.steps = None, None, 0
        self.feedback_message = ""
        try:
            params = self.make_params()
        except Exception as e:  # noqa: BLE001
            self.last_params = {}
            self._emit_start(ctx)
            self._result = SkillResult.failure(Reason.BAD_PARAMS, f"{type(e).__name__}: {e}")
            self._stage = "params"
            return
        self.last_params = {k: getattr(params, k) for k in getattr(params, "__dataclass_fields__", {})}
        self._emit_start(ctx)
        violations = self.skill.preconditions(ctx, params)
        if violations:
            self._result = SkillResult.from_violations(list(violations))
            self._stage = "preconditions"
            return
        self._params = params
        self._stage = "execute"
        self._run = self.skill.execute(ctx, params)

    def _emit_start(self, ctx: EngineContext) -> None:
        ctx.events.emit("primitive_start", self, skill=self.skill_name, params=self.last_params)

    def update(self) -> Status:
        if self._result is None:
            ctx = self.runtime.require()
            try:
                next(self._run)
                self.steps += 1
                return Status.RUNNING
            except StopIteration as stop:
                self._run = None
                result = stop.value
                if not isinstance(result, SkillResult):
                    result = SkillResult.failure(
                        Reason.BAD_SKILL_RESULT, f"{self.skill_name} returned {result!r}")
                elif result.ok:
                    post = self.skill.postconditions(ctx, self._params)
                    if post:
                        result = SkillResult.from_violations(list(post))
                        self._stage = "postconditions"
                self._result = result
            except Exception as e:  # noqa: BLE001 - a skill bug must not kill the episode
                log.exception("skill %s raised", self.skill_name)
                self._run = None
                self._result = SkillResult.failure(Reason.SKILL_ERROR, f"{type(e).__name__}: {e}")
        return self._finish()

    def _finish(self) -> Status:
        res = self._result
        assert res is not None
        self.last_result = res
        ok = res.ok
        self.feedback_message = (res.message or "ok") if ok else f"{res.reason}: {res.message}"
        self.runtime.require().events.emit(
            "primitive_end", self, skill=self.skill_name, outcome="success" if ok else "failure",
            reason=res.reason, message=res.message, stage=self._stage, steps=self.steps,
            details=_jsonable(dict(res.details)))
        return Status.SUCCESS if ok else Status.FAILURE

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self._run is not None:
            ctx = self.runtime.require()
            self._run.close()  # the skill's finally: stop the arm, release what it holds
            self._run = None
            be = ctx.backend
            be.command_joint_positions(be.joint_positions())  # and hold the arm, always
            self.feedback_message = Reason.HALTED
            ctx.events.emit("primitive_end", self, skill=self.skill_name, outcome="halted",
                            reason=Reason.HALTED, message="halted by a parent", stage="execute",
                            steps=self.steps, details={})
        self._run = None


class ConditionLeaf(py_trees.behaviour.Behaviour, _Resolving):
    """SUCCESS when the named check holds, FAILURE (with the reason) when not. Never RUNNING."""

    def __init__(self, name: str, check_name: str, check: Any, template: Mapping[str, Any],
                 refs: Mapping[str, Ref], runtime: Runtime, scope: Scope):
        super().__init__(name)
        self.check_name, self.check = check_name, check
        self._setup_resolving(runtime, scope, template, refs)

    def evaluate(self, overrides: Mapping[str, str] | None = None) -> tuple[bool, str]:
        ctx = self.runtime.require()
        args = {a.name: a.default for a in self.check.args if not a.required}
        try:
            args.update(self.resolved(overrides))
        except Exception as e:  # noqa: BLE001
            return False, f"{Reason.BAD_PARAMS}: {type(e).__name__}: {e}"
        return self.check.check(ctx, args)

    def update(self) -> Status:
        ok, msg = self.evaluate()
        self.feedback_message = msg
        return Status.SUCCESS if ok else Status.FAILURE


class SimTimeout(py_trees.decorators.Decorator):
    """FAILURE (``timeout``) when the child is still RUNNING after ``seconds`` of *engine* time
    (ticks x control period, not the wall clock: a slow machine must not change outcomes)."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, seconds: float,
                 runtime: Runtime):
        super().__init__(name=name, child=child)
        self.seconds, self.runtime = seconds, runtime
        self._start = 0

    def initialise(self) -> None:
        self._start = self.runtime.require().clock.tick
        self.feedback_message = ""

    def update(self) -> Status:
        clock = self.runtime.require().clock
        elapsed = (clock.tick - self._start + 1) * clock.dt
        if self.decorated.status == Status.RUNNING and elapsed >= self.seconds - 1e-9:
            self.feedback_message = f"{Reason.TIMEOUT}: still running after {self.seconds:g} s"
            self.decorated.stop(Status.INVALID)
            return Status.FAILURE
        return self.decorated.status


class ForEach(py_trees.composites.Composite):
    """Runs one child per part, in dependency order: the next child is the first (in the task's
    order) whose part is not yet assembled and whose prerequisites all are. Memory semantics: a
    finished child is never re-run; the running child is resumed on the next tick.

    SUCCESS when every part's child succeeded (or the part was already booked as done). With
    ``on_failure: fail`` the first failing child fails the whole node; with ``continue`` the
    other parts still run and the node fails at the end, naming the failed and blocked parts."""

    def __init__(self, name: str, parts: list[str], children: list[py_trees.behaviour.Behaviour],
                 runtime: Runtime, on_failure: str = "fail"):
        super().__init__(name=name, children=children)
        self.parts, self.runtime, self.on_failure = list(parts), runtime, on_failure
        self._completed: set[str] = set()
        self._failed: set[str] = set()

    def initialise(self) -> None:
        self._completed, self._failed = set(), set()
        self.current_child = None
        self.feedback_message = ""

    def _next(self) -> tuple[int | None, str]:
        ctx = self.runtime.require()
        done = set(ctx.world.state.done) | self._completed
        waiting = []
        for i, part in enumerate(self.parts):
            if part in done or part in self._failed:
                continue
            missing = [p for p in ctx.task.prerequisites(part) if p not in done]
            if not missing:
                return i, ""
            waiting.append(f"{part} (needs {', '.join(missing)})")
        if waiting:
            return None, f"{Reason.BLOCKED}: " + "; ".join(waiting)
        return None, ""

    def tick(self):  # type: ignore[override]
        if self.status != Status.RUNNING:
            self.initialise()
        while True:
            if self.current_child is None:
                idx, why = self._next()
                if idx is None:
                    if self._failed or why:
                        msg = why or ""
                        if self._failed:
                            msg = f"{Reason.FAILED}: {', '.join(sorted(self._failed))}" + (
                                f"; {msg}" if msg else "")
                        self.feedback_message = msg
                        self.stop(Status.FAILURE)
                    else:
                        self.feedback_message = f"all {len(self.parts)} parts done"
                        self.stop(Status.SUCCESS)
                    yield self
                    return
                self.current_child = self.children[idx]
                if self.current_child.status != Status.INVALID:
                    self.current_child.stop(Status.INVALID)
            child = self.current_child
            part = self.parts[self.children.index(child)]
            for node in child.tick():
                yield node
            if child.status == Status.RUNNING:
                self.status = Status.RUNNING
                self.feedback_message = f"working on {part}"
                yield self
                return
            if child.status == Status.SUCCESS:
                self._completed.add(part)
            else:
                self._failed.add(part)
                if self.on_failure == "fail":
                    self.feedback_message = f"{part}: {child.feedback_message}"
                    self.stop(Status.FAILURE)
                    yield self
                    return
            self.current_child = None

    def stop(self, new_status: Status = Status.INVALID) -> None:
        keep = self.current_child
        super().stop(new_status)
        if new_status != Status.INVALID:
            self.current_child = keep


def _jsonable(v: Any) -> Any:
    """Best-effort conversion of skill details for the trace (numpy, Pose, tuples)."""
    from arch_bt.engine.trace import to_jsonable

    return to_jsonable(v)
