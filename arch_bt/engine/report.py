"""Reading a trace for a person: ``arch trace show`` / ``arch trace summary``, and Graphviz dot
export of a tree (offline, from a built tree) or of a trace (coloured by final status).
Works on truncated traces: what is there is shown, and the missing end is said so."""

from __future__ import annotations

import shutil
import subprocess
from collections import Counter, defaultdict
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from arch_bt.engine.trace import Trace
from arch_bt.errors import ArchError

_MARK = {"SUCCESS": "+", "FAILURE": "x", "RUNNING": "*", "INVALID": " "}
_COLOR = {"SUCCESS": "palegreen", "FAILURE": "salmon", "RUNNING": "lightblue", "INVALID": "white"}
_SHAPE = {"sequence": "box", "selector": "octagon", "parallel": "parallelogram",
          "arbiter": "doubleoctagon", "for_each": "box3d", "primitive": "ellipse",
          "condition": "diamond"}


def new_node_stats() -> dict[str, Any]:
    return {"final": "INVALID", "runs": 0, "success": 0, "failure": 0}


def count_status(s: dict[str, Any], r: dict[str, Any]) -> None:
    """Count one ``status`` transition into a node's stats (the one definition of a node's runs:
    a run starts when it turns RUNNING, or ends SUCCESS/FAILURE within one tick)."""
    s["final"] = r["to"]
    if r["to"] == "RUNNING" and r["from"] != "RUNNING":
        s["runs"] += 1
    elif r["to"] in ("SUCCESS", "FAILURE"):
        if r["from"] != "RUNNING":
            s["runs"] += 1
        s[r["to"].lower()] += 1
        s["last_msg"] = r.get("msg", "")


def node_stats(trace: Trace) -> dict[int, dict[str, Any]]:
    stats: dict[int, dict[str, Any]] = defaultdict(new_node_stats)
    for r in trace.of_type("status"):
        count_status(stats[r["node"]], r)
    for r in trace.of_type("primitive_end"):  # exact, even for same-tick restarts
        s = stats[r["node"]]
        s.setdefault("ends", Counter())[r["outcome"]] += 1
    for r in trace.of_type("decision"):
        stats[r["node"]]["decisions"] = stats[r["node"]].get("decisions", 0) + 1
    return stats


def displayed_counts(s: dict[str, Any]) -> tuple[int, int, int]:
    """(runs, ok, failed) of a node as shown: a primitive's from its executions (a restart
    within one tick leaves no status line), any other node's from its status transitions."""
    if "ends" in s:
        e = s["ends"]
        return sum(e.values()), e.get("success", 0), e.get("failure", 0)
    return s["runs"], s["success"], s["failure"]


def _children(nodes: dict[int, dict[str, Any]]) -> dict[int | None, list[int]]:
    kids: dict[int | None, list[int]] = defaultdict(list)
    for nid in sorted(nodes):
        kids[nodes[nid]["parent"]].append(nid)
    return kids


def _result_line(trace: Trace) -> str:
    if trace.result is None:
        last = max((r.get("tick", 0) for r in trace.records), default=0)
        return (f"INCOMPLETE: no result line (the run was cut off); last recorded tick {last}"
                + (f"; {len(trace.bad_lines)} unreadable line(s) dropped" if trace.bad_lines
                   else ""))
    r = trace.result
    reason = f" - {r['reason']}" if r.get("reason") else ""
    return (f"{r['status'].upper()}{reason}  ({r['ticks']} ticks, {r['t']:.2f} s sim, "
            f"{r['wall_s']:.2f} s wall, {r['decisions']} decisions, {r['primitives']} primitives)")


def show(trace: Trace, max_timeline: int = 200) -> str:
    h = trace.header
    code = h.get("code", {})
    out = [f"trace: task {h.get('task')}  tree {h.get('tree_name')} ({h.get('tree')})",
           f"  policy {h.get('policy')}  seed {h.get('seed')}  world {h.get('world')}  code "
           f"{code.get('package')} {code.get('git_sha', '')[:10]}"
           f"{' (dirty)' if code.get('git_dirty') else ''}",
           f"result: {_result_line(trace)}", "", "tree (final status; runs, ok, failed):"]
    nodes, stats = trace.nodes, node_stats(trace)
    kids = _children(nodes)

    def walk(nid: int, depth: int) -> None:
        n, s = nodes[nid], stats[nid]
        extra = f"  decisions {s['decisions']}" if "decisions" in s else ""
        kind = n["type"] + (f" {n['detail']}" if n.get("detail") else "")
        runs, ok, failed = displayed_counts(s)
        out.append(f"  {'  ' * depth}[{_MARK.get(s['final'], '?')}] {n['name']}  <{kind}>  "
                   f"runs {runs}, ok {ok}, failed {failed}{extra}")
        for c in kids.get(nid, []):
            walk(c, depth + 1)

    for r in kids.get(None, []):
        walk(r, 0)
    out += ["", "primitives:"]
    starts: dict[int, dict[str, Any]] = {}
    lines = []
    for r in trace.records:
        if r.get("type") == "primitive_start":
            starts[r["node"]] = r
        elif r.get("type") == "primitive_end":
            st = starts.pop(r["node"], None)
            t0 = st["t"] if st else float("nan")
            params = ", ".join(f"{k}={_short(v)}" for k, v in (st or {}).get("params", {}).items())
            why = f"  {r['reason']}: {r['message']}" if r["outcome"] != "success" else ""
            lines.append(f"  {t0:8.3f}-{r['t']:8.3f} s  {r['skill']}({params})  {r['outcome']}"
                         f"{' at ' + r['stage'] if r['outcome'] == 'failure' else ''}{why}")
    for nid, st in starts.items():
        lines.append(f"  {st['t']:8.3f}-   ...   s  {st['skill']}  (no end recorded)")
    out += lines[:max_timeline] + ([f"  ... {len(lines) - max_timeline} more"]
                                   if len(lines) > max_timeline else [])
    decisions = trace.of_type("decision")
    if decisions:
        out += ["", "arbiter decisions:"]
        for d in decisions:
            trig = d["trigger"] + (f" ({d['last_failure']})" if d.get("last_failure") else "")
            feas = sum(1 for o in d.get("options", []) if o["feasible"])
            out.append(f"  #{d['index']:<3d} {d['t']:8.3f} s  {nodes.get(d['node'], {}).get('name')}: "
                       f"{trig} -> {d['choice']}  [{d['policy']}; {feas}/{len(d.get('options', []))}"
                       f" feasible]{'  ' + d['reason'] if d.get('reason') else ''}")
    fails = [r for r in trace.of_type("primitive_end") if r["outcome"] == "failure"]
    if fails:
        out += ["", "failures:"]
        for r in fails:
            out.append(f"  {r['t']:8.3f} s  {r['skill']} [{r['stage']}] {r['reason']}: "
                       f"{r['message']}")
    return "\n".join(out)


def summary(trace: Trace) -> dict[str, Any]:
    ends = trace.of_type("primitive_end")
    by_skill: dict[str, Counter] = defaultdict(Counter)
    for r in ends:
        by_skill[r["skill"]][r["outcome"]] += 1
    return {
        "task": trace.header.get("task"), "tree": trace.header.get("tree_name"),
        "policy": trace.header.get("policy"), "seed": trace.header.get("seed"),
        "complete": trace.complete, "truncated": trace.truncated,
        "status": trace.result["status"] if trace.result else None,
        "reason": trace.result.get("reason") if trace.result else "incomplete trace",
        "ticks": trace.result["ticks"] if trace.result else None,
        "sim_time": trace.result["t"] if trace.result else None,
        "decisions": len(trace.of_type("decision")),
        "recoveries": sum(1 for d in trace.of_type("decision")
                          if d["trigger"] == "after_failure"),
        "primitives": {k: dict(v) for k, v in sorted(by_skill.items())},
        "failure_reasons": dict(Counter(r["reason"] for r in ends if r["outcome"] == "failure")),
        "done": trace.result.get("done") if trace.result else None,
    }


def format_summary(s: dict[str, Any]) -> str:
    prims = ", ".join(f"{k} {v.get('success', 0)}/{sum(v.values())}"
                      for k, v in s["primitives"].items())
    reasons = ", ".join(f"{k} x{v}" for k, v in s["failure_reasons"].items()) or "none"
    status = s["status"].upper() if s["status"] else "INCOMPLETE"
    return (f"{s['task']} / {s['tree']} / {s['policy']} seed {s['seed']}: {status}"
            f"{' - ' + s['reason'] if s['reason'] else ''}\n"
            + (f"  {s['ticks']} ticks ({s['sim_time']} s sim); " if s["ticks"] is not None
               else "  no result record (the episode did not finish writing its trace); ")
            + f"{s['decisions']} decisions, {s['recoveries']} after a failure\n"
            f"  primitives ok/run: {prims or 'none'}\n  failure reasons: {reasons}\n"
            f"  done: {', '.join(s['done'] or []) or '-'}")


# --- Graphviz -----------------------------------------------------------------------------------
def _q(s: str) -> str:
    esc = str(s).replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return '"' + esc + '"'


def dot_from_nodes(nodes: Iterable[dict[str, Any]], stats: dict[int, dict[str, Any]] | None = None,
                   title: str = "tree") -> str:
    lines = [f"digraph {_q(title)} {{", "  graph [rankdir=TB, fontname=Helvetica];",
             "  node [fontname=Helvetica, fontsize=10, style=filled];"]
    for n in nodes:
        s = (stats or {}).get(n["id"], {})
        label = n["name"] + (f"\n<{n['type']}{' ' + n['detail'] if n.get('detail') else ''}>")
        if s:
            runs, ok, failed = displayed_counts(new_node_stats() | s)
            label += f"\nruns {runs} ok {ok} fail {failed}"
        color = _COLOR.get(s.get("final", "INVALID"), "white")
        lines.append(f"  n{n['id']} [label={_q(label)}, "
                     f"shape={_SHAPE.get(n['type'], 'box')}, fillcolor={color}];")
        if n.get("parent") is not None:
            lines.append(f"  n{n['parent']} -> n{n['id']};")
    lines.append("}")
    return "\n".join(lines) + "\n"


def write_graph(dot: str, path: str | Path) -> Path:
    """Write ``.dot`` as is; ``.svg``/``.png`` through Graphviz's ``dot`` program."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fmt = path.suffix.lstrip(".").lower()
    if fmt in ("dot", "gv"):
        path.write_text(dot)
        return path
    if fmt not in ("svg", "png", "pdf"):
        raise ArchError(f"{path}: unknown graph format {fmt!r}; expected .dot, .svg, .png or .pdf")
    exe = shutil.which("dot")
    if exe is None:
        raise ArchError("Graphviz 'dot' is not installed (apt-get install graphviz); write a "
                        ".dot file instead")
    subprocess.run([exe, f"-T{fmt}", "-o", str(path)], input=dot, text=True, check=True,
                   timeout=60)
    return path


def _short(v: Any) -> str:
    if isinstance(v, list) and len(v) == 7 and all(isinstance(x, (int, float)) for x in v):
        return "(" + ", ".join(f"{x:.3f}" for x in v[:3]) + ")"
    return str(v)


def tree_nodes(tree: Any) -> list[dict[str, Any]]:
    """Node dicts (as in a trace header) of a built :class:`EngineTree`."""
    return [{"id": n.id, "name": n.name, "type": n.type, "parent": n.parent, "detail": n.detail,
             "where": n.where} for n in tree.info.values()]


def tree_text(tree: Any) -> str:
    nodes = {n["id"]: n for n in tree_nodes(tree)}
    kids = _children(nodes)
    out: list[str] = []

    def walk(nid: int, depth: int) -> None:
        n = nodes[nid]
        kind = n["type"] + (f" {n['detail']}" if n.get("detail") else "")
        out.append(f"{'  ' * depth}{n['name']}  <{kind}>  {n['where'].rsplit('/', 1)[-1]}")
        for c in kids.get(nid, []):
            walk(c, depth + 1)

    for r in kids.get(None, []):
        walk(r, 0)
    return "\n".join(out)
