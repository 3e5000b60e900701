"""A suite's ``report.html``: one self-contained page (inline CSS and SVG, no script, no
network) with the success rate and its Wilson 95 % interval, a chart of failures by primitive
and reason, one row per trial linking to the trial's trace viewer, and the paper's tables."""

from __future__ import annotations

import html
from collections import defaultdict
from typing import Any

from arch_bt.suite.stats import wilson

_CSS = """
body{font:14px/1.4 system-ui,-apple-system,'Segoe UI',Helvetica,Arial,sans-serif;margin:0;
color:#222;background:#f3f4f6}
header{background:#263238;color:#eceff1;padding:14px 24px}h1{font-size:20px;margin:0 0 4px}
header p{margin:0;color:#b0bec5}main{padding:12px 24px 32px;max-width:1300px}
h2{font-size:14px;text-transform:uppercase;letter-spacing:.04em;color:#455a64;margin:22px 0 8px}
.cards{display:flex;gap:12px;flex-wrap:wrap}.card{background:#fff;border:1px solid #d0d0d0;
border-radius:6px;padding:10px 16px;min-width:150px}.card b{display:block;font-size:22px}
.card span{color:#666;font-size:12px}
table{border-collapse:collapse;background:#fff;margin-bottom:8px}
td,th{border:1px solid #ddd;padding:4px 10px;text-align:right}th{background:#eceff1}
td:first-child,th:first-child,th:last-child{text-align:left}tr.ok td{background:#f1f8e9}
tr.bad td{background:#fff5f5}tr.err td{background:#fbe9e7}
.why{text-align:left;font-size:12px;color:#555;max-width:420px}a{color:#1565c0}
.chart{background:#fff;border:1px solid #d0d0d0;border-radius:6px;padding:8px}
.hint{color:#666;font-size:12px}
"""
_REASON_COL = ["#e57373", "#ffb74d", "#ba68c8", "#4fc3f7", "#81c784", "#f06292", "#a1887f",
               "#90a4ae", "#dce775", "#4db6ac"]


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.1f}"


def _cards(report: dict[str, Any]) -> str:
    s, esc = report["summary"], html.escape
    n = s["trials"]
    k = sum(1 for t in report["trials"] if t["success"])
    lo, hi = wilson(k, n)
    cards = [(f"{_pct(s['sr'])} %", f"SR, {k} of {n}; Wilson 95 % {_pct(lo)}–{_pct(hi)} %"),
             (f"{s['spl']:.3f}", "SPL"),
             (f"{_pct(s['grasped'])} %", f"grasped ({s['grasp_attempts']} attempts)"),
             (f"{_pct(s['inserted'])} %", f"inserted ({s['insert_attempts']} attempts)"),
             (str(s["errors"]), "crashed trials"),
             (f"{s['real_time_factor']:.1f}×", f"sim / wall (mean {s['mean_sim_s']:.1f} s sim, "
                                               f"{s['mean_wall_s']:.1f} s wall)")]
    return ("<div class='cards' id='cards'>"
            + "".join(f"<div class='card'><b>{esc(a)}</b><span>{esc(b)}</span></div>"
                      for a, b in cards) + "</div>")


def failure_chart(failures: dict[str, int]) -> str:
    """Horizontal stacked bars: one per primitive, one segment per reason (SVG)."""
    esc = html.escape
    if not failures:
        return "<p class='hint' id='failure-chart'>no failures</p>"
    by_prim: dict[str, dict[str, int]] = defaultdict(dict)
    for key, n in failures.items():
        prim, _, reason = key.partition(":")
        by_prim[prim][reason or "?"] = n
    reasons = sorted({r for d in by_prim.values() for r in d},
                     key=lambda r: -sum(d.get(r, 0) for d in by_prim.values()))
    colour = {r: _REASON_COL[i % len(_REASON_COL)] for i, r in enumerate(reasons)}
    prims = sorted(by_prim, key=lambda p: -sum(by_prim[p].values()))
    top = max(sum(d.values()) for d in by_prim.values())
    left, width, row = 110, 520, 26
    h = row * len(prims) + 8
    out = [f"<svg id='failure-chart' width='{left + width + 60}' height='{h}' "
           f"xmlns='http://www.w3.org/2000/svg' font-size='12'>"]
    for i, p in enumerate(prims):
        y, x = 4 + i * row, left
        out.append(f"<text x='{left - 8}' y='{y + 16}' text-anchor='end'>{esc(p)}</text>")
        for r in reasons:
            n = by_prim[p].get(r, 0)
            if not n:
                continue
            w = width * n / top
            out.append(f"<rect class='seg' x='{x:.1f}' y='{y}' width='{w:.1f}' height='{row - 6}' "
                       f"fill='{colour[r]}'><title>{esc(p)}: {esc(r)} × {n}</title></rect>")
            if w > 18:
                out.append(f"<text x='{x + w / 2:.1f}' y='{y + 15}' text-anchor='middle'>{n}"
                           "</text>")
            x += w
        out.append(f"<text x='{x + 6:.1f}' y='{y + 16}' fill='#555'>"
                   f"{sum(by_prim[p].values())}</text>")
    out.append("</svg>")
    legend = " ".join(f"<span style='display:inline-block;width:10px;height:10px;"
                      f"background:{colour[r]}'></span> {esc(r)}" for r in reasons)
    return "<div class='chart'>" + "".join(out) + f"<div class='hint'>{legend}</div></div>"


def _trial_table(rows: list[dict[str, Any]]) -> str:
    esc = html.escape
    head = ["trial", "seed", "success", "SPL", "sim (s)", "wall (s)", "decisions", "failures",
            "trace", "failure reasons"]
    out = ["<table id='trials'><tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>"]
    for r in rows:
        cls = "err" if r["error"] else ("ok" if r["success"] else "bad")
        link = (f"<a href='{esc(r['viewer'])}'>view</a>" if r.get("viewer")
                else "<span class='hint'>no trace</span>")
        if r.get("trace"):
            link += f" · <a href='{esc(r['trace'])}'>jsonl</a>"
        why = "crashed: " + r["error"] if r["error"] else ", ".join(r["failure_reasons"])
        dec = "–" if r["decisions"] is None else str(r["decisions"])
        out.append(f"<tr class='{cls}' data-trial='{r['trial']}'><td>{r['trial']}</td>"
                   f"<td>{r['seed']}</td><td>{'yes' if r['success'] else 'no'}</td>"
                   f"<td>{r['spl']:.3f}</td><td>{r['sim_s']:.1f}</td><td>{r['wall_s']:.1f}</td>"
                   f"<td>{dec}</td><td>{len(r['failure_reasons'])}</td><td>{link}</td>"
                   f"<td class='why'>{esc(why)}</td></tr>")
    out.append("</table>")
    return "".join(out)


def to_html(report: dict[str, Any], tables: list[tuple[str, list[list[str]]]]) -> str:
    """``tables``: the paper's tables as (title, rows with a header row), as in the Markdown."""
    esc = html.escape
    suite = report["suite"]
    label = suite["policy"].get("label", suite["policy"]["name"])
    parts = ["<!doctype html><html lang='en'><head><meta charset='utf-8'>",
             f"<title>Suite {esc(suite['name'])}</title><style>{_CSS}</style></head><body>",
             f"<header><h1>Suite {esc(suite['name'])}</h1><p>policy <b>{esc(str(label))}</b>, "
             f"{suite['trials']} trials, seed {suite['seed']}, perception "
             f"{'on' if suite['perception'] else 'off (true poses)'}, "
             f"{len(suite['faults'])} fault kinds; task {esc(str(suite['task']))}</p></header>",
             "<main>", _cards(report),
             "<h2>Failures by primitive and reason</h2>", failure_chart(report["failures"])]
    if report.get("trial_table"):
        parts += ["<h2>Trials <span class='hint'>(view: the trial's trace viewer)</span></h2>",
                  _trial_table(report["trial_table"])]
    for title, rows in tables:
        parts.append(f"<h2>{esc(title)}</h2><table><tr>"
                     + "".join(f"<th>{esc(c)}</th>" for c in rows[0]) + "</tr>")
        for r in rows[1:]:
            parts.append("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>")
        parts.append("</table>")
    parts.append("</main></body></html>")
    return "\n".join(parts)
