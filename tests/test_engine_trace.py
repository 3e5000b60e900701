"""Traces: streamed JSONL with a versioned header; a round trip through show/summary; a
truncated trace still reads; the tree exports to Graphviz; the CLI commands."""

from __future__ import annotations

import io
import json
import shutil
import textwrap

import pytest

from arch_bt.cli import main
from arch_bt.engine import (TRACE_SCHEMA, TREE_SCHEMA, TraceError, TraceWriter, make_policy,
                            read_trace, run_episode)
from arch_bt.engine.report import dot_from_nodes, node_stats, show, summary, write_graph
from tests.conftest import REPO
from tests.test_engine_arbiter import FLAT
from tests.test_engine_fakes import fake_context, fake_engine, write_tree

HEAD = f"schema: {TREE_SCHEMA}\ntask: {REPO}/tasks/beam.yaml\n"


@pytest.fixture
def trace_file(tmp_path):
    eng, _ = fake_engine({"leg_2": 1})
    tree = eng.build(eng.load(write_tree(tmp_path, HEAD + textwrap.dedent(FLAT))))
    ctx = fake_context()
    path = tmp_path / "ep.jsonl"
    w = TraceWriter.open(path)
    res = run_episode(tree, ctx, make_policy("oracle", ctx), trace=w, seed=11,
                      snapshot_every=10)
    w.close()
    assert res.ok
    return path


def test_round_trip_header_events_and_result(trace_file):
    t = read_trace(trace_file)
    h = t.header
    assert h["schema"] == TRACE_SCHEMA and h["task"] == "beam" and h["policy"] == "oracle"
    assert h["seed"] == 11 and h["code"]["package"] and len(h["code"].get("git_sha", "x")) >= 1
    assert [n["type"] for n in h["nodes"]] == ["arbiter", "primitive", "primitive", "primitive"]
    assert t.complete and not t.truncated and t.result["status"] == "success"
    kinds = {r["type"] for r in t.records}
    assert {"status", "decision", "option_end", "primitive_start", "primitive_end", "snapshot",
            "result"} <= kinds
    snap = t.of_type("snapshot")[0]
    assert set(snap["parts"]) == {"leg_1", "leg_2", "foot_1", "foot_2"}
    assert len(snap["ee"]) == 7 and len(snap["wrench"]) == 6
    assert all("tick" in r and "t" in r for r in t.records if r["type"] != "result")
    s = summary(t)
    assert s["status"] == "success" and s["recoveries"] == 1
    assert s["primitives"]["INSERT"] == {"success": 4, "failure": 1}
    assert s["failure_reasons"] == {"jam": 1}


def test_show_lists_the_tree_the_timeline_decisions_and_failures(trace_file):
    text = show(read_trace(trace_file))
    assert "result: SUCCESS" in text
    assert "[+] assemble  <arbiter default>" in text and "decisions 9" in text
    assert "INSERT(part=leg_2)  failure at execute  jam: leg_2 jammed" in text
    assert "after_failure (jam: leg_2 jammed) -> INSERT(leg_2)" in text
    assert "failures:" in text


def test_show_counts_a_primitives_runs_from_its_executions(trace_file):
    """A primitive that fails and restarts within one tick leaves no status line for the
    restart: its runs and failures come from its primitive_start/end records."""
    trace = read_trace(trace_file)
    text = show(trace)
    for nid, s in node_stats(trace).items():
        if "ends" not in s:
            continue
        e = s["ends"]
        name = trace.nodes[nid]["name"]
        line = next(ln for ln in text.splitlines() if f"] {name}  <" in ln)
        assert (f"runs {sum(e.values())}, ok {e.get('success', 0)}, "
                f"failed {e.get('failure', 0)}") in line, line


def test_a_truncated_trace_still_reads(trace_file, tmp_path):
    data = trace_file.read_text()
    cut = tmp_path / "cut.jsonl"
    cut.write_text(data[: len(data) // 2])  # cut mid-line, as a killed run would leave it
    t = read_trace(cut)
    assert t.truncated and not t.complete and t.header["task"] == "beam"
    assert len(t.records) > 5
    assert "INCOMPLETE: no result line" in show(t)
    assert summary(t)["status"] is None
    with pytest.raises(TraceError, match="no header"):
        (tmp_path / "junk.jsonl").write_text('{"type": "status"}\n')
        read_trace(tmp_path / "junk.jsonl")


def test_the_trace_is_flushed_line_by_line(tmp_path):
    eng, _ = fake_engine()
    tree = eng.build(eng.load(write_tree(tmp_path, HEAD + "root:\n  primitive: "
                                                      "{skill: COUNT, params: {n: 30}}\n")))
    ctx = fake_context()
    path = tmp_path / "live.jsonl"
    seen = []

    class Peek:
        name = "COUNT"
        Params = eng.skills.get("COUNT").Params

        def preconditions(self, c, p):
            return []

        def execute(self, c, p):
            for _ in range(3):
                yield
                seen.append(path.read_text().count("\n"))
            from arch_bt.skill import SkillResult
            return SkillResult.success()

        def postconditions(self, c, p):
            return []

    eng.skills._skills["COUNT"] = Peek()  # swap the implementation under the built tree
    tree = eng.build(eng.load(write_tree(tmp_path, HEAD + "root:\n  primitive: "
                                                      "{skill: COUNT}\n")))
    w = TraceWriter.open(path)
    run_episode(tree, ctx, None, trace=w)
    w.close()
    assert seen[-1] >= 3  # header, status, primitive_start on disk while the skill runs


def test_dot_export_colours_final_statuses(trace_file, tmp_path):
    t = read_trace(trace_file)
    dot = dot_from_nodes(t.header["nodes"], node_stats(t), title="beam")
    assert dot.startswith('digraph "beam"') and "n0 -> n1;" in dot
    assert "fillcolor=palegreen" in dot and "doubleoctagon" in dot
    out = write_graph(dot, tmp_path / "tree.dot")
    assert out.read_text() == dot
    if shutil.which("dot"):
        svg = write_graph(dot, tmp_path / "tree.svg")
        assert "<svg" in svg.read_text()


def test_cli_trace_show_summary_and_graph(trace_file, tmp_path, capsys):
    assert main(["trace", "summary", str(trace_file)]) == 0
    assert "beam / tree / oracle seed 11: SUCCESS" in capsys.readouterr().out
    assert main(["trace", "summary", str(trace_file), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["recoveries"] == 1
    assert main(["trace", "show", str(trace_file), "--graph", str(tmp_path / "g.dot")]) == 0
    out = capsys.readouterr().out
    assert "arbiter decisions:" in out and (tmp_path / "g.dot").exists()
    assert main(["trace", "show", str(tmp_path / "missing.jsonl")]) == 2
    assert "trace file not found" in capsys.readouterr().err


def test_cli_tree_schema_validate_and_errors(tmp_path, capsys):
    assert main(["tree", "schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["properties"]["schema"]["const"] == TREE_SCHEMA
    bad = write_tree(tmp_path, HEAD + "root:\n  sequence: {children: [{primitive: "
                                      "{skill: NOPE}}]}\n")
    assert main(["tree", "validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "missing required key 'memory'" in err and "unknown skill 'NOPE'" in err
