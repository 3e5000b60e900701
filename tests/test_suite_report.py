"""Reports carry the paper's tables; numbers come straight from the metrics."""

import json
from dataclasses import replace

from arch_bt.suite.metrics import Attempt, TrialRecord
from arch_bt.suite.report import build_report, to_markdown, write_report
from tests.test_suite_runner import suite


def records():
    ok = (Attempt("GRASP", "a", True), Attempt("INSERT", "a", True))
    retry = (Attempt("GRASP", "b", False, "grasp_slip"), Attempt("GRASP", "b", True),
             Attempt("INSERT", "b", False, "jam"))
    return [TrialRecord(0, 10, True, 2, ok, sim_s=10, wall_s=1),
            TrialRecord(1, 11, False, 2, retry, sim_s=20, wall_s=2),
            TrialRecord(2, 12, False, 2, (), error="Traceback\nRuntimeError: boom")]


def test_per_part_report_has_one_row_per_object_with_stage_rates(tmp_path):
    s = replace(suite(trials=1), parts=("a", "b", "c"), per_part=True)
    rep = build_report(s, records(), ["a", "b", "c"])
    rows = {o["object"]: o for o in rep["objects"]}
    assert rows["a"]["sr"] == 1.0 and rows["a"]["grasped"] == 1.0 and rows["a"]["inserted"] == 1.0
    assert rows["b"]["sr"] == 0.0 and rows["b"]["grasped"] == 0.5 and rows["b"]["inserted"] == 0.0
    assert rows["c"]["grasped"] is None
    assert rep["summary"]["sr"] == 1 / 3 and rep["summary"]["errors"] == 1
    assert rep["failures"] == {"GRASP:grasp_slip": 1, "INSERT:jam": 1, "episode:error": 1}
    md = to_markdown(rep)
    assert "| fake | 3 | 33.3 |" in md and "| b | 1 | 0.0 | 50.0 (2) | 0.0 (1) |" in md
    assert "trial 2 (seed 12): `RuntimeError: boom`" in md
    paths = write_report(tmp_path, rep)
    assert json.loads(paths["json"].read_text())["summary"]["trials"] == 3
    assert "<table>" in paths["html"].read_text()
