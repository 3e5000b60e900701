"""A suite's report.html: SR with its Wilson interval, failures by primitive and reason, one row
per trial linking to the trial's viewer (written beside its trace, and only re-written when the
trace changed); the Markdown report is unchanged by any of it."""

from __future__ import annotations

import re
import shutil
import textwrap
from dataclasses import replace

import pytest

from arch_bt.engine import TraceWriter, make_policy, run_episode
from arch_bt.suite.metrics import Attempt, TrialRecord, spl
from arch_bt.suite.report import build_report, to_markdown, write_report
from arch_bt.suite.stats import wilson
from tests.test_engine_arbiter import FLAT
from tests.test_engine_fakes import fake_context, fake_engine, write_tree
from tests.test_engine_trace import HEAD
from tests.test_suite_runner import suite


def _episode(tmp_path, out, i, jams):
    eng, _ = fake_engine(jams)
    tree = eng.build(eng.load(write_tree(tmp_path, HEAD + textwrap.dedent(FLAT), f"t{i}.yaml")))
    ctx = fake_context()
    path = out / "traces" / f"trial_{i:04d}.jsonl"
    w = TraceWriter.open(path)
    run_episode(tree, ctx, make_policy("oracle", ctx), trace=w, seed=i)
    w.close()
    return f"traces/trial_{i:04d}.jsonl"


@pytest.fixture
def suite_out(tmp_path):
    """A suite's output folder: two trials with traces (one recovers from a jam), one crash."""
    out = tmp_path / "run"
    ok = (Attempt("GRASP", "leg_1", True), Attempt("INSERT", "leg_1", True))
    jam = (Attempt("GRASP", "leg_2", True), Attempt("INSERT", "leg_2", False, "jam"),
           Attempt("INSERT", "leg_2", True))
    recs = [TrialRecord(0, 10, True, 2, ok, sim_s=3.0, wall_s=1.5,
                        trace=_episode(tmp_path, out, 0, None)),
            TrialRecord(1, 11, True, 2, jam, failure_reasons=("jam",), sim_s=4.0, wall_s=2.0,
                        trace=_episode(tmp_path, out, 1, {"leg_2": 1})),
            TrialRecord(2, 12, False, 2, (), error="Traceback\nRuntimeError: boom")]
    return out, recs


def test_the_report_links_every_trial_with_a_trace_to_its_viewer(suite_out):
    out, recs = suite_out
    rep = build_report(suite(trials=3), recs, ["leg_1", "leg_2"], out=out)
    rows = rep["trial_table"]
    assert [r["trial"] for r in rows] == [0, 1, 2]
    assert [r["spl"] for r in rows] == [spl([r]) for r in recs]
    assert rows[1]["decisions"] == 9 and rows[1]["failure_reasons"] == ["jam"]
    assert rows[2]["viewer"] is None and rows[2]["error"] == "RuntimeError: boom"
    paths = write_report(out, rep)
    page = paths["html"].read_text()
    for r in rows[:2]:
        assert (out / r["viewer"]).is_file() and f"href='{r['viewer']}'" in page
    assert page.count("<tr class='") == 3 and "crashed: RuntimeError: boom" in page
    lo, hi = wilson(2, 3)
    assert f"Wilson 95 % {100 * lo:.1f}–{100 * hi:.1f} %" in page and "2 of 3" in page
    assert re.search(r"<rect class='seg'[^>]*><title>INSERT: jam × 1</title>", page)
    assert "episode: error × 1" in page
    assert paths["md"].read_text() == to_markdown(rep)  # the Markdown report stays as it was
    assert "<script" not in page and "http://" not in page.replace(
        "xmlns='http://www.w3.org/2000/svg'", "")


def test_viewers_are_rewritten_only_when_their_trace_changed(suite_out):
    out, recs = suite_out
    rep = build_report(suite(trials=3), recs, ["leg_1", "leg_2"], out=out)
    write_report(out, rep)
    pages = [out / r["viewer"] for r in rep["trial_table"] if r["viewer"]]
    before = [p.stat().st_mtime_ns for p in pages]
    write_report(out, rep)
    assert [p.stat().st_mtime_ns for p in pages] == before
    src = out / rep["trial_table"][0]["trace"]
    shutil.copy(src, src.with_name("copy"))
    src.with_name("copy").replace(src)  # the trace is newer now
    write_report(out, rep)
    assert pages[0].stat().st_mtime_ns > before[0] and pages[1].stat().st_mtime_ns == before[1]


def test_a_report_without_traces_still_renders(tmp_path):
    recs = [TrialRecord(0, 10, True, 2, (Attempt("GRASP", "a", True),)),
            replace(TrialRecord(1, 11, False, 2, ()), trace="traces/missing.jsonl")]
    rep = build_report(suite(trials=2), recs, ["a"], out=tmp_path)
    assert [r["viewer"] for r in rep["trial_table"]] == [None, None]
    page = write_report(tmp_path, rep)["html"].read_text()
    assert page.count("no trace") == 2 and "no failures" in page


def test_a_comparison_page_draws_every_run_overall_and_per_part():
    from arch_bt.suite.compare_html import comparison_html

    def run(k, n, spl):
        return {"trials": n, "successes": k, "sr": k / n, "sr_wilson95": [0.5, 0.95],
                "spl": spl}

    cmp = {"command": "python bench/compare_suites.py a b", "paired_seeds": 20,
           "seed_range": [3000, 3019],
           "runs": {"DiT": {"paired": run(15, 20, 0.7)}, "oracle": {"paired": run(19, 20, 0.9)}},
           "pairs": [{"a": "DiT", "b": "oracle", "a_only": 0, "b_only": 4,
                      "mcnemar_p": 0.0, "sr_difference_points": -20.0}],
           "by_part": {p: {"paired_seeds": 10, "runs": {"DiT": run(7, 10, 0.6),
                                                       "oracle": run(10, 10, 0.9)},
                           "pairs": [{"a": "DiT", "b": "oracle", "a_only": 0, "b_only": 3,
                                      "mcnemar_p": 0.25, "sr_difference_points": -30.0}]}
                       for p in ("hexagon", "star")}}
    page = comparison_html(cmp, {"DiT": "../dit/report.html"})
    assert page.count("class='sr-bar'") == 2 * 3 and page.count("class='spl-bar'") == 2 * 3
    assert "SR 75 % [50, 95] (15/20)" in page  # the whisker's interval, in the bar's title
    assert "< 0.0001" in page and "0.25" in page  # p, never a bare 0
    assert "href='../dit/report.html'" in page and "<script" not in page
