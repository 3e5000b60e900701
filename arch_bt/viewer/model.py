"""A trace turned into the compact model the HTML viewer draws (``arch-bt/viewer/1``).

The page does no bookkeeping of its own: every count, pairing and series is computed here, once,
with the definitions the terminal views use (:func:`arch_bt.engine.report.count_status` for a
node's runs). The model is columnar where it is long (status transitions, plotted series) so a
25,000-tick trace stays small and parses fast.
"""

from __future__ import annotations

import base64
import logging
import math
from collections import Counter, defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from arch_bt.engine.report import count_status, new_node_stats
from arch_bt.engine.trace import Trace
from arch_bt.reasons import Reason

log = logging.getLogger(__name__)

VIEWER_SCHEMA = "arch-bt/viewer/1"
STATUSES = ("INVALID", "RUNNING", "SUCCESS", "FAILURE")  # the page's status codes 0..3
_CODE = {s: i for i, s in enumerate(STATUSES)}
#: a camera image beside the trace, by these names, is shown at the top of the page
IMAGE_SUFFIXES = (".png", "_camera.png", ".camera.png")
MAX_IMAGE_BYTES = 2_000_000


@dataclass(frozen=True)
class Node:
    id: int
    name: str
    type: str
    detail: str
    parent: int | None
    where: str
    runs: int  # final counts: as ``arch trace show``; a primitive's from its executions
    success: int
    failure: int
    running_s: float  # sim time spent RUNNING
    decisions: int


@dataclass(frozen=True)
class Bar:
    """One primitive execution on the timeline."""

    node: int
    skill: str
    t0: float
    t1: float  # the trace's end when no end was recorded
    outcome: str  # success | failure | halted | open (no end recorded)
    reason: str
    message: str
    stage: str
    params: dict[str, Any]
    details: dict[str, Any]


@dataclass(frozen=True)
class DecisionView:
    index: int
    node: int
    t: float
    policy: str
    trigger: str
    last_failure: str
    observation: dict[str, Any]
    options: list[dict[str, Any]]  # key, skill, feasible, violations, why?, score
    choice: str | None
    params: dict[str, Any]
    reason: str
    policy_info: dict[str, Any]
    end_t: float | None  # when the chosen option ended (option_end); None if it never did
    outcome: str  # success | failure | gave_up | open
    end_reason: str
    bars: list[int]  # the primitives it led to (indices into ``bars``)


@dataclass(frozen=True)
class Failure:
    t: float
    kind: str  # primitive | episode | fault | policy
    label: str
    reason: str
    message: str
    node: int | None


@dataclass
class ViewerModel:
    schema: str
    info: dict[str, Any]  # header fields worth showing
    complete: bool
    truncated: bool
    bad_lines: int
    t_end: float
    dt: float
    result: dict[str, Any] | None
    nodes: list[Node]
    #: status transitions, time-ordered: [t, node, status code, runs, failures, running_s,
    #: message index]; runs/failures/running_s are the node's totals after the transition
    transitions: list[list[Any]]
    messages: list[str]
    bars: list[Bar]
    decisions: list[DecisionView]
    #: robot series: t, ee_z (m), grip (m), fmag, fz (N); source "state" (12.5 Hz) or
    #: "snapshot" (1 Hz and at primitive boundaries, older traces)
    series: dict[str, list[float]]
    series_source: str
    #: each part's distance to its goal (mm): part -> {"t": [...], "d": [...]}
    distances: dict[str, dict[str, list[float]]]
    failures: list[Failure]
    faults: list[dict[str, Any]]
    image: str | None = None  # data: URI of the camera image at the start
    notes: list[str] = field(default_factory=list)
    #: the suite's ground-truth score of the trial (a ``verdict`` line), when it has one
    verdict: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def _num(v: Any) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return f


def _finite(f: float) -> float | None:
    return round(f, 6) if math.isfinite(f) else None


def _children(nodes: dict[int, dict[str, Any]]) -> dict[int, list[int]]:
    kids: dict[int, list[int]] = defaultdict(list)
    for nid in sorted(nodes):
        p = nodes[nid].get("parent")
        if p is not None:
            kids[int(p)].append(nid)
    return kids


def _descendants(root: int, kids: dict[int, list[int]]) -> set[int]:
    out, todo = set(), [root]
    while todo:
        n = todo.pop()
        for c in kids.get(n, []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def _t_end(trace: Trace) -> float:
    if trace.result is not None and "t" in trace.result:
        return float(trace.result["t"])
    return max((_num(r.get("t", 0)) for r in trace.records if "t" in r), default=0.0)


def _transitions(trace: Trace, t_end: float) -> tuple[list[list[Any]], list[str],
                                                      dict[int, dict[str, Any]]]:
    stats: dict[int, dict[str, Any]] = defaultdict(new_node_stats)
    since: dict[int, float] = {}
    rows: list[list[Any]] = []
    messages: list[str] = [""]
    index = {"": 0}
    for r in trace.of_type("status"):
        nid, t = int(r["node"]), float(r["t"])
        s = stats[nid]
        s.setdefault("running_s", 0.0)
        if r["from"] == "RUNNING" and nid in since:
            s["running_s"] += t - since.pop(nid)
        count_status(s, r)
        if r["to"] == "RUNNING":
            since[nid] = t
        msg = str(r.get("msg") or "")
        if msg not in index:
            index[msg] = len(messages)
            messages.append(msg)
        rows.append([round(t, 4), nid, _CODE.get(r["to"], 0), s["runs"], s["failure"],
                     round(s["running_s"], 4), index[msg]])
    for nid, t0 in since.items():  # still running when the trace ends
        stats[nid]["running_s"] = stats[nid].get("running_s", 0.0) + max(0.0, t_end - t0)
    return rows, messages, stats


def _bars(trace: Trace, t_end: float) -> list[Bar]:
    bars: list[Bar] = []
    open_: dict[int, dict[str, Any]] = {}
    for r in trace.records:
        kind = r.get("type")
        if kind == "primitive_start":
            open_[int(r["node"])] = r
        elif kind == "primitive_end":
            st = open_.pop(int(r["node"]), None)
            bars.append(Bar(int(r["node"]), str(r.get("skill", "?")),
                            float(st["t"]) if st else float(r["t"]), float(r["t"]),
                            str(r.get("outcome", "?")), str(r.get("reason") or ""),
                            str(r.get("message") or ""), str(r.get("stage") or ""),
                            dict((st or {}).get("params") or {}), dict(r.get("details") or {})))
    for nid, st in open_.items():
        bars.append(Bar(nid, str(st.get("skill", "?")), float(st["t"]), t_end, "open", "",
                        "no end recorded (the trace stops while it runs)", "",
                        dict(st.get("params") or {}), {}))
    bars.sort(key=lambda b: (b.t0, b.t1))
    return bars


def _executions(bars: list[Bar]) -> dict[int, Counter]:
    """Each primitive node's executions by outcome. Exact where status lines are not: a
    primitive that fails and is restarted within one tick changes no status between ticks."""
    out: dict[int, Counter] = defaultdict(Counter)
    for b in bars:
        out[b.node][b.outcome] += 1
    return out


def _decisions(trace: Trace, bars: list[Bar], kids: dict[int, list[int]]) -> list[DecisionView]:
    ends = {(int(r["node"]), int(r["index"])): r for r in trace.of_type("option_end")}
    below: dict[int, set[int]] = {}
    out = []
    for d in trace.of_type("decision"):
        nid, idx, t = int(d["node"]), int(d.get("index", 0)), float(d["t"])
        end = ends.get((nid, idx))
        scores = d.get("scores") or {}
        options = [dict(o, score=scores.get(o.get("key"))) for o in d.get("options", [])]
        if d.get("choice") is None:
            outcome, end_t = "gave_up", t
        elif end is None:
            outcome, end_t = "open", None
        else:
            outcome, end_t = str(end.get("outcome", "?")), float(end["t"])
        sub = below.setdefault(nid, _descendants(nid, kids))
        stop = end_t if end_t is not None else math.inf
        led = [i for i, b in enumerate(bars) if b.node in sub and t <= b.t0 <= stop
               and not (b.t0 == stop and end_t is not None and b.t1 > stop)]
        out.append(DecisionView(idx, nid, t, str(d.get("policy", "?")), str(d.get("trigger", "")),
                                str(d.get("last_failure") or ""), dict(d.get("observation") or {}),
                                options, d.get("choice"), dict(d.get("params") or {}),
                                str(d.get("reason") or ""), dict(d.get("policy_info") or {}),
                                end_t, outcome, str((end or {}).get("reason") or ""), led))
    return out


def _series(trace: Trace) -> tuple[dict[str, list[float]], str]:
    states = trace.of_type("state")
    cols: dict[str, list[Any]] = {"t": [], "ee_z": [], "grip": [], "fmag": [], "fz": []}

    def add(t: Any, z: Any, g: Any, f: Any) -> None:
        fx, fy, fz = (_num(v) for v in (list(f or [])[:3] + [math.nan] * 3)[:3])
        cols["t"].append(round(_num(t), 4))
        cols["ee_z"].append(_finite(_num(z)))
        cols["grip"].append(_finite(_num(g)))
        cols["fmag"].append(_finite(math.sqrt(fx * fx + fy * fy + fz * fz)))
        cols["fz"].append(_finite(fz))

    if states:
        for r in states:
            if "error" not in r:
                add(r["t"], (r.get("xyz") or [None] * 3)[2], r.get("g"), r.get("f"))
        return cols, "state"
    for r in trace.of_type("snapshot"):
        if "error" not in r and r.get("ee"):
            add(r["t"], r["ee"][2], r.get("gripper"), r.get("wrench"))
    return cols, "snapshot"


def _distances(trace: Trace) -> dict[str, dict[str, list[float]]]:
    goals = trace.header.get("goals") or {}
    out: dict[str, dict[str, list[float]]] = {n: {"t": [], "d": []} for n in goals}

    def add(name: str, t: Any, pos: Any) -> None:
        g = goals.get(name)
        if g is None or not pos:
            return
        d = math.dist([_num(x) for x in pos[:3]], [_num(x) for x in g[:3]]) * 1000.0
        if math.isfinite(d):
            out[name]["t"].append(round(_num(t), 4))
            out[name]["d"].append(round(d, 2))

    for r in trace.records:
        kind = r.get("type")
        if kind == "snapshot" and "error" not in r:
            for name, pose in (r.get("parts") or {}).items():
                add(name, r["t"], pose)
        elif kind == "state" and r.get("held") and r.get("hp"):
            add(str(r["held"]), r["t"], r["hp"])
    return out


def _failures(trace: Trace, decisions: list[DecisionView], bars: list[Bar],
              t_end: float) -> tuple[list[Failure], list[dict[str, Any]]]:
    out = [Failure(b.t1, "primitive", f"{b.skill}({b.params.get('part', '')})".replace("()", ""),
                   b.reason, f"[{b.stage}] {b.message}" if b.stage else b.message, b.node)
           for b in bars if b.outcome == "failure"]
    out += [Failure(d.t, "policy", f"decision #{d.index}", Reason.POLICY_GAVE_UP, d.reason, d.node)
            for d in decisions if d.outcome == "gave_up"]
    faults: list[dict[str, Any]] = []
    for r in trace.of_type("faults"):
        for ev in r.get("events") or []:
            faults.append(dict(ev))
            out.append(Failure(_num(ev.get("t", 0)), "fault", f"injected {ev.get('kind', '?')}",
                               str(ev.get("kind", "")),
                               ", ".join(f"{k}={v}" for k, v in ev.items()
                                         if k not in ("kind", "t")), None))
    res = trace.result
    if res is not None and res.get("status") != "success":
        out.append(Failure(float(res.get("t", t_end)), "episode", "episode failed",
                           str(res.get("reason") or "").split(":")[0], str(res.get("reason")),
                           None))
    out.sort(key=lambda f: f.t)
    return out, faults


def find_image(trace_path: Path) -> Path | None:
    """A camera image written beside the trace (``trial_0000.png``, ``trial_0000_camera.png``)."""
    for suffix in IMAGE_SUFFIXES:
        p = trace_path.with_name(trace_path.stem + suffix)
        if p.is_file():
            return p
    return None


def image_uri(path: Path) -> str | None:
    data = path.read_bytes()
    if not data.startswith(b"\x89PNG\r\n\x1a\n"):
        log.warning("%s: not a PNG; the viewer shows no camera image", path)
        return None
    if len(data) > MAX_IMAGE_BYTES:
        log.warning("%s: %d bytes, over %d; the viewer shows no camera image", path, len(data),
                    MAX_IMAGE_BYTES)
        return None
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


_INFO_KEYS = ("task", "tree", "tree_name", "policy", "seed", "suite", "trial", "world", "code",
              "started", "horizon", "placements")


def build_model(trace: Trace, source: str | Path | None = None,
                image: Path | None = None) -> ViewerModel:
    """The viewer's model of ``trace`` (read from ``source``); ``image``: a camera PNG to show
    (default: one found beside the trace)."""
    h = trace.header
    nodes_h = trace.nodes
    kids = _children(nodes_h)
    t_end = _t_end(trace)
    transitions, messages, stats = _transitions(trace, t_end)
    decisions_per_node: dict[int, int] = defaultdict(int)
    for d in trace.of_type("decision"):
        decisions_per_node[int(d["node"])] += 1
    bars = _bars(trace, t_end)
    for nid, ends in _executions(bars).items():  # a primitive's exact counts
        s = stats.setdefault(nid, new_node_stats())
        s["runs"], s["success"], s["failure"] = sum(ends.values()), ends["success"], ends["failure"]
        s["running_s"] = sum(b.t1 - b.t0 for b in bars if b.node == nid)
    nodes = []
    for nid in sorted(nodes_h):
        n, s = nodes_h[nid], stats.get(nid, new_node_stats())
        nodes.append(Node(nid, str(n.get("name", nid)), str(n.get("type", "?")),
                          str(n.get("detail") or ""),
                          None if n.get("parent") is None else int(n["parent"]),
                          str(n.get("where") or ""), s["runs"], s["success"], s["failure"],
                          round(s.get("running_s", 0.0), 4), decisions_per_node.get(nid, 0)))
    decisions = _decisions(trace, bars, kids)
    series, source_kind = _series(trace)
    failures, faults = _failures(trace, decisions, bars, t_end)
    notes = []
    if source_kind == "snapshot":
        notes.append("this trace has no 'state' lines (written before they were added): the "
                     "plots use the 1 Hz snapshots and those at each primitive's start and end")
    if not h.get("goals"):
        notes.append("this trace's header has no goal poses (written before they were added): "
                     "no distance-to-goal plot")
    info = {k: h[k] for k in _INFO_KEYS if k in h}
    if source is not None:
        info["file"] = Path(source).name
    img = image if image is not None else (find_image(Path(source)) if source else None)
    return ViewerModel(
        schema=VIEWER_SCHEMA, info=info, complete=trace.complete, truncated=trace.truncated,
        bad_lines=len(trace.bad_lines), t_end=round(t_end, 4),
        dt=float(h.get("control_dt") or 0.008), result=trace.result, nodes=nodes,
        transitions=transitions, messages=messages, bars=bars, decisions=decisions,
        series=series, series_source=source_kind, distances=_distances(trace),
        failures=failures, faults=faults, image=image_uri(img) if img is not None else None,
        notes=notes, verdict=next((r for r in reversed(trace.records)
                                   if r.get("type") == "verdict"), None))
