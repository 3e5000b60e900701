"""The camera-check benchmark scores each distinct check of a booked part against the truth in
the trace, and counts what the rule "withdraw after N contradicting checks in a row" would do."""

from __future__ import annotations

import importlib.util
import json

from arch_bt.engine.trace import TRACE_SCHEMA
from arch_bt.tasks import load_task
from tests.conftest import REPO, bench_module

camera_checks = bench_module("camera_checks")

TASK = REPO / "tasks" / "beam.yaml"


def _pose(p):
    return list(p.position) + list(p.orientation)


def _run(tmp_path, trials: list[list[tuple[bool, bool]]]):
    """A suite folder whose trial k has one snapshot per (leg_1 truly home, check contradicts)."""
    task = load_task(TASK)
    home = task.goal_pose("leg_1")  # the base is fixed at its nominal pose: the goal in the world
    off = list(home.position)
    off[0] += 0.02  # 20 mm beside its goal: truly out
    (tmp_path / "trials").mkdir()
    (tmp_path / "traces").mkdir()
    (tmp_path / "suite.json").write_text(json.dumps({"settings": {"task": str(TASK)}}))
    for k, checks in enumerate(trials):
        lines = [{"type": "header", "schema": TRACE_SCHEMA}]
        for i, (is_home, says) in enumerate(checks):
            truth = _pose(home) if is_home else off + list(home.orientation)
            lines.append({"type": "snapshot", "t": float(i), "parts": {"leg_1": truth},
                          "checks": {"leg_1": {"seen": True, "lateral_m": 0.001 * i,
                                               "contradicts": says}}})
        (tmp_path / "traces" / f"trial_{k:04d}.jsonl").write_text(
            "\n".join(json.dumps(x) for x in lines) + "\n")
        (tmp_path / "trials" / f"trial_{k:04d}.json").write_text(json.dumps(
            {"seed": k, "trace": f"traces/trial_{k:04d}.jsonl"}))
    return tmp_path


def test_checks_are_scored_against_the_truth_and_the_in_a_row_rules_counted(tmp_path):
    run = _run(tmp_path, [
        # truly home, one false alarm then agreement: only the one-check rule would withdraw
        [(True, True), (True, False)],
        # knocked out, seen so twice: the one- and two-check rules withdraw it, rightly
        [(True, False), (False, True), (False, True)],
    ])
    r = camera_checks.score_run(run)
    assert r["counts"] == {"confirmed": 2, "false_alarm": 1, "hit": 2}
    assert r["precision"] == round(2 / 3, 3) and r["recall"] == 1.0
    w = r["withdrawals"]
    assert w["after_1_in_a_row"] == {"wrong": 1, "right": 1, "trials_wrong": 1, "trials_right": 1}
    assert w["after_2_in_a_row"] == {"right": 1, "trials_right": 1}
    assert w["after_3_in_a_row"] == {}
