"""``arch trace follow TRACE``: a running trial in the terminal, redrawn as its trace grows.

:class:`TraceTail` reads only the complete lines added since its last poll (a line still being
written waits for its newline), so following costs a few milliseconds a poll however long the
trace. :func:`render` draws the tree with each node's status and counts, the primitive running
now, the last decisions and the robot's last state.
"""

from __future__ import annotations

import json
import sys
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from arch_bt.engine.report import count_status, new_node_stats
from arch_bt.engine.trace import TraceError, check_header

_MARK = {"SUCCESS": "+", "FAILURE": "x", "RUNNING": "*", "INVALID": " "}


@dataclass
class TraceTail:
    """The state of a growing trace, updated by :meth:`poll`."""

    path: Path
    last_decisions: int = 5
    header: dict[str, Any] | None = None
    stats: dict[int, dict[str, Any]] = field(default_factory=dict)
    running: dict[int, dict[str, Any]] = field(default_factory=dict)  # node -> primitive_start
    decisions: deque = field(default_factory=deque)
    ends: dict[tuple[int, int], dict[str, Any]] = field(default_factory=dict)  # option_end
    executions: dict[int, Counter] = field(default_factory=dict)  # primitive -> outcomes
    last_failure: dict[str, Any] | None = None
    robot: dict[str, Any] | None = None  # the last state or snapshot line
    result: dict[str, Any] | None = None
    t: float = 0.0
    tick: int = 0
    lines: int = 0
    _offset: int = 0
    _partial: bytes = b""

    def __post_init__(self) -> None:
        self.decisions = deque(maxlen=self.last_decisions)

    def poll(self) -> int:
        """Read what was appended since the last poll; returns the number of new lines. A
        :class:`TraceError` if the file is not a trace this version reads."""
        try:
            with open(self.path, "rb") as f:
                f.seek(self._offset)
                chunk = f.read()
        except FileNotFoundError:
            return 0
        except IsADirectoryError:
            raise TraceError(f"{self.path}: is a directory; expected a trace file (JSONL; a "
                             "suite's are under its traces/)") from None
        except OSError as e:
            raise TraceError(f"{self.path}: cannot read the trace ({e.strerror or e})") from None
        self._offset += len(chunk)
        data = self._partial + chunk
        *complete, self._partial = data.split(b"\n")
        n = 0
        for raw in complete:
            if not raw.strip():
                continue
            try:
                rec = json.loads(raw)
            except json.JSONDecodeError:
                continue
            if self.header is None:
                self.header = check_header(self.path, rec)
            else:
                self._apply(rec)
            n += 1
        if self.header is None and complete:
            raise TraceError(f"{self.path}: no header line; not an ARCH-BT trace")
        self.lines += n
        return n

    def _apply(self, r: dict[str, Any]) -> None:
        kind = r.get("type")
        if "tick" in r:
            self.tick, self.t = int(r["tick"]), float(r.get("t", self.t))
        if kind == "status":
            count_status(self.stats.setdefault(int(r["node"]), new_node_stats()), r)
        elif kind == "primitive_start":
            self.running[int(r["node"])] = r
        elif kind == "primitive_end":
            self.running.pop(int(r["node"]), None)
            self.executions.setdefault(int(r["node"]), Counter())[str(r.get("outcome"))] += 1
            if r.get("outcome") == "failure":
                self.last_failure = r
        elif kind == "decision":
            self.decisions.append(r)
        elif kind == "option_end":
            self.ends[(int(r["node"]), int(r["index"]))] = r
        elif kind in ("state", "snapshot") and "error" not in r:
            self.robot = r
        elif kind == "result":
            self.result = r

    @property
    def finished(self) -> bool:
        return self.result is not None


def _robot_line(r: dict[str, Any] | None) -> str:
    if r is None:
        return "robot: no state yet"
    if r.get("type") == "state":
        z, g, f = r["xyz"][2], r["g"], r["f"]
    else:
        z, g, f = r["ee"][2], r["gripper"], r["wrench"][:3]
    mag = sum(float(x) ** 2 for x in f) ** 0.5
    held = r.get("held")
    return (f"robot at {r['t']:.2f} s: EE z {float(z):.4f} m, gripper {1000 * float(g):.1f} mm, "
            f"|F| {mag:.1f} N, Fz {float(f[2]):+.1f} N, holding {held or 'nothing'}")


def render(tail: TraceTail, width: int = 100) -> str:
    h = tail.header
    if h is None:
        return f"{tail.path}: waiting for the trace to start..."
    dt = float(h.get("control_dt") or 0.008)
    state = ("FINISHED: " + tail.result["status"].upper()
             + (f" - {tail.result['reason']}" if tail.result.get("reason") else "")
             if tail.result else "running")
    out = [f"{tail.path.name}: task {h.get('task')}  tree {h.get('tree_name')}  policy "
           f"{h.get('policy')}  seed {h.get('seed')}",
           f"t = {tail.t:.3f} s  (tick {tail.tick}, {tail.tick * dt:.1f} s sim)  {state}", "",
           "tree (status now; runs, ok, failed):"]
    nodes = {int(n["id"]): n for n in h.get("nodes", [])}
    kids: dict[int | None, list[int]] = {}
    for nid in sorted(nodes):
        kids.setdefault(nodes[nid].get("parent"), []).append(nid)

    def walk(nid: int, depth: int) -> None:
        n, s = nodes[nid], tail.stats.get(nid, new_node_stats())
        runs, ok, failed = s["runs"], s["success"], s["failure"]
        if nid in tail.executions:  # a primitive: exact, even when restarted within a tick
            ex = tail.executions[nid]
            runs, ok, failed = sum(ex.values()) + (nid in tail.running), ex["success"], ex["failure"]
        line = (f"  {'  ' * depth}[{_MARK.get(s['final'], '?')}] {n['name']}  <{n['type']}>  "
                f"runs {runs}, ok {ok}, failed {failed}")
        out.append(line[:width])
        for c in kids.get(nid, []):
            walk(c, depth + 1)

    for r in kids.get(None, []):
        walk(r, 0)
    out.append("")
    if tail.running:
        for nid, st in tail.running.items():
            part = (st.get("params") or {}).get("part")
            out.append(f"now: {st['skill']}{f'({part})' if part else ''} on "
                       f"{nodes.get(nid, {}).get('name', nid)}, since {st['t']:.2f} s "
                       f"({tail.t - float(st['t']):.1f} s)")
    else:
        out.append("now: no primitive running")
    out.append(_robot_line(tail.robot))
    if tail.last_failure:
        f = tail.last_failure
        out.append(f"last failure: {f['t']:.2f} s {f['skill']} [{f.get('stage')}] "
                   f"{f.get('reason')}: {f.get('message')}"[:width])
    out += ["", f"last {tail.decisions.maxlen} decisions:" if tail.decisions else "no decisions yet"]
    for d in tail.decisions:
        end = tail.ends.get((int(d["node"]), int(d.get("index", 0))))
        led = f" => {end['outcome']}{' (' + end['reason'] + ')' if end.get('reason') else ''}" \
            if end else " => running"
        feas = sum(1 for o in d.get("options", []) if o.get("feasible"))
        out.append(f"  #{d.get('index', 0):<3} {d['t']:8.2f} s  {d.get('trigger')}: "
                   f"{d.get('choice')} [{feas}/{len(d.get('options', []))} feasible]{led}"[:width])
    return "\n".join(out)


def follow(path: Path, *, once: bool = False, interval: float = 0.5, timeout: float | None = None,
           stream: IO[str] | None = None, clock: Callable[[], float] = time.monotonic,
           sleep: Callable[[float], None] = time.sleep) -> TraceTail:
    """Redraw ``path``'s state on ``stream`` until its result line arrives, ``timeout`` seconds
    pass, or at once with ``once``. On a terminal each frame replaces the last; elsewhere frames
    are printed one after the other, only when something changed."""
    stream = stream or sys.stdout
    tty = stream.isatty()
    tail = TraceTail(Path(path))
    if once and not tail.path.exists():
        raise TraceError(f"{path}: trace file not found")
    t0 = clock()
    first = True
    while True:
        new = tail.poll()
        if once and tail.header is None:
            raise TraceError(f"{path}: empty; no header line yet (is the trial starting? "
                             "follow it without --once)")
        if new or first:
            frame = render(tail)
            stream.write(("\x1b[H\x1b[2J" if tty else ("" if first else "\n" + "-" * 40 + "\n"))
                         + frame + "\n")
            stream.flush()
            first = False
        if once or tail.finished or (timeout is not None and clock() - t0 >= timeout):
            return tail
        sleep(interval)
