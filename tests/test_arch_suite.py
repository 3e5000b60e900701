"""A suite with the shipped DiT checkpoint runs end to end (CI): the learned arbiter decides
every step from perception's estimates, each decision's full score distribution and latency go
into the trace, and the report labels the policy."""

from __future__ import annotations

import dataclasses

import pytest

from arch_bt.engine import read_trace
from arch_bt.suite.episode import run_trial
from arch_bt.suite.report import build_report
from arch_bt.suite.spec import load_suite
from tests.conftest import REPO

pytestmark = pytest.mark.sim


def test_one_beam_trial_with_the_shipped_dit_arbiter_and_perception(tmp_path):
    suite = dataclasses.replace(load_suite(REPO / "scenarios" / "arch_beam.yaml"), trials=1)
    assert suite.perception and suite.policy.name == "dit"
    rec = run_trial(suite, 0, tmp_path)
    trace = read_trace(rec.trace)
    assert trace.header["policy"] == "dit" and trace.header["world"] == "perception"
    (verdict,) = trace.of_type("verdict")  # the ground-truth score, in the trace itself
    assert verdict["success"] == rec.success
    assert verdict["truly_assembled"] == rec.extra["truly_assembled"]
    decisions = trace.of_type("decision")
    assert decisions and all(d["policy"] == "dit" for d in decisions)
    for d in decisions:
        offered = {o["key"] for o in d["options"]}
        assert set(d["scores"]) == offered  # the full distribution, every offered option
        assert abs(sum(d["scores"].values()) - 1.0) < 1e-3
        feasible = {o["key"] for o in d["options"] if o["feasible"]}
        if d["choice"] is not None and feasible:
            assert d["choice"] in feasible  # the mask is on by default
        assert d["policy_info"]["latency_ms"] > 0
    assert rec.extra["truly_assembled"], "the learned arbiter assembled nothing"
    report = build_report(suite, [rec], ["leg_1"])
    assert report["suite"]["policy"]["privileged"] is False
