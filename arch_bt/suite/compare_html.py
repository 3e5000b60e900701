"""A paired comparison of suites as one self-contained page (inline CSS and SVG, no script):
SR with its Wilson 95 % interval and SPL of every run, overall and per spawned part, the exact
McNemar test of every pair, and links to each run's ``report.html``.

Input: the JSON that ``bench/compare_suites.py`` writes (``runs``, ``pairs``, ``by_part``)."""

from __future__ import annotations

import html
from typing import Any

from arch_bt.suite.report_html import _CSS

_RUN_COL = ["#1565c0", "#ef6c00", "#2e7d32", "#6a1b9a", "#c62828", "#00838f"]


def sr_spl_chart(groups: list[tuple[str, dict[str, dict[str, Any]]]], names: list[str],
                 chart_id: str) -> str:
    """Grouped bars (SVG): per group, each run's SR (with its Wilson whisker) and SPL."""
    esc = html.escape
    bar, gap, left, top, h = 14, 26, 56, 26, 180
    width = left + len(groups) * (2 * len(names) * bar + gap) + 20
    svg = [f"<svg id='{chart_id}' width='{width}' height='{top + h + 60}' "
           "xmlns='http://www.w3.org/2000/svg' font-size='11' font-family='sans-serif'>"]
    for k in range(0, 101, 25):
        y = top + h - h * k / 100
        svg.append(f"<line x1='{left}' x2='{width - 10}' y1='{y}' y2='{y}' stroke='#e0e0e0'/>"
                   f"<text x='{left - 6}' y='{y + 4}' text-anchor='end'>{k}</text>")
    svg.append(f"<text x='12' y='{top + h / 2}' transform='rotate(-90 12 {top + h / 2})' "
               "text-anchor='middle'>SR % (whisker: Wilson 95 %) · SPL x 100</text>")
    x = left + gap / 2
    for label, runs in groups:
        x0 = x
        for i, name in enumerate(names):
            r = runs.get(name)
            col = _RUN_COL[i % len(_RUN_COL)]
            if r is not None:
                sr, (lo, hi), spl = r["sr"], r["sr_wilson95"], r["spl"]
                y = top + h - h * sr
                svg.append(f"<rect class='sr-bar' x='{x}' y='{y}' width='{bar}' "
                           f"height='{h * sr}' fill='{col}'><title>{esc(name)}: SR "
                           f"{100 * sr:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}] "
                           f"({r['successes']}/{r['trials']})</title></rect>")
                cx, ylo, yhi = x + bar / 2, top + h - h * lo, top + h - h * hi
                svg.append(f"<line x1='{cx}' x2='{cx}' y1='{ylo}' y2='{yhi}' stroke='#222'/>"
                           f"<line x1='{cx - 4}' x2='{cx + 4}' y1='{ylo}' y2='{ylo}' "
                           f"stroke='#222'/><line x1='{cx - 4}' x2='{cx + 4}' y1='{yhi}' "
                           f"y2='{yhi}' stroke='#222'/>")
                svg.append(f"<rect class='spl-bar' x='{x + bar}' y='{top + h - h * spl}' "
                           f"width='{bar}' height='{h * spl}' fill='{col}' opacity='0.45'>"
                           f"<title>{esc(name)}: SPL {spl:.3f}</title></rect>")
            x += 2 * bar
        svg.append(f"<text x='{(x0 + x) / 2}' y='{top + h + 16}' text-anchor='middle'>"
                   f"{esc(label)}</text>")
        x += gap
    ly = top + h + 36
    lx = left
    for i, name in enumerate(names):
        col = _RUN_COL[i % len(_RUN_COL)]
        svg.append(f"<rect x='{lx}' y='{ly}' width='10' height='10' fill='{col}'/>"
                   f"<text x='{lx + 14}' y='{ly + 9}'>{esc(name)} (solid SR, light SPL)</text>")
        lx += 24 + 7 * len(name) + 130
    svg.append("</svg>")
    return "".join(svg)


def _p(p: float) -> str:
    return "< 0.0001" if p < 1e-4 else f"{p:.4g}"  # the JSON rounds p to four decimals


def _pairs_table(pairs: list[dict[str, Any]]) -> str:
    esc = html.escape
    rows = "".join(
        f"<tr><td>{esc(p['a'])} vs {esc(p['b'])}</td><td>{p['sr_difference_points']:+.1f}</td>"
        f"<td>{p['a_only']}</td><td>{p['b_only']}</td><td>{_p(p['mcnemar_p'])}</td></tr>"
        for p in pairs)
    return ("<table id='pairs'><tr><th>pair</th><th>SR difference (points)</th><th>only the "
            "first</th><th>only the second</th><th>exact McNemar p</th></tr>" + rows +
            "</table>")


def comparison_html(cmp: dict[str, Any], reports: dict[str, str] | None = None) -> str:
    """The page for one comparison; ``reports``: run name -> link to its report.html."""
    esc = html.escape
    names = list(cmp["runs"])
    overall = [("all", {n: v["paired"] for n, v in cmp["runs"].items()})]
    parts = [(part, v["runs"]) for part, v in (cmp.get("by_part") or {}).items()]
    links = "".join(
        f"<li>{esc(n)}: <a href='{esc(reports[n])}'>report</a></li>" for n in names
        if reports and n in reports)
    rng = cmp.get("seed_range") or []
    seeds = f"{cmp['paired_seeds']} paired seeds" + (f" ({rng[0]}-{rng[1]})" if rng else "")
    body = [f"<header><h1>Paired comparison: {esc(' vs '.join(names))}</h1><p>{esc(seeds)}; "
            f"command: <code>{esc(cmp.get('command', ''))}</code></p></header><main>",
            "<h2>SR and SPL on the paired seeds</h2><div class='chart'>",
            sr_spl_chart(overall + parts, names, "sr-spl-chart"), "</div>",
            "<h2>Pairs</h2>", _pairs_table(cmp.get("pairs", []))]
    if parts:
        body.append("<h2>Pairs per part</h2>")
        for part, v in cmp["by_part"].items():
            body.append(f"<p><b>{esc(part)}</b> ({v['paired_seeds']} seeds)</p>"
                        + _pairs_table(v["pairs"]))
    if links:
        body.append(f"<h2>Runs</h2><ul>{links}</ul>")
    body.append("</main>")
    return ("<!doctype html><html><head><meta charset='utf-8'><title>comparison</title>"
            f"<style>{_CSS}</style></head><body>" + "".join(body) + "</body></html>")


__all__ = ["comparison_html", "sr_spl_chart"]
