"""Recording demonstrations in the simulator: what is read back is what ran (decisions, their
outcomes and parameters, the low-level stream at the control rate), and the keyboard
demonstrator records exactly like the scripted one, infeasible choices flagged."""

from __future__ import annotations

import dataclasses
import io
import textwrap

import pytest

from arch_bt.demo.hdf5 import read_demos, summary_lines
from arch_bt.engine import read_trace
from arch_bt.suite.episode import run_trial
from arch_bt.suite.spec import load_suite
from tests.conftest import REPO

pytestmark = pytest.mark.sim


def _suite(tmp_path, policy="oracle", faults=""):
    p = tmp_path / "s.yaml"
    p.write_text(textwrap.dedent(f"""\
        schema: arch-bt/suite/1
        name: rec
        task: {REPO}/tasks/beam.yaml
        tree: {REPO}/tasks/trees/beam.yaml
        policy: {policy}
        trials: 1
        seed: 5100
        parts: [leg_1]
        record: true
        """) + faults)
    return load_suite(p)


def test_a_recorded_episode_reads_back_as_it_ran(tmp_path):
    suite = _suite(tmp_path, faults="faults:\n  - {kind: insert_fail, part: leg_1, attempts: 1}\n")
    rec = run_trial(suite, 0, tmp_path / "out")
    assert rec.success
    ds = read_demos(rec.extra["demo"])
    (ep,) = ds.episodes
    trace = read_trace(rec.trace)
    decisions = trace.of_type("decision")
    ends = {e["index"]: e for e in trace.of_type("option_end")}
    assert list(ep.option_key) == [d["choice"] for d in decisions]
    assert [int(x) for x in ep.outcome] == [1 if ends[d["index"]]["outcome"] == "success"
                                            else 0 for d in decisions]
    assert list(ep.option_key) == ["GRASP(leg_1)", "INSERT(leg_1)", "INSERT(leg_1)"]
    assert ep.outcome_reason[1].startswith(ends[1]["reason"].split(":")[0])
    # the observation is the world model's, in the documented encoding
    assert ep.obs["part_held"][1].tolist() == [1.0]  # the suite spawns leg_1 only
    assert ep.obs["option_feasible"][0][0, 0]  # GRASP(leg_1) was feasible at the start
    assert ep.obs["trigger"].tolist() == [0, 1, 2]
    # the low-level stream: one row per control tick, commands included
    ticks = trace.result["ticks"]
    assert abs(len(ep.lowdim["t"]) - ticks) <= 1
    assert ep.lowdim["joint_cmd"].shape == (len(ep.lowdim["t"]), 7)
    assert ep.attrs["success"] and ep.attrs["recoveries"] == 1 and ep.attrs["seed"] == 5100
    assert ds.attrs["code"]["package"]
    assert any("1 recoveries" in line for line in summary_lines(ds))


def test_the_keyboard_demonstrator_records_like_any_policy_with_infeasible_choices_flagged(
        tmp_path, monkeypatch):
    # an operator who first picks INSERT with an empty hand (infeasible: runs, fails), then
    # grasps and inserts
    monkeypatch.setattr("sys.stdin", io.StringIO("insert leg_1\ngrasp leg_1\n2\n"))
    monkeypatch.setattr("sys.stdout", io.StringIO())
    suite = dataclasses.replace(_suite(tmp_path, policy="keyboard"))
    rec = run_trial(suite, 0, tmp_path / "out")
    assert rec.success
    (ep,) = read_demos(rec.extra["demo"]).episodes
    assert list(ep.option_key) == ["INSERT(leg_1)", "GRASP(leg_1)", "INSERT(leg_1)"]
    assert ep.attrs["policy"] == "keyboard"
    skill, part = ep.actions[0]
    assert not ep.obs["option_feasible"][0][skill, part]  # flagged: infeasible when chosen
    assert [int(x) for x in ep.outcome] == [0, 1, 1]
    assert any("[infeasible when chosen]" in line
               for line in summary_lines(read_demos(rec.extra["demo"])))
