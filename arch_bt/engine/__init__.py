"""The tree engine: YAML-authored behaviour trees on py_trees, primitive and condition leaves,
the arbiter (a selector that asks a policy), a runner ticking at the control rate, and streamed
JSONL traces.

Core: imports neither pybullet, torch nor ompl. It talks to skills through
:mod:`arch_bt.skill` and to the simulator through the :class:`arch_bt.backend.Backend` protocol.

Typical use::

    engine = Engine(skills)                         # skills: a SkillRegistry
    tree = engine.load("tasks/trees/beam.yaml")     # ConfigError listing every problem
    built = engine.build(tree)
    ctx = EngineContext(backend, world, task, motion=...)
    result = run_episode(built, ctx, make_policy("oracle", ctx), trace=TraceWriter.open(p))
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arch_bt.engine.arbiter import (Arbiter, ArbiterPolicy, Decision, DecisionRecord, Observation,
                                    Option)
from arch_bt.engine.build import EngineTree, build_tree, default_node_registry
from arch_bt.engine.conditions import ConditionRegistry, default_conditions
from arch_bt.tasks.joints import insertion_error
from arch_bt.engine.context import Clock, EngineContext, EngineError, EventBus
from arch_bt.engine.loader import load_tree
from arch_bt.engine.nodes import ConditionLeaf, ForEach, PrimitiveLeaf, SimTimeout
from arch_bt.engine.policies import (POLICIES, KeyboardPolicy, OraclePolicy, PolicyError,
                                     PolicyInputs, PrivilegedAccess, RandomPolicy,
                                     ScriptedPolicy, is_privileged, make_policy, policy_label)
from arch_bt.engine.registry import TREE_SCHEMA, NodeRegistry
from arch_bt.engine.runner import DEFAULT_HORIZON, EpisodeResult, run_episode
from arch_bt.engine.spec import NodeSpec, TreeDef
from arch_bt.engine.trace import TRACE_SCHEMA, Trace, TraceError, TraceWriter, read_trace
from arch_bt.skill import SkillRegistry


@dataclass
class Engine:
    """The three registries a tree is checked and built against."""

    skills: SkillRegistry
    conditions: ConditionRegistry = field(default_factory=default_conditions)
    nodes: NodeRegistry = field(default_factory=default_node_registry)

    def load(self, path: str | Path, task: Any | None = None) -> TreeDef:
        return load_tree(path, nodes=self.nodes, skills=self.skills, conditions=self.conditions,
                         task=task)

    def build(self, tree: TreeDef, task: Any | None = None) -> EngineTree:
        return build_tree(tree, nodes=self.nodes, skills=self.skills, conditions=self.conditions,
                          task=task)


__all__ = [
    "Arbiter", "ArbiterPolicy", "Clock", "ConditionLeaf", "ConditionRegistry", "DEFAULT_HORIZON",
    "Decision", "DecisionRecord", "Engine", "EngineContext", "EngineError", "EngineTree",
    "EpisodeResult", "EventBus", "ForEach", "KeyboardPolicy", "NodeRegistry", "NodeSpec",
    "Observation", "Option", "OraclePolicy", "POLICIES", "PolicyError", "PolicyInputs", "PrimitiveLeaf",
    "PrivilegedAccess", "is_privileged", "policy_label",
    "RandomPolicy", "ScriptedPolicy", "SimTimeout", "TRACE_SCHEMA", "TREE_SCHEMA", "Trace",
    "TraceError", "TraceWriter", "TreeDef", "build_tree", "default_conditions",
    "default_node_registry", "insertion_error", "load_tree", "make_policy", "read_trace",
    "run_episode",
]
