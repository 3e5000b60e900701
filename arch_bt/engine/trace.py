"""Episode traces: one JSONL file per episode, streamed and flushed line by line (a killed run
keeps everything up to its last complete line), schema ``arch-bt/trace/1``.

Lines (``type``):

* ``header``: schema, task, tree file, policy, seed, code version (package + git sha), control
  period, and the tree itself (id, name, type, parent, detail, where) so a trace reads without
  its tree file;
* ``status``: a node's status transition, with tick, sim time and its feedback message;
* ``decision`` / ``option_end``: arbiter decisions (observation summary, options with
  feasibility, scores, choice, params) and how each chosen option ended;
* ``primitive_start`` / ``primitive_end``: skill, resolved params, outcome, reason, stage;
* ``snapshot``: periodic world state (part poses, EE pose, wrench, gripper, held, done);
* ``state``: a compact robot state every few ticks (EE position, gripper width, force, the held
  part's position), for plots finer than the 1 Hz snapshots;
* ``result``: the episode's end (status, reason, ticks, sim time, wall time).

Every field of every line, and the versioning rules, are in ``docs/trace_format.md``. In short:
adding a line type or a field keeps the schema name (readers ignore what they do not know);
renaming, removing or changing the meaning of one bumps it, and readers refuse a schema they do
not know (:func:`check_header`).

:func:`read_trace` accepts a truncated file: a partial last line is dropped and reported.
"""

from __future__ import annotations

import json
import math
import subprocess
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from arch_bt.errors import InputError
from arch_bt.geometry import Pose

TRACE_SCHEMA = "arch-bt/trace/1"


class TraceError(InputError):
    """A trace file cannot be read at all (missing, no header, wrong schema)."""


def to_jsonable(v: Any) -> Any:
    if isinstance(v, Pose):
        return [round(float(x), 6) for x in (*v.position, *v.orientation)]
    if isinstance(v, np.ndarray):
        return to_jsonable(v.tolist())
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return round(f, 6) if math.isfinite(f) else str(f)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, Mapping):
        return {str(k): to_jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, set, frozenset)):
        seq = sorted(v) if isinstance(v, (set, frozenset)) else v
        return [to_jsonable(x) for x in seq]
    if v is None or isinstance(v, (bool, int, str)):
        return v
    return repr(v)


def code_version(repo: Path | None = None) -> dict[str, Any]:
    """Package version and, when run from a git checkout, the commit and whether it is dirty."""
    from arch_bt import __version__ as version

    out: dict[str, Any] = {"package": version}
    repo = repo or Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5)
        if sha.returncode == 0:
            out["git_sha"] = sha.stdout.strip()
            dirty = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "-uno"],
                                   capture_output=True, text=True, timeout=5)
            out["git_dirty"] = bool(dirty.stdout.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    return out


class TraceWriter:
    """Writes one episode's trace; every line is flushed as it is written."""

    def __init__(self, stream: IO[str]):
        self._f = stream
        self.lines = 0

    @classmethod
    def open(cls, path: str | Path) -> "TraceWriter":
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        return cls(open(path, "w", encoding="utf-8"))  # noqa: SIM115 - closed by close()

    def write(self, record: Mapping[str, Any]) -> None:
        self._f.write(json.dumps(to_jsonable(record), separators=(",", ":")) + "\n")
        self._f.flush()
        self.lines += 1

    def close(self) -> None:
        self._f.close()


# --- reading ------------------------------------------------------------------------------------
@dataclass
class Trace:
    header: dict[str, Any]
    records: list[dict[str, Any]]
    result: dict[str, Any] | None
    truncated: bool = False  # the last line was cut off (or unparsable lines were skipped)
    bad_lines: list[int] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return self.result is not None

    @property
    def nodes(self) -> dict[int, dict[str, Any]]:
        return {int(n["id"]): n for n in self.header.get("nodes", [])}

    def of_type(self, kind: str) -> list[dict[str, Any]]:
        return [r for r in self.records if r.get("type") == kind]


def check_header(path: str | Path, first: Any) -> dict[str, Any]:
    """The header of the trace at ``path`` from its first parsed line, or a :class:`TraceError`
    saying what is wrong: no header, or a schema this version of ARCH-BT cannot read."""
    if not isinstance(first, dict) or first.get("type") != "header":
        raise TraceError(f"{path}: no header line; not an ARCH-BT trace")
    schema = first.get("schema")
    if schema != TRACE_SCHEMA:
        raise TraceError(f"{path}: unknown trace schema {schema!r}; this version of ARCH-BT reads "
                         f"{TRACE_SCHEMA!r} (see docs/trace_format.md)")
    return first


def read_trace(path: str | Path) -> Trace:
    path = Path(path)
    if path.is_dir():
        raise TraceError(f"{path}: is a directory; expected a trace file (JSONL; a suite's are "
                         "under its traces/)")
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise TraceError(f"{path}: trace file not found") from None
    except OSError as e:
        raise TraceError(f"{path}: cannot read the trace ({e.strerror or e})") from None
    lines = text.split("\n")
    records, bad = [], []
    truncated = bool(lines) and lines[-1] != ""  # no newline at the end: cut mid-line
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            bad.append(i)
    if bad:
        truncated = True
    header = check_header(path, records[0] if records else None)
    result = next((r for r in reversed(records) if r.get("type") == "result"), None)
    return Trace(header, records[1:], result, truncated, bad)
