"""The arbiter: options with feasibility, a policy's choice, recovery after a failure as a
visible decision in the trace, bounded retries; and the four policies behind one interface."""

from __future__ import annotations

import io
import re
import textwrap

import pytest

from arch_bt.engine import (TREE_SCHEMA, Decision, KeyboardPolicy, OraclePolicy, PolicyError,
                            RandomPolicy, ScriptedPolicy, TraceWriter, make_policy, read_trace,
                            run_episode)
from arch_bt.errors import ConfigError
from tests.conftest import REPO
from tests.test_engine_fakes import FakePlace, fake_context, fake_engine, write_tree

HEAD = f"schema: {TREE_SCHEMA}\ntask: {REPO}/tasks/beam.yaml\n"

ARBITER = """arbiter:
  name: assemble
  args: {part: pending_parts}
  until: {condition: {check: all_done}}
  max_decisions: 40
  max_failures: 3
  options:
    - primitive: {skill: GRASP, params: {part: "{part}"}}
    - primitive: {skill: INSERT, params: {part: "{part}"}}
    - primitive: {skill: WIGGLE, params: {part: "{part}"}}
"""

FLAT = "\nroot:\n" + textwrap.indent(ARBITER, "  ")

# the same arbiter as the first child of a sequence (as the shipped trees have it)
NESTED = ("\nroot:\n  sequence:\n    name: assembly\n    memory: true\n    children:\n      - "
          + textwrap.indent(ARBITER, " " * 8).lstrip())


def run(tmp_path, policy_factory, body=FLAT, jams=None, misses=None):
    eng, _ = fake_engine(jams, misses)
    tree = eng.build(eng.load(write_tree(tmp_path, HEAD + textwrap.dedent(body))))
    ctx = fake_context()
    policy = policy_factory(ctx)
    out = io.StringIO()
    res = run_episode(tree, ctx, policy, trace=TraceWriter(out), seed=7)
    p = tmp_path / "t.jsonl"
    p.write_text(out.getvalue())
    return res, read_trace(p), ctx


class Recovering:
    """Test policy: the expected next step, but WIGGLE after any failure."""

    name = "recovering"

    def decide(self, obs, options, history):
        if obs.trigger == "after_failure":
            part = history[-1].args["part"]
            o = next(o for o in options if o.skill == "WIGGLE" and o.part == part)
        elif obs.held is not None:
            o = next(o for o in options if o.skill == "INSERT" and o.part == obs.held)
        else:
            o = next(o for o in options if o.feasible and o.skill == "GRASP")
        return Decision(o.key, {}, {o.key: 1.0}, "test")


def test_a_failed_child_leads_to_a_recovery_decision_that_the_trace_shows(tmp_path):
    res, trace, ctx = run(tmp_path, lambda ctx: Recovering(), jams={"leg_2": 1})
    assert res.ok and ctx.world.state.done == {"leg_1", "leg_2", "foot_1", "foot_2"}
    d = trace.of_type("decision")
    i = next(k for k, x in enumerate(d) if x["trigger"] == "after_failure")
    assert d[i]["last_failure"] == "jam: leg_2 jammed"
    assert d[i]["choice"] == "WIGGLE(leg_2)" and d[i]["params"] == {"part": "leg_2"}
    assert d[i - 1]["choice"] == "INSERT(leg_2)" and d[i + 1]["choice"] == "INSERT(leg_2)"
    ends = [e for e in trace.of_type("option_end") if e["index"] == d[i - 1]["index"]]
    assert ends[0]["outcome"] == "failure"


def test_options_carry_feasibility_from_preconditions(tmp_path):
    res, trace, _ = run(tmp_path, lambda ctx: Recovering())
    first = trace.of_type("decision")[0]
    opts = {o["key"]: o for o in first["options"]}
    assert len(opts) == 3 * 4  # three children x four pending parts
    assert opts["GRASP(leg_1)"]["feasible"]
    assert not opts["GRASP(foot_1)"]["feasible"]
    assert opts["GRASP(foot_1)"]["violations"] == ["prerequisites"]
    assert opts["INSERT(leg_1)"]["violations"] == ["not_holding"]
    assert first["observation"]["held"] is None and "scores" in first


def test_recovery_is_bounded_by_max_failures(tmp_path):
    res, trace, _ = run(tmp_path, lambda ctx: OraclePolicy(ctx, insert_retries=99),
                        jams={"leg_1": 99})
    assert not res.ok and "too_many_failures: 4" in res.reason
    assert sum(1 for d in trace.of_type("decision") if d["trigger"] == "after_failure") == 3


def test_a_policy_that_gives_up_fails_the_arbiter_with_its_reason(tmp_path):
    class Quitter:
        name = "quitter"

        def decide(self, obs, options, history):
            return Decision.give_up("bored")

    res, trace, _ = run(tmp_path, lambda ctx: Quitter())
    assert not res.ok and "policy_gave_up: bored" in res.reason
    assert trace.of_type("decision")[0]["choice"] is None


def test_a_give_up_after_a_failed_option_is_the_episode_reason_not_that_failure(tmp_path):
    class GiveUpAfterJam(Recovering):
        name = "give_up_after_jam"

        def decide(self, obs, options, history):
            if obs.trigger == "after_failure":
                return Decision.give_up("nothing left to try")
            return super().decide(obs, options, history)

    res, trace, _ = run(tmp_path, lambda ctx: GiveUpAfterJam(), body=NESTED, jams={"leg_1": 1})
    assert not res.ok
    assert "policy_gave_up: nothing left to try" in res.reason
    assert "jam" not in res.reason


def test_an_invalid_choice_is_refused(tmp_path):
    class Liar:
        name = "liar"

        def decide(self, obs, options, history):
            return Decision(options[0].key, {"part": "table"})

    res, _, _ = run(tmp_path, lambda ctx: Liar())
    assert not res.ok and "invalid_decision" in res.reason


def test_oracle_recovers_from_jams_and_completes_the_task(tmp_path):
    res, trace, ctx = run(tmp_path, lambda ctx: make_policy("oracle", ctx),
                          jams={"leg_1": 1, "foot_2": 1})
    assert res.ok, res.reason
    choices = [d["choice"] for d in trace.of_type("decision")]
    assert choices[:4] == ["GRASP(leg_1)", "INSERT(leg_1)", "INSERT(leg_1)", "GRASP(leg_2)"]
    assert all(d["scores"][d["choice"]] == max(d["scores"].values())
               for d in trace.of_type("decision"))


def test_oracle_lets_another_ready_part_go_first_after_two_failed_grasps(tmp_path):
    res, trace, ctx = run(tmp_path, lambda ctx: make_policy("oracle", ctx),
                          misses={"leg_1": 2})
    assert res.ok, res.reason
    choices = [d["choice"] for d in trace.of_type("decision")]
    # leg_1 waits while the ready parts go first (foot_2 is ready once leg_2 is in), then it
    # is grasped again and the task completes
    assert choices[:5] == ["GRASP(leg_1)", "GRASP(leg_1)", "GRASP(leg_2)", "INSERT(leg_2)",
                           "GRASP(foot_2)"]
    assert "GRASP(leg_1)" in choices[5:] and ctx.world.state.done >= {"leg_1", "leg_2"}


def test_oracle_puts_down_and_regrasps_after_repeated_insert_failures(tmp_path):
    body = FLAT.replace("      - primitive: {skill: WIGGLE",
                        "      - primitive: {skill: PLACE, params: {part: \"{part}\"}}\n"
                        "      - primitive: {skill: WIGGLE")
    eng, _ = fake_engine({"leg_1": 2})
    eng.skills.register(FakePlace())
    tree = eng.build(eng.load(write_tree(tmp_path, HEAD + textwrap.dedent(body))))
    ctx = fake_context()
    out = io.StringIO()
    res = run_episode(tree, ctx, OraclePolicy(ctx, insert_retries=2), trace=TraceWriter(out))
    assert res.ok
    p = tmp_path / "t.jsonl"
    p.write_text(out.getvalue())
    choices = [d["choice"] for d in read_trace(p).of_type("decision")]
    assert choices[:5] == ["GRASP(leg_1)", "INSERT(leg_1)", "INSERT(leg_1)", "PLACE(leg_1)",
                           "GRASP(leg_1)"]


def test_scripted_follows_the_task_order_and_shortest_paths(tmp_path):
    res, trace, _ = run(tmp_path, lambda ctx: ScriptedPolicy(ctx.task))
    assert res.ok
    choices = [d["choice"] for d in trace.of_type("decision")]
    assert choices == [f"{s}({p})" for p in ("leg_1", "leg_2", "foot_1", "foot_2")
                       for s in ("GRASP", "INSERT")]


def test_random_is_seeded(tmp_path):
    def choices(seed):
        _, trace, _ = run(tmp_path, lambda ctx: RandomPolicy(seed))
        return [d["choice"] for d in trace.of_type("decision")]

    assert choices(3) == choices(3)
    a, b = choices(1), choices(2)
    assert a != b or len(a) > 0


@pytest.mark.parametrize("typed,first_choice", [
    ("1\n", "GRASP(leg_1)"),
    ("grasp leg_2\n", "GRASP(leg_2)"),
    ("nonsense\n99\nGRASP leg_1\n", "GRASP(leg_1)"),
])
def test_keyboard_reads_numbers_or_skill_and_part(tmp_path, typed, first_choice):
    shown = io.StringIO()
    stdin = io.StringIO(typed + "q\n")
    res, trace, _ = run(tmp_path, lambda ctx: KeyboardPolicy(stdin, shown))
    d = trace.of_type("decision")
    assert d[0]["choice"] == first_choice
    assert d[-1]["choice"] is None and "operator_quit" in res.reason
    assert "GRASP(foot_1)  [infeasible: prerequisites]" in shown.getvalue()


def test_keyboard_end_of_input_quits_cleanly(tmp_path):
    res, _, _ = run(tmp_path, lambda ctx: KeyboardPolicy(io.StringIO(""), io.StringIO()))
    assert not res.ok and "operator_quit: end of input" in res.reason


def test_unknown_policy_names_the_known_ones():
    with pytest.raises(PolicyError, match="unknown policy 'dti'; expected one of: dit, keyboard, "
                                          "oracle, random, scripted"):
        make_policy("dti", None)


def test_an_arbiter_without_until_succeeds_with_its_first_successful_child(tmp_path):
    body = """
    root:
      for_each:
        child:
          arbiter:
            name: "place {part}"
            until: {condition: {check: done, params: {part: "{part}"}}}
            options:
              - primitive: {skill: GRASP, params: {part: "{part}"}}
              - primitive: {skill: INSERT, params: {part: "{part}"}}
    """
    res, trace, ctx = run(tmp_path, lambda ctx: make_policy("scripted", ctx), body=body)
    assert res.ok and len(ctx.world.state.done) == 4
    arbiters = [n["name"] for n in trace.header["nodes"] if n["type"] == "arbiter"]
    assert arbiters == ["place leg_1", "place leg_2", "place foot_1", "place foot_2"]


def test_oracle_skips_a_ready_part_it_cannot_grasp_now_for_one_it_can():
    import numpy as np

    from arch_bt.engine.arbiter import Observation, Option
    from arch_bt.geometry import Pose
    from arch_bt.skill import Violation
    from tests.test_engine_fakes import fake_context

    ctx = fake_context()

    def grasp(part, ok):
        return Option(f"GRASP({part})", "grasp", 0, "GRASP", {"part": part}, {"part": part}, ok,
                      () if ok else (Violation("collision", "the hand would hit a neighbour"),))

    obs = Observation(0, 0.0, Pose(), 0.08, np.zeros(6), None, frozenset(), {}, "start")
    options = [grasp("leg_1", False), grasp("leg_2", True)]
    d = OraclePolicy(ctx).decide(obs, options, [])
    assert d.choice == "GRASP(leg_2)"
    d = OraclePolicy(ctx).decide(obs, [grasp("leg_1", True), grasp("leg_2", True)], [])
    assert d.choice == "GRASP(leg_1)"  # both graspable: task order


def test_oracle_inserts_from_a_side_grasp_when_the_tree_cannot_reorient():
    """A leg that fell on its side and was grasped so: with no REORIENT among the options, the
    oracle tries INSERT (its pre-insert pose follows the grasp) before putting the part down."""
    import numpy as np

    from arch_bt.engine.arbiter import Observation, Option
    from arch_bt.geometry import Pose
    from tests.test_engine_fakes import fake_context

    ctx = fake_context()
    ctx.backend.held = "leg_1"
    ctx.backend.poses["leg_1"] = Pose((0.45, -0.3, 0.02), (0.7071068, 0.0, 0.0, 0.7071068))  # lying
    ctx.world.state.held = "leg_1"

    def opt(skill, ok=True):
        return Option(f"{skill}(leg_1)", skill.lower(), 0, skill, {"part": "leg_1"},
                      {"part": "leg_1"}, ok)

    obs = Observation(0, 0.0, Pose(), 0.03, np.zeros(6), "leg_1", frozenset(), {}, "after_success")
    d = OraclePolicy(ctx).decide(obs, [opt("GRASP", False), opt("INSERT"), opt("PLACE")], [])
    assert d.choice == "INSERT(leg_1)" and "side grasp" in d.reason
    d = OraclePolicy(ctx).decide(obs, [opt("INSERT", False), opt("PLACE")], [])
    assert d.choice == "PLACE(leg_1)"


def test_oracle_stops_putting_down_a_part_that_comes_back_on_its_side():
    """A Stool foot held on its side cannot be stood up by the hand (it is too squat): each
    put-down leaves it lying, and the regrasp is a side grasp again. After ``put_downs``
    put-downs the oracle gives up on it instead of looping until the horizon."""
    import numpy as np

    from arch_bt.engine.arbiter import DecisionRecord, Observation, Option
    from arch_bt.geometry import Pose
    from tests.test_engine_fakes import fake_context

    ctx = fake_context()
    ctx.backend.held = "leg_1"
    ctx.backend.poses["leg_1"] = Pose((0.45, -0.3, 0.02), (0.7071068, 0.0, 0.0, 0.7071068))  # lying
    ctx.world.state.held = "leg_1"
    options = [Option(f"{s}(leg_1)", s.lower(), 0, s, {"part": "leg_1"}, {"part": "leg_1"}, s != "INSERT")
               for s in ("INSERT", "PLACE")]
    obs = Observation(0, 0.0, Pose(), 0.03, np.zeros(6), "leg_1", frozenset(), {}, "after_success")

    def put_down(k):
        return DecisionRecord(k, k, "assemble", "PLACE(leg_1)", "PLACE", {"part": "leg_1"},
                              "success", part="leg_1")

    oracle = OraclePolicy(ctx, put_downs=2)
    assert oracle.decide(obs, options, [put_down(0)]).choice == "PLACE(leg_1)"
    d = oracle.decide(obs, options, [put_down(0), put_down(1)])
    assert d.choice is None and "no feasible option for leg_1" in d.reason


class Stubborn:
    """Test policy: INSERT the held part whenever that is feasible, else WIGGLE it, else the
    first feasible GRASP: it would retry a failing insertion for ever."""

    name = "stubborn"

    def decide(self, obs, options, history):
        feasible = [o for o in options if o.feasible]
        for skill in ("INSERT", "WIGGLE"):
            o = next((o for o in feasible if o.skill == skill and o.part == obs.held), None)
            if o is not None and obs.held is not None:
                return Decision(o.key, {}, {o.key: 1.0}, "test")
        o = next(o for o in feasible if o.skill == "GRASP")
        return Decision(o.key, {}, {o.key: 1.0}, "test")


def _with_retry_limit(body: str, limit: str) -> str:
    return re.sub(r"( *)max_failures: 3\n", lambda m: f"{m[0]}{m[1]}retry_limit: {limit}\n", body)


def test_an_option_that_failed_retry_limit_times_in_a_row_is_offered_infeasible(tmp_path):
    res, trace, ctx = run(tmp_path, lambda ctx: Stubborn(), body=_with_retry_limit(FLAT, "{INSERT: 2}"),
                          jams={"leg_1": 2})
    assert res.ok, res.reason
    d = trace.of_type("decision")
    assert [x["choice"] for x in d[:5]] == ["GRASP(leg_1)", "INSERT(leg_1)", "INSERT(leg_1)",
                                            "WIGGLE(leg_1)", "INSERT(leg_1)"]
    spent = {o["key"]: o for o in d[3]["options"]}["INSERT(leg_1)"]
    assert not spent["feasible"] and spent["violations"] == ["retry_limit"]
    assert "failed 2 times in a row" in spent["why"]
    # once another option ran, the insertion is offered again (and now goes home)
    assert {o["key"]: o for o in d[4]["options"]}["INSERT(leg_1)"]["feasible"]


def test_without_a_retry_limit_the_same_policy_retries_until_it_succeeds(tmp_path):
    res, trace, _ = run(tmp_path, lambda ctx: Stubborn(), jams={"leg_1": 2})
    assert res.ok, res.reason
    assert [x["choice"] for x in trace.of_type("decision")[:4]] == [
        "GRASP(leg_1)", "INSERT(leg_1)", "INSERT(leg_1)", "INSERT(leg_1)"]


PER_PART = """
root:
  for_each:
    var: part
    child:
      arbiter:
        name: "one part {part}"
        until: {condition: {check: done, params: {part: "{part}"}}}
        max_decisions: 10
        max_failures: 3
        retry_limit: {GRASP: 1, INSERT: 1}
        options:
          - primitive: {skill: GRASP, params: {part: "{part}"}}
          - primitive: {skill: INSERT, params: {part: "{part}"}}
"""


def test_a_retry_limit_never_leaves_no_feasible_option(tmp_path):
    # one arbiter per part: after a failed GRASP of leg_1 nothing but that GRASP is feasible
    # (INSERT needs the part in the hand), so it stays offered despite the limit of 1
    res, trace, _ = run(tmp_path, lambda ctx: Stubborn(), body=PER_PART, misses={"leg_1": 2})
    assert res.ok, res.reason
    d = trace.of_type("decision")
    assert [x["choice"] for x in d[:4]] == ["GRASP(leg_1)", "GRASP(leg_1)", "GRASP(leg_1)",
                                            "INSERT(leg_1)"]
    again = {o["key"]: o for o in d[1]["options"]}["GRASP(leg_1)"]
    assert again["feasible"] and again["violations"] == []


@pytest.mark.parametrize("limit, says", [
    ("{INSERT: 0}", "retry_limit.INSERT]: expected an integer >= 1, got 0"),
    ("{INSRT: 2}", "retry_limit.INSRT]: unknown skill 'INSRT'"),
    ("2", "retry_limit]: expected a mapping of skill name -> count"),
])
def test_a_bad_retry_limit_is_refused_with_its_key(tmp_path, limit, says):
    eng, _ = fake_engine()
    with pytest.raises(ConfigError) as e:
        eng.load(write_tree(tmp_path, HEAD + textwrap.dedent(_with_retry_limit(FLAT, limit))))
    assert says in str(e.value)
