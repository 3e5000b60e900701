"""Re-scoring a run from its traces: a trial the robot finished and the suite scored "not
assembled" is scored again from the last true poses; other trials keep their outcome."""

from __future__ import annotations

import importlib.util
import json

from arch_bt.engine.trace import TRACE_SCHEMA
from arch_bt.tasks import load_task
from tests.conftest import REPO, bench_module

rescore = bench_module("rescore")

TASK = REPO / "tasks" / "beam.yaml"


def _pose(p):
    return list(p.position) + list(p.orientation)


def test_a_finished_trial_scored_out_only_by_a_flipped_leg_is_rescored_successful(tmp_path):
    task = load_task(TASK)
    home = {p: _pose(task.goal_pose(p)) for p in task.movable_parts}
    flipped = dict(home, leg_2=_pose(task.goal_pose("leg_2") @ task.geometry("leg_2").flip))
    trials = []
    (tmp_path / "traces").mkdir()
    for k, (status, poses) in enumerate([("success", flipped), ("failure", flipped),
                                         ("success", home)]):
        lines = [{"type": "header", "schema": TRACE_SCHEMA},
                 {"type": "snapshot", "t": 1.0, "parts": poses},
                 {"type": "result", "status": status, "reason": ""}]
        (tmp_path / "traces" / f"trial_{k}.jsonl").write_text(
            "\n".join(json.dumps(x) for x in lines) + "\n")
        trials.append({"seed": k, "success": k == 2, "trace": f"traces/trial_{k}.jsonl",
                       "failure_reasons": [] if k == 2 else ["not_assembled: leg_2's foot"],
                       "extra": {}})
    (tmp_path / "results.json").write_text(json.dumps(
        {"suite": {"task": str(TASK)}, "trials": trials}))
    res = rescore.rescore(tmp_path)
    assert [t["success"] for t in res["trials"]] == [True, False, True]
    assert res["rescored"]["seeds_now_successful"] == [0]
    assert res["trials"][0]["failure_reasons"] == [] and "rescored" in res["trials"][0]["extra"]
