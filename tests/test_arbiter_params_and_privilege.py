"""What a policy may see and say: non-privileged policies are built without the simulator and
decide from the world model's estimates; a decision's continuous parameters are type-checked
when it is taken, checked by the primitive's preconditions before it runs, and recorded."""

from __future__ import annotations

import gc
import io
import textwrap

import pytest

from arch_bt.engine import (
    TREE_SCHEMA,
    Decision,
    Engine,
    PolicyInputs,
    TraceWriter,
    make_policy,
    read_trace,
    run_episode,
)
from arch_bt.engine.policies import POLICIES, is_privileged, policy_label
from arch_bt.geometry import Pose
from arch_bt.skill import SkillRegistry, Violation
from tests.conftest import REPO
from tests.test_engine_fakes import FakeGrasp, FakeInsert, FakePlace, fake_context, write_tree

TREE = f"""schema: {TREE_SCHEMA}
task: {REPO}/tasks/beam.yaml
root:
  arbiter:
    name: assemble
    args: {{part: pending_parts}}
    until: {{condition: {{check: all_done}}}}
    max_decisions: 12
    max_failures: 3
    options:
      - primitive: {{skill: GRASP, params: {{part: "{{part}}"}}}}
      - primitive: {{skill: INSERT, params: {{part: "{{part}}"}}}}
      - primitive: {{skill: PLACE, params: {{part: "{{part}}"}}}}
"""


class ReachablePlace(FakePlace):
    """PLACE whose precondition is a reach check on the given pose (z must be >= 0); it records
    the pose each run used."""

    def __init__(self):
        self.ran_with: list[Pose | None] = []

    def preconditions(self, ctx, params):
        if params.pose is not None and params.pose.position[2] < 0.0:
            return [Violation("no_ik", "below the table")]
        return super().preconditions(ctx, params)

    def execute(self, ctx, params):
        self.ran_with.append(params.pose)
        return (yield from super().execute(ctx, params))


class PlaceWith:
    """Grasp leg_1, then PLACE it with the given parameters (each in turn), then give up."""

    name = "place_with"

    def __init__(self, *param_sets):
        self.param_sets = list(param_sets)

    def decide(self, obs, options, history):
        if obs.held is None:
            if not self.param_sets:
                return Decision.give_up("done")
            return Decision("GRASP(leg_1)", reason="grasp")
        return Decision("PLACE(leg_1)", skill_params=self.param_sets.pop(0), reason="place")


def _run(tmp_path, policy):
    reg = SkillRegistry()
    place = ReachablePlace()
    for s in (FakeGrasp(None), FakeInsert(None), place):
        reg.register(s)
    eng = Engine(reg)
    tree = eng.build(eng.load(write_tree(tmp_path, textwrap.dedent(TREE))))
    out = io.StringIO()
    res = run_episode(tree, fake_context(), policy, trace=TraceWriter(out))
    p = tmp_path / "t.jsonl"
    p.write_text(out.getvalue())
    return res, read_trace(p), place


def test_a_decision_s_pose_reaches_the_primitive_and_the_trace(tmp_path):
    goal = Pose((0.45, 0.1, 0.02))
    _, trace, place = _run(tmp_path, PlaceWith({"pose": goal}))
    assert place.ran_with == [goal]
    d = [x for x in trace.of_type("decision") if x["choice"] == "PLACE(leg_1)"][0]
    assert d["skill_params"]["pose"][:3] == [0.45, 0.1, 0.02]
    start = [x for x in trace.of_type("primitive_start") if x["skill"] == "PLACE"][0]
    assert start["params"]["pose"][:3] == [0.45, 0.1, 0.02]


def test_an_unreachable_pose_fails_the_preconditions_and_the_arbiter_decides_again(tmp_path):
    res, trace, place = _run(tmp_path, PlaceWith({"pose": Pose((0.4, 0.0, -0.1))},
                                                 {"pose": Pose((0.4, 0.0, 0.02))}))
    ends = [e for e in trace.of_type("primitive_end") if e["skill"] == "PLACE"]
    assert [e["outcome"] for e in ends] == ["failure", "success"]
    assert ends[0]["reason"] == "no_ik" and ends[0]["stage"] == "preconditions"
    assert place.ran_with == [Pose((0.4, 0.0, 0.02))]  # the bad pose never ran
    after = [d for d in trace.of_type("decision") if d["trigger"] == "after_failure"]
    assert after and after[0]["last_failure"].startswith("no_ik")


def test_parameters_do_not_leak_into_the_next_decision(tmp_path):
    _, _, place = _run(tmp_path, PlaceWith({"pose": Pose((0.45, 0.1, 0.02))}, {}))
    assert place.ran_with == [Pose((0.45, 0.1, 0.02)), None]


@pytest.mark.parametrize("params, why", [
    ({"height": 0.1}, "PLACE has no parameter 'height'"),
    ({"pose": [0.4, 0.0, 0.02]}, "PLACE.pose must be a Pose, got list"),
    ({"part": "leg_2"}, "the part is an argument of the option"),
])
def test_badly_typed_parameters_are_refused_before_anything_runs(tmp_path, params, why):
    res, trace, place = _run(tmp_path, PlaceWith(params))
    assert not res.ok and "invalid_params" in res.reason and why in res.reason
    assert place.ran_with == []


def test_only_the_oracle_is_privileged_and_reports_say_so():
    assert [n for n in POLICIES if is_privileged(n)] == ["oracle"]
    assert "privileged" in policy_label("oracle") and policy_label("random") == "random"
    assert "PRIVILEGED" in POLICIES["oracle"].doc


def _reachable(root, target, limit=20000) -> bool:
    """Whether ``target`` is reachable from ``root`` through object references."""
    seen, stack = set(), [root]
    while stack and len(seen) < limit:
        x = stack.pop()
        if x is target:
            return True
        if id(x) in seen or isinstance(x, (str, bytes, int, float, type)):
            continue
        seen.add(id(x))
        stack.extend(gc.get_referents(x))
    return False


@pytest.mark.parametrize("name", ["scripted", "random", "keyboard"])
def test_a_non_privileged_policy_cannot_reach_the_backend(name):
    ctx = fake_context()
    policy = make_policy(name, ctx, seed=3)
    assert not _reachable(policy, ctx.backend)
    assert not _reachable(policy, ctx.world)
    oracle = make_policy("oracle", ctx)
    assert _reachable(oracle, ctx.backend)  # the control: the walk does find it there


def test_non_privileged_factories_get_only_the_task_and_the_seed():
    seen = {}

    def spy(inputs, **kw):
        seen["inputs"] = inputs
        return object()

    from arch_bt.engine.policies import PolicyFactory

    POLICIES["spy"] = PolicyFactory("test", spy)
    try:
        ctx = fake_context()
        make_policy("spy", ctx, seed=5)
    finally:
        del POLICIES["spy"]
    assert isinstance(seen["inputs"], PolicyInputs)
    assert seen["inputs"].seed == 5 and seen["inputs"].task is ctx.task
    assert set(PolicyInputs.__dataclass_fields__) == {"task", "seed"}
