"""Suite results as JSON, Markdown and HTML with the paper's tables.

* Table 1 style: one row for the suite — trials, SR, SPL, % Grasped, % Inserted, errors.
* Table 2 style: one row per object — SR of the trials that spawned it alone (``per_part``
  suites), % Grasped and % Inserted over every attempt on that object.
* Failure reasons with counts, timing (wall, sim, sim/wall), and crashed trials.
* One row per trial (seed, success, SPL, times, decisions, failures); ``report.html`` links each
  to its trace viewer, written beside the trace (``traces/trial_NNNN.html``).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from arch_bt.engine.trace import TraceError, read_trace
from arch_bt.suite.metrics import (TrialRecord, failure_counts, grasp_rate, insert_rate, spl,
                                   success_rate, summarize)
from arch_bt.suite import report_html
from arch_bt.suite.runner import record_to_json, resolve_trace
from arch_bt.suite.spec import SuiteSpec
from arch_bt.engine.policies import is_privileged, policy_label


log = logging.getLogger(__name__)


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.1f}"


def object_rows(suite: SuiteSpec, records: Sequence[TrialRecord],
                parts: Sequence[str]) -> list[dict[str, Any]]:
    rows = []
    for part in parts:
        alone = [r for i, r in enumerate(records)
                 if suite.per_part and suite.trial_parts(i) == (part,)]
        g, gn = grasp_rate(records, part)
        ins, n_ins = insert_rate(records, part)
        rows.append({"object": part, "trials": len(alone),
                     "sr": success_rate(alone) if alone else None,
                     "grasped": g, "grasp_attempts": gn, "inserted": ins,
                     "insert_attempts": n_ins})
    return rows


def viewer_path(trace: Path) -> Path:
    """Where a trial's trace viewer is written: beside its trace."""
    return trace.with_suffix(".html")


def trial_rows(records: Sequence[TrialRecord], out: Path | None) -> list[dict[str, Any]]:
    """One row per trial; ``decisions`` from its trace's result line (None without a trace);
    ``trace`` and ``viewer`` relative to ``out``."""
    rows = []
    for r in sorted(records, key=lambda r: r.trial):
        path = resolve_trace(r, out)
        decisions = None
        if path is not None and path.is_file():
            try:
                t = read_trace(path)
                decisions = (t.result or {}).get("decisions", len(t.of_type("decision")))
            except TraceError as e:
                log.warning("trial %d: %s", r.trial, e)
        rel = Path(r.trace) if r.trace and not Path(r.trace).is_absolute() else None
        rows.append({"trial": r.trial, "seed": r.seed, "success": r.success, "spl": spl([r]),
                     "sim_s": r.sim_s, "wall_s": r.wall_s, "decisions": decisions,
                     "failure_reasons": list(r.failure_reasons),
                     "error": r.error.strip().splitlines()[-1] if r.error else None,
                     "trace": str(rel) if rel else None,
                     "viewer": str(viewer_path(rel)) if rel and decisions is not None else None})
    return rows


def write_trial_viewers(out: Path, report: dict[str, Any]) -> list[Path]:
    """Write each trial's viewer beside its trace, unless one newer than the trace is there
    (a resumed suite re-writes only what changed). A few milliseconds per trial."""
    from arch_bt.viewer import write_viewer

    written = []
    for row in report.get("trial_table", []):
        if not row.get("viewer"):
            continue
        trace, page = out / row["trace"], out / row["viewer"]
        if page.is_file() and page.stat().st_mtime >= trace.stat().st_mtime:
            continue
        try:
            written.append(write_viewer(trace, page))
        except TraceError as e:
            log.warning("trial %d: no viewer: %s", row["trial"], e)
    return written


def build_report(suite: SuiteSpec, records: Sequence[TrialRecord], parts: Sequence[str],
                 machine: dict[str, Any] | None = None, out: str | Path | None = None
                 ) -> dict[str, Any]:
    """``out``: the suite's output folder (records name their traces relative to it)."""
    s = summarize(records)
    pose_errors: list[dict[str, Any]] = []
    if suite.perception:
        from arch_bt.suite.pose_errors import suite_error_table, task_symmetries
        from arch_bt.tasks import load_task

        task = load_task(suite.task)
        receptacles = {p: task.part(p).goal.receptacle for p in task.movable_parts
                       if task.part(p).goal is not None}
        pose_errors = suite_error_table((resolve_trace(r, Path(out) if out else None)
                                         for r in records), receptacles, task_symmetries(task))
    return {
        "suite": {"name": suite.name, "file": suite.file, "task": str(suite.task),
                  "tree": str(suite.tree), "policy": asdict(suite.policy)
                  | {"label": policy_label(suite.policy.name),
                     "privileged": is_privileged(suite.policy.name)},
                  "trials": suite.total_trials, "seed": suite.seed, "per_part": suite.per_part,
                  "perception": suite.perception, "faults": [asdict(f) for f in suite.faults]},
        "summary": asdict(s) | {"real_time_factor": s.real_time_factor},
        "objects": object_rows(suite, records, parts),
        "failures": failure_counts(records),
        "pose_errors": pose_errors,
        "machine": machine or {},
        "trials": [record_to_json(r) for r in records],
        "trial_table": trial_rows(records, Path(out) if out else None),
    }


def _table(header: list[str], rows: list[list[str]]) -> list[list[str]]:
    return [header, *rows]


def _tables(report: dict[str, Any]) -> list[tuple[str, list[list[str]]]]:
    s = report["summary"]
    main = _table(["suite", "trials", "SR (%)", "SPL", "% Grasped", "% Inserted", "errors"],
                  [[report["suite"]["name"], str(s["trials"]), _pct(s["sr"]), f"{s['spl']:.3f}",
                    _pct(s["grasped"]), _pct(s["inserted"]), str(s["errors"])]])
    objs = _table(["object", "trials alone", "SR (%)", "% Grasped", "% Inserted"],
                  [[o["object"], str(o["trials"]), _pct(o["sr"]),
                    f"{_pct(o['grasped'])} ({o['grasp_attempts']})",
                    f"{_pct(o['inserted'])} ({o['insert_attempts']})"]
                   for o in report["objects"]])
    fails = _table(["failure", "count"], [[k, str(v)] for k, v in report["failures"].items()])
    timing = _table(["mean wall (s)", "mean sim (s)", "sim / wall"],
                    [[f"{s['mean_wall_s']:.1f}", f"{s['mean_sim_s']:.1f}",
                      f"{s['real_time_factor']:.1f}"]])
    out = [("Task (paper Table 1)", main), ("Per object (paper Table 2)", objs),
           ("Timing", timing)]
    if len(fails) > 1:
        out.append(("Failure reasons (primitive:reason)", fails))
    if report.get("pose_errors"):
        out.append(("Estimation error when acting (belief vs truth; mm, deg)", _table(
            ["moment", "role", "source", "n", "median", "p90", "max", "median xy",
             "median z (believed - true)", "rotation (mod symmetry): median", "p90"],
            [[r["at"], r["role"], r["source"], str(r["n"]), f"{r['median_mm']:.1f}",
              f"{r['p90_mm']:.1f}", f"{r['max_mm']:.1f}", f"{r['median_xy_mm']:.1f}",
              f"{r['median_z_mm']:+.1f}", f"{r['median_rot_deg']:.1f}", f"{r['p90_rot_deg']:.1f}"]
             for r in report["pose_errors"]])))
    return out


def to_markdown(report: dict[str, Any]) -> str:
    lines = [f"# Suite {report['suite']['name']}", "",
             f"policy `{report['suite']['policy'].get('label', report['suite']['policy']['name'])}`, "
             f"{report['suite']['trials']} trials, "
             f"seed {report['suite']['seed']}, perception "
             f"{'on' if report['suite']['perception'] else 'off (true poses)'}, "
             f"{len(report['suite']['faults'])} fault kinds", ""]
    for title, rows in _tables(report):
        lines += [f"## {title}", "", "| " + " | ".join(rows[0]) + " |",
                  "|" + "---|" * len(rows[0])]
        lines += ["| " + " | ".join(r) + " |" for r in rows[1:]]
        lines.append("")
    errors = [t for t in report["trials"] if t.get("error")]
    if errors:
        lines += ["## Crashed trials", ""]
        lines += [f"- trial {t['trial']} (seed {t['seed']}): "
                  f"`{t['error'].strip().splitlines()[-1]}`" for t in errors]
        lines.append("")
    return "\n".join(lines)


def to_html(report: dict[str, Any]) -> str:
    return report_html.to_html(report, _tables(report))


def write_report(out: str | Path, report: dict[str, Any]) -> dict[str, Path]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "results.json", "md": out / "report.md", "html": out / "report.html"}
    paths["json"].write_text(json.dumps(report, indent=1))
    paths["md"].write_text(to_markdown(report))
    write_trial_viewers(out, report)
    paths["html"].write_text(to_html(report))
    return paths
