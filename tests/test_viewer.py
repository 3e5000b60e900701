"""The trace viewer without a browser: the model it draws agrees with the trace (and with
``arch trace show``'s counts), the page is one self-contained file, ``arch trace view`` refuses
what it cannot read, and ``arch trace follow`` keeps up with a growing trace."""

from __future__ import annotations

import io
import json
import re

import numpy as np
import pytest

from arch_bt.cli import main
from arch_bt.engine import TRACE_SCHEMA, read_trace
from arch_bt.engine.report import node_stats
from arch_bt.viewer import build_model, render_html, write_viewer
from arch_bt.viewer.follow import TraceTail, follow, render
from arch_bt.viewer.model import STATUSES
from arch_bt.viewer.synthetic import write_synthetic_trace
from tests.test_engine_trace import trace_file  # noqa: F401 - the fixture: a fake episode


def _lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def _write(path, records):
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


def embedded_model(page: str) -> dict:
    m = re.search(r'<script id="model" type="application/json">(.*?)</script>', page, re.S)
    assert m, "the page embeds its model"
    return json.loads(m.group(1))


def test_the_model_pairs_every_primitive_and_counts_like_trace_show(trace_file):  # noqa: F811
    trace = read_trace(trace_file)
    model = build_model(trace, trace_file)
    starts, ends = trace.of_type("primitive_start"), trace.of_type("primitive_end")
    assert len(model.bars) == len(starts) == len(ends)
    assert [b.skill for b in model.bars] == [s["skill"] for s in starts]
    jam = [b for b in model.bars if b.outcome == "failure"]
    assert len(jam) == 1 and jam[0].reason == "jam" and jam[0].params["part"] == "leg_2"
    assert all(b.t0 <= b.t1 for b in model.bars)
    stats = node_stats(trace)
    for n in model.nodes:
        s = stats[n.id]
        if "ends" in s:  # a primitive: counted from its executions, as trace show's "ends"
            ends = s["ends"]
            assert (n.runs, n.success, n.failure) == (sum(ends.values()), ends["success"],
                                                      ends["failure"])
        else:
            assert (n.runs, n.success, n.failure) == (s["runs"], s["success"], s["failure"])
        last = [r for r in model.transitions if r[1] == n.id]
        if last:  # the last transition carries the node's status counts and its final status
            assert STATUSES[last[-1][2]] == s["final"]
            assert (last[-1][3], last[-1][4]) == (s["runs"], s["failure"])
    insert = next(n for n in model.nodes if n.detail == "INSERT")
    assert (insert.runs, insert.failure) == (5, 1)  # 4 parts + the retry after the jam
    root = next(n for n in model.nodes if n.parent is None)
    assert root.running_s == pytest.approx(model.t_end, abs=model.dt)  # it ran throughout
    assert [f.reason for f in model.failures] == ["jam"]


def test_each_decision_carries_its_options_scores_and_what_it_led_to(trace_file):  # noqa: F811
    trace = read_trace(trace_file)
    model = build_model(trace, trace_file)
    raw = trace.of_type("decision")
    assert len(model.decisions) == len(raw) == 9
    ends = {e["index"]: e for e in trace.of_type("option_end")}
    for d, r in zip(model.decisions, raw):
        assert [o["key"] for o in d.options] == [o["key"] for o in r["options"]]
        assert all(o["score"] == r["scores"].get(o["key"]) for o in d.options)
        assert d.outcome == ends[d.index]["outcome"] and d.end_t == ends[d.index]["t"]
        led = [model.bars[i] for i in d.bars]
        assert len(led) == 1 and f"{led[0].skill}({led[0].params['part']})" == d.choice
    recovery = next(d for d in model.decisions if d.trigger == "after_failure")
    assert recovery.last_failure.startswith("jam") and recovery.choice == "INSERT(leg_2)"
    assert recovery.outcome == "success"


def test_plots_use_the_state_lines_and_goal_distances(trace_file):  # noqa: F811
    trace = read_trace(trace_file)
    model = build_model(trace, trace_file)
    assert model.series_source == "state" and not model.notes
    assert len(model.series["t"]) == len(trace.of_type("state")) > 0
    assert set(model.series) == {"t", "ee_z", "grip", "fmag", "fz"}
    assert model.series["ee_z"][0] == pytest.approx(0.4)  # the fake arm stays at z = 0.4
    assert set(model.distances) == {"leg_1", "leg_2", "foot_1", "foot_2"}
    for part, d in model.distances.items():
        assert len(d["t"]) == len(d["d"]) >= len(trace.of_type("snapshot"))
        assert all(x >= 0 for x in d["d"])


def test_an_older_trace_without_state_lines_or_goals_plots_its_snapshots(trace_file, tmp_path):  # noqa: F811
    recs = [r for r in _lines(trace_file) if r["type"] != "state"]
    recs[0].pop("goals")
    old = _write(tmp_path / "old.jsonl", recs)
    model = build_model(read_trace(old), old)
    assert model.series_source == "snapshot"
    assert len(model.series["t"]) == sum(1 for r in recs if r["type"] == "snapshot")
    assert model.distances == {}
    assert any("no 'state' lines" in n for n in model.notes)
    assert any("no goal poses" in n for n in model.notes)


def test_a_truncated_trace_gives_an_incomplete_model_with_an_open_primitive(trace_file, tmp_path):  # noqa: F811
    text = trace_file.read_text()
    start = text.index('"type":"primitive_start"', len(text) // 2)
    cut_at = text.index("\n", start) + 20  # mid-line (its snapshot), while a primitive runs
    cut = tmp_path / "cut.jsonl"
    cut.write_text(text[:cut_at])
    model = build_model(read_trace(cut), cut)
    assert not model.complete and model.truncated and model.result is None
    open_ = [b for b in model.bars if b.outcome == "open"]
    assert len(open_) == 1 and open_[0].t1 == model.t_end
    assert model.decisions[-1].outcome == "open" and model.decisions[-1].end_t is None


def test_the_page_is_self_contained_and_embeds_the_model_safely(trace_file, tmp_path):  # noqa: F811
    recs = _lines(trace_file)
    hostile = "</script><script>alert(1)</script><!--"
    for r in recs:
        if r["type"] == "primitive_end" and r["outcome"] == "failure":
            r["message"] = hostile
    path = _write(tmp_path / "hostile.jsonl", recs)
    model = build_model(read_trace(path), path)
    page = render_html(model)
    assert page.count("<script") == 2 and page.count("</script>") == 2  # model + code, no more
    assert embedded_model(page) == json.loads(json.dumps(model.to_json()))
    assert any(b["message"] == hostile for b in embedded_model(page)["bars"])
    # nothing is fetched: no external scripts, styles, images or requests
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", page)
    assert "@import" not in page and "fetch(" not in page and "XMLHttpRequest" not in page


def test_a_camera_image_beside_the_trace_is_embedded(trace_file, tmp_path):  # noqa: F811
    from arch_bt.imageio import write_png
    import numpy as np

    assert build_model(read_trace(trace_file), trace_file).image is None
    write_png(trace_file.with_suffix(".png"), np.full((8, 8, 3), 200, np.uint8))
    model = build_model(read_trace(trace_file), trace_file)
    assert model.image is not None and model.image.startswith("data:image/png;base64,")


def test_cli_view_writes_the_page_beside_the_trace(trace_file, capsys):  # noqa: F811
    assert main(["trace", "view", str(trace_file)]) == 0
    out = trace_file.with_suffix(".html")
    assert out.is_file() and str(out) in capsys.readouterr().out
    assert embedded_model(out.read_text())["info"]["file"] == trace_file.name


@pytest.mark.parametrize("first, expected", [
    ({"type": "header", "schema": "arch-bt/trace/9"},
     "unknown trace schema 'arch-bt/trace/9'; this version of ARCH-BT reads 'arch-bt/trace/1'"),
    ({"type": "status", "tick": 0}, "no header line; not an ARCH-BT trace"),
])
def test_cli_view_refuses_a_trace_it_cannot_read(tmp_path, capsys, first, expected):
    bad = _write(tmp_path / "bad.jsonl", [first])
    assert main(["trace", "view", str(bad), "--out", str(tmp_path / "bad.html")]) == 2
    err = capsys.readouterr().err
    assert expected in err and str(bad) in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "bad.html").exists()


def test_the_synthetic_120_node_25000_tick_trace_makes_a_page_under_5_mb(tmp_path):
    path = write_synthetic_trace(tmp_path / "big.jsonl", n_nodes=120, ticks=25_000)
    trace = read_trace(path)
    assert len(trace.header["nodes"]) == 120 and trace.result["ticks"] >= 24_900
    assert trace.header["schema"] == TRACE_SCHEMA
    page = write_viewer(path, tmp_path / "big.html")
    assert page.stat().st_size < 5_000_000
    model = embedded_model(page.read_text())
    assert len(model["nodes"]) == 120 and len(model["series"]["t"]) >= 2400
    assert len(model["decisions"]) == trace.result["decisions"] > 100


# --- follow -----------------------------------------------------------------------------------
def test_follow_keeps_up_with_a_growing_trace_line_by_line(trace_file, tmp_path):  # noqa: F811
    data = trace_file.read_bytes()
    live = tmp_path / "live.jsonl"
    live.write_bytes(b"")
    tail = TraceTail(live)
    assert tail.poll() == 0 and "waiting" in render(tail)
    seen_running = False
    for i in range(0, len(data), 997):  # arbitrary chunks: lines arrive cut in the middle
        with open(live, "ab") as f:
            f.write(data[i:i + 997])
        tail.poll()
        seen_running |= "now: INSERT(leg_2)" in render(tail)
    assert seen_running and tail.finished
    assert tail.lines == len(data.splitlines())
    expected = node_stats(read_trace(trace_file))
    assert {n: (s["runs"], s["failure"], s["final"]) for n, s in tail.stats.items()} == \
        {n: (s["runs"], s["failure"], s["final"]) for n, s in expected.items()}
    assert {n: dict(c) for n, c in tail.executions.items()} == \
        {n: dict(s["ends"]) for n, s in expected.items() if "ends" in s}
    text = render(tail)
    assert "runs 5, ok 4, failed 1" in text  # INSERT: 4 parts and the retry after the jam
    assert "FINISHED: SUCCESS" in text and "[+] assemble  <arbiter>" in text
    assert "after_failure: INSERT(leg_2)" in text and "last failure:" in text


def test_follow_stops_at_its_timeout_on_a_trial_that_does_not_end(trace_file, tmp_path):  # noqa: F811
    text = trace_file.read_text()
    cut = tmp_path / "running.jsonl"
    cut.write_text(text[: len(text) // 2])
    now = [0.0]

    def sleep(s):
        now[0] += s

    out = io.StringIO()
    tail = follow(cut, interval=1.0, timeout=5.0, stream=out, clock=lambda: now[0], sleep=sleep)
    assert not tail.finished and now[0] == pytest.approx(5.0)
    assert out.getvalue().count("tree (status now") == 1  # nothing new: drawn once


def test_cli_follow_once_draws_the_tree_and_refuses_an_unknown_schema(trace_file, tmp_path,  # noqa: F811
                                                                     capsys):
    assert main(["trace", "follow", str(trace_file), "--once"]) == 0
    out = capsys.readouterr().out
    assert "tree (status now; runs, ok, failed):" in out and "last 5 decisions:" in out
    bad = _write(tmp_path / "v9.jsonl", [{"type": "header", "schema": "arch-bt/trace/9"}])
    assert main(["trace", "follow", str(bad), "--once"]) == 2
    assert "unknown trace schema 'arch-bt/trace/9'" in capsys.readouterr().err
    assert main(["trace", "follow", str(tmp_path / "none.jsonl"), "--once"]) == 2


@pytest.mark.sim
def test_a_perception_trial_writes_its_first_camera_frame_for_the_viewer(trace_file):  # noqa: F811
    from arch_bt.imageio import read_png_size
    from arch_bt.suite.episode import write_start_image
    from perception.world import PerceptionWorld
    from tests.test_perception_in_the_loop import _beam

    task, scene = _beam()
    try:
        world = PerceptionWorld(scene.backend, task)
        first = world.first_frame_image()
        world.refresh()  # a later frame does not replace the first
        assert np.array_equal(world.first_frame_image(), first)
        write_start_image(world, trace_file.with_suffix(".png"))
    finally:
        scene.close()
    h, w = first.shape[:2]
    half = (w - 8) // 2  # camera | the same frame with the estimates drawn over it
    assert first.shape[2] == 3 and w == 2 * half + 8
    assert not np.array_equal(first[:, :half], first[:, half + 8:])
    assert read_png_size(trace_file.with_suffix(".png")) == (w, h)
    assert build_model(read_trace(trace_file), trace_file).image.startswith("data:image/png")


def test_a_non_finite_number_in_the_model_is_written_as_null(trace_file):  # noqa: F811
    model = build_model(read_trace(trace_file), trace_file)
    model.faults.append({"kind": "odd", "t": float("nan")})
    assert embedded_model(render_html(model))["faults"][-1] == {"kind": "odd", "t": None}


def test_a_trial_scored_failed_says_so_beside_the_robots_success(trace_file, tmp_path):  # noqa: F811
    recs = _lines(trace_file)
    assert any(r.get("type") == "result" for r in recs)
    verdict = {"type": "verdict", "success": False, "truly_assembled": ["leg_1"],
               "not_assembled": ["leg_2"], "scored_by": "ground truth (suite scorer)"}
    scored = _write(tmp_path / "scored.jsonl", recs + [verdict])
    model = build_model(read_trace(scored), scored)
    assert model.verdict["not_assembled"] == ["leg_2"]
    assert build_model(read_trace(trace_file), trace_file).verdict is None  # none written
    page = render_html(model)
    assert embedded_model(page)["verdict"]["success"] is False
    assert "SCORED FAILED" in page  # the badge's text is in the page's script
