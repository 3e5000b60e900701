"""Build py_trees behaviours from a validated :class:`TreeDef`, and the default node registry.

The built :class:`EngineTree` can be drawn offline (no simulator): the context is bound later
with :meth:`EngineTree.bind`. Each node gets a stable integer id (pre-order), which the trace
uses to name nodes.
"""

from __future__ import annotations

import itertools
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import py_trees
from py_trees import common

from arch_bt.engine.arbiter import Arbiter, ArbiterPolicy
from arch_bt.engine.conditions import ConditionRegistry
from arch_bt.engine.context import EngineContext, EngineError
from arch_bt.engine.loader import convert_literal
from arch_bt.engine.nodes import ConditionLeaf, ForEach, PrimitiveLeaf, Runtime, Scope, SimTimeout
from arch_bt.engine.refs import interpolate, parse_ref
from arch_bt.engine.registry import ARG_DOMAINS, FieldSpec, NodeRegistry, NodeType
from arch_bt.engine.spec import NodeSpec, TreeDef
from arch_bt.skill import SkillRegistry

Behaviour = py_trees.behaviour.Behaviour
_tree_ids = itertools.count(1)


@dataclass
class NodeInfo:
    id: int
    name: str
    type: str  # node type of the tree file (primitive, arbiter, ...)
    parent: int | None
    detail: str = ""  # skill or check name
    where: str = ""  # file:line of the tree file


@dataclass
class EngineTree:
    root: Behaviour
    runtime: Runtime
    definition: TreeDef
    info: dict[int, NodeInfo]  # id -> info
    ids: dict[int, int] = field(default_factory=dict)  # id(behaviour) -> node id
    behaviours: dict[int, Behaviour] = field(default_factory=dict)  # node id -> behaviour

    def arbiters(self) -> list[Arbiter]:
        return [b for b in self.behaviours.values() if isinstance(b, Arbiter)]

    def bind(self, ctx: EngineContext,
             policies: ArbiterPolicy | Mapping[str, ArbiterPolicy] | None = None) -> None:
        """Attach the scene (and the arbiters' policies: one for all, or one per slot)."""
        self.runtime.ctx = ctx
        for a in self.arbiters():
            if policies is None:
                continue
            if isinstance(policies, Mapping):
                if a.policy_slot not in policies:
                    raise EngineError(f"arbiter {a.name!r} wants policy slot {a.policy_slot!r}; "
                                      f"given: {', '.join(policies)}")
                a.policy = policies[a.policy_slot]
            else:
                a.policy = policies

    def node_id(self, b: Behaviour) -> int:
        return self.ids[id(b)]

    def shutdown(self) -> None:
        """Halt whatever runs (the arm stops) and drop this tree's blackboard keys."""
        if self.root.status == common.Status.RUNNING and self.runtime.ctx is not None:
            self.root.stop(common.Status.INVALID)
        self.runtime.close()

    def __len__(self) -> int:
        return len(self.info)


class TreeBuilder:
    def __init__(self, nodes: NodeRegistry, skills: SkillRegistry, conditions: ConditionRegistry,
                 task: Any | None):
        self.nodes, self.skills, self.conditions, self.task = nodes, skills, conditions, task
        self.runtime = Runtime(namespace=f"/arch_tree_{next(_tree_ids)}")
        self.info: dict[int, NodeInfo] = {}
        self.ids: dict[int, int] = {}
        self.behaviours: dict[int, Behaviour] = {}
        self._arb = itertools.count()
        self._next_id = 0

    def build_tree(self, tree: TreeDef) -> EngineTree:
        root = self.build(tree.root, Scope())
        self._number(root, None)
        return EngineTree(root, self.runtime, tree, self.info, self.ids, self.behaviours)

    def _number(self, b: Behaviour, parent: int | None) -> None:
        nid = self._next_id
        self._next_id += 1
        meta = getattr(b, "_arch_meta", ("?", "", ""))
        self.info[nid] = NodeInfo(nid, b.name, meta[0], parent, meta[1], meta[2])
        self.ids[id(b)] = nid
        self.behaviours[nid] = b
        for c in b.children:
            self._number(c, nid)

    # --- one node -------------------------------------------------------------------------------
    def build(self, spec: NodeSpec, scope: Scope) -> Behaviour:
        nt = self.nodes.get(spec.type)
        b = nt.build(spec, _Ctx(self, scope))
        detail = spec.values.get("skill") or spec.values.get("check") or ""
        if spec.type in ("arbiter", "for_each"):
            detail = spec.values.get("policy", "") if spec.type == "arbiter" else \
                f"over {spec.values.get('var') or 'part'}"
        b._arch_meta = (spec.type, detail, spec.where)  # type: ignore[attr-defined]
        return b

    def name(self, spec: NodeSpec, scope: Scope) -> str:
        return interpolate(spec.name, scope.statics())


@dataclass
class _Ctx:
    """What a node type's build function gets: the builder and the lexical scope."""

    builder: TreeBuilder
    scope: Scope

    @property
    def runtime(self) -> Runtime:
        return self.builder.runtime

    def name(self, spec: NodeSpec) -> str:
        return self.builder.name(spec, self.scope)

    def build(self, spec: NodeSpec, scope: Scope | None = None) -> Behaviour:
        return self.builder.build(spec, self.scope if scope is None else scope)


# --- build functions ----------------------------------------------------------------------------
def _split_params(params: Mapping[str, Any], hints: Mapping[str, Any]):
    template, refs = {}, {}
    for k, v in params.items():
        r = parse_ref(v)
        if r is not None:
            refs[k] = r
        else:
            template[k] = convert_literal(hints[k], v)[0] if k in hints else v
    return template, refs


def _build_primitive(spec: NodeSpec, c: _Ctx) -> Behaviour:
    name = spec.values["skill"]
    skill = c.builder.skills.get(name)
    try:
        hints = typing.get_type_hints(skill.Params)
    except Exception:  # noqa: BLE001
        hints = {}
    template, refs = _split_params(spec.values.get("params") or {}, hints)
    return PrimitiveLeaf(c.name(spec), name, skill, template, refs, c.runtime, c.scope, spec.where)


def _build_condition(spec: NodeSpec, c: _Ctx) -> ConditionLeaf:
    ct = c.builder.conditions.get(spec.values["check"])
    template, refs = _split_params(spec.values.get("params") or {}, {})
    return ConditionLeaf(c.name(spec), ct.name, ct, template, refs, c.runtime, c.scope)


def _build_sequence(spec: NodeSpec, c: _Ctx) -> Behaviour:
    return py_trees.composites.Sequence(c.name(spec), memory=spec.values["memory"],
                                        children=[c.build(k) for k in spec.children("children")])


def _build_selector(spec: NodeSpec, c: _Ctx) -> Behaviour:
    return py_trees.composites.Selector(c.name(spec), memory=spec.values["memory"],
                                        children=[c.build(k) for k in spec.children("children")])


def _build_parallel(spec: NodeSpec, c: _Ctx) -> Behaviour:
    if spec.values["policy"] == "all":
        pol = common.ParallelPolicy.SuccessOnAll(synchronise=spec.values["synchronise"])
    else:
        pol = common.ParallelPolicy.SuccessOnOne()
    return py_trees.composites.Parallel(c.name(spec), policy=pol,
                                        children=[c.build(k) for k in spec.children("children")])


def _deco(cls, **kw):
    def build(spec: NodeSpec, c: _Ctx) -> Behaviour:
        args = {k: spec.values[v] for k, v in kw.items()}
        return cls(name=c.name(spec), child=c.build(spec.child("child")), **args)
    return build


def _build_timeout(spec: NodeSpec, c: _Ctx) -> Behaviour:
    return SimTimeout(c.name(spec), c.build(spec.child("child")), spec.values["seconds"],
                      c.runtime)


def _build_subtree(spec: NodeSpec, c: _Ctx) -> Behaviour:  # inlined by the loader
    raise EngineError("subtree nodes are inlined by the loader")


def _for_each_parts(spec: NodeSpec, task: Any) -> list[str]:
    over = spec.values.get("over") or "movable_parts"
    chosen = set(task.movable_parts if over == "movable_parts" else over)
    return [p for p in task.order if p in chosen]


def _build_for_each(spec: NodeSpec, c: _Ctx) -> Behaviour:
    task = c.builder.task
    if task is None:
        raise EngineError("for_each needs the task")
    var = spec.values.get("var") or "part"
    parts = _for_each_parts(spec, task)
    kids = [c.build(spec.child("child"), c.scope.with_static(var, p)) for p in parts]
    return ForEach(c.name(spec), parts, kids, c.runtime, spec.values["on_failure"])


def referenced_vars(spec: NodeSpec, names: set[str]) -> set[str]:
    """Which of ``names`` the subtree references, minding inner re-binding."""
    found: set[str] = set()

    def walk(s: NodeSpec, live: set[str]) -> None:
        if not live:
            return
        for v in (s.values.get("params") or {}).values():
            r = parse_ref(v)
            if r is not None and r.root in live:
                found.add(r.root)
        inner = set(live)
        if s.type == "for_each":
            inner.discard(s.values.get("var") or "part")
        if s.type == "arbiter":
            inner -= set(s.values.get("args") or {})
        for fname, n in s.nodes.items():
            scope = live if (s.type == "arbiter" and fname == "until") else inner
            for k in (n,) if isinstance(n, NodeSpec) else n:
                walk(k, scope)

    walk(spec, set(names))
    return found


def _build_arbiter(spec: NodeSpec, c: _Ctx) -> Behaviour:
    args = dict(spec.values.get("args") or {})
    n = next(c.builder._arb)
    keys = {a: f"{c.runtime.namespace}/arbiter_{n}/{a}" for a in args}
    inner = c.scope.with_keys(keys)
    option_specs = spec.children("options")
    kids = [c.build(o, inner) for o in option_specs]
    child_args = [tuple(a for a in args if a in referenced_vars(o, set(args)))
                  for o in option_specs]
    until_spec = spec.maybe_child("until")
    until = _build_condition(until_spec, c) if until_spec is not None else None
    return Arbiter(c.name(spec), kids, c.runtime, args, keys, child_args, until,
                   spec.values["max_decisions"], spec.values["max_failures"],
                   spec.values["policy"], spec.values["retry_limit"])


# --- the registry -------------------------------------------------------------------------------
def _name() -> FieldSpec:
    return FieldSpec("name", "string", "display name; '{var}' is replaced inside for_each")


def _children() -> FieldSpec:
    return FieldSpec("children", "nodes", "child nodes, ticked in order", required=True)


def _child() -> FieldSpec:
    return FieldSpec("child", "node", "the decorated node", required=True)


def _memory() -> FieldSpec:
    return FieldSpec("memory", "bool", "true: resume at the running child on the next tick; "
                     "false: restart from the first child every tick (re-checks earlier "
                     "children, pre-empts later ones)", required=True)


def default_node_registry() -> NodeRegistry:
    """Every built-in node type, registered explicitly."""
    reg = NodeRegistry()
    reg.register(NodeType(
        "sequence", "run children in order; fails on the first failure. Memory semantics are "
        "stated explicitly (memory: true|false).", (_name(), _memory(), _children()),
        _build_sequence))
    reg.register(NodeType(
        "selector", "try children in order; succeeds on the first success. memory: false "
        "re-evaluates higher-priority children every tick and pre-empts a running lower one.",
        (_name(), _memory(), _children()), _build_selector, aliases=("fallback",)))
    reg.register(NodeType(
        "parallel", "tick every child each tick. policy all: succeed when all have succeeded "
        "(synchronise: a finished child is not re-ticked); one: succeed when one succeeds. "
        "Fails as soon as one child fails.",
        (_name(), FieldSpec("policy", "enum", "success policy", required=True,
                            choices=("all", "one")),
         FieldSpec("synchronise", "bool", "with policy all: do not re-tick succeeded children",
                   default=True), _children()), _build_parallel))
    reg.register(NodeType(
        "retry", "re-run the child after a failure, at most `attempts` runs in total",
        (_name(), FieldSpec("attempts", "int", "total runs allowed", required=True, lo=1),
         _child()), _deco(py_trees.decorators.Retry, num_failures="attempts")))
    reg.register(NodeType(
        "repeat", "run the child until it has succeeded `times` times; fails on a failure",
        (_name(), FieldSpec("times", "int", "successes needed", required=True, lo=1), _child()),
        _deco(py_trees.decorators.Repeat, num_success="times")))
    reg.register(NodeType(
        "timeout", "fail (and halt the child) if it still runs after `seconds` of engine time",
        (_name(), FieldSpec("seconds", "number", "engine (simulated) seconds", required=True,
                            lo=1e-6), _child()), _build_timeout))
    reg.register(NodeType("inverter", "swap the child's SUCCESS and FAILURE", (_name(), _child()),
                          _deco(py_trees.decorators.Inverter)))
    reg.register(NodeType("force_success", "report a failure of the child as success",
                          (_name(), _child()), _deco(py_trees.decorators.FailureIsSuccess)))
    reg.register(NodeType("force_failure", "report a success of the child as failure",
                          (_name(), _child()), _deco(py_trees.decorators.SuccessIsFailure)))
    reg.register(NodeType(
        "primitive", "run a registered skill: preconditions when it starts, one control step "
        "per tick, postconditions when it ends, a clean halt",
        (_name(), FieldSpec("skill", "string", "registered skill name", required=True),
         FieldSpec("params", "params", "the skill's Params fields: literals or references "
                   "'{var}', '{var.attr}'", default=None)), _build_primitive))
    reg.register(NodeType(
        "condition", "an instantaneous check: SUCCESS if it holds, FAILURE with the reason",
        (_name(), FieldSpec("check", "string", "registered condition name", required=True),
         FieldSpec("params", "params", "the condition's arguments", default=None)),
        _build_condition))
    reg.register(NodeType(
        "subtree", "include the root of another tree file (path relative to this file)",
        (_name(), FieldSpec("file", "string", "tree file to inline", required=True)),
        _build_subtree))
    reg.register(NodeType(
        "for_each", "one copy of the child per part, run in dependency order: the next part is "
        "the first (task order) not yet done whose prerequisites are done",
        (_name(), FieldSpec("var", "string", "variable bound to the part name", default="part"),
         FieldSpec("over", "over", "movable_parts, or a list of part names",
                   default="movable_parts"),
         FieldSpec("on_failure", "enum", "fail: stop at the first failed part; continue: run "
                   "the others, fail at the end", default="fail", choices=("fail", "continue")),
         _child()), _build_for_each))
    reg.register(NodeType(
        "arbiter", "a selector that asks a policy which option (child x argument values) to "
        "run; decides again after a failure (recovery) or, with `until`, after a success",
        (_name(),
         FieldSpec("args", "args", "variables the policy chooses, each over a domain: "
                   + ", ".join(ARG_DOMAINS), default=None),
         FieldSpec("options", "nodes", "the children to choose among", required=True),
         FieldSpec("until", "node", "condition: succeed once it holds (checked before every "
                   "decision); without it the arbiter succeeds when a child succeeds"),
         FieldSpec("max_decisions", "int", "decisions per activation", default=20, lo=1),
         FieldSpec("max_failures", "int", "failed children tolerated per activation",
                   default=5, lo=0),
         FieldSpec("policy", "string", "policy slot the runner binds", default="default"),
         FieldSpec("retry_limit", "limits", "per skill, e.g. {INSERT: 2}: an option of that "
                   "skill that failed this many times in a row is offered as infeasible "
                   "(retry_limit) until another option has run, unless nothing else is "
                   "feasible; skills not named, or no retry_limit: no limit", default=None)),
        _build_arbiter))
    return reg


def build_tree(tree: TreeDef, *, nodes: NodeRegistry, skills: SkillRegistry,
               conditions: ConditionRegistry, task: Any | None = None) -> EngineTree:
    return TreeBuilder(nodes, skills, conditions, task if task is not None else tree.task
                       ).build_tree(tree)
