"""Plot the DiT arbiter against the number of demonstrations: task success in the loop
(``bench/arbiter_sr.py`` output: SR with its Wilson 95 % interval, one line per suite) and the
held-out decision accuracy offline (``bench/arbiter_offline.py`` output), each in its own panel.

    python bench/plot_arbiter.py --sr results/arbiter/v5/sr_stool.json \\
        results/arbiter/v2/sr_beam.json --out results/arbiter/v5/sr_vs_demos.png
    python bench/plot_arbiter.py results/arbiter/offline_beam.json --out results/arbiter/demos.png
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def sr_curve(d: dict) -> list[tuple[int, float, float, float, int]]:
    """(demos, SR, Wilson low, Wilson high, trials) of an arbiter_sr result's demos=N rows."""
    rows = [r for r in d["rows"] if r["variant"].startswith("demos=") and r.get("trials")]
    return sorted((int(r["demos"]), float(r["sr"]), float(r["sr_wilson95"][0]),
                   float(r["sr_wilson95"][1]), int(r["trials"])) for r in rows)


DEMO_TICKS = (1, 2, 5, 10, 20)


def _demo_axis(ax) -> None:
    ax.set_xscale("log")
    ax.set_xticks(DEMO_TICKS, [str(t) for t in DEMO_TICKS])
    ax.minorticks_off()
    ax.set_xlabel("demonstrations (half with a recovery)")


def _sr_panel(ax, paths: list[Path]) -> None:
    for path in paths:
        d = json.loads(path.read_text())
        pts = sr_curve(d)
        if not pts:
            continue
        xs, ys = [p[0] for p in pts], [p[1] for p in pts]
        err = [[y - p[2] for y, p in zip(ys, pts)], [p[3] - y for y, p in zip(ys, pts)]]
        n = sorted({p[4] for p in pts})
        ax.errorbar(xs, ys, yerr=err, fmt="o-", capsize=3,
                    label=f"{Path(d['suite']).stem}, {'/'.join(map(str, n))} trials per point")
    _demo_axis(ax)
    ax.set_ylabel("task success rate (perception on)")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("DiT arbiter in the loop: SR vs demonstrations\n(Wilson 95 % intervals)",
                 fontsize=9)


def _offline_panel(ax, paths: list[Path]) -> None:
    for path in paths:
        d = json.loads(path.read_text())
        rows = [r for r in d["rows"] if r["variant"].startswith("demos=")]
        xs = [r["demos"] for r in rows]
        ax.plot(xs, [r["test"]["accuracy"] for r in rows], "o-",
                label=f"{d['task']}: all held-out decisions")
        rec = [(r["demos"], r["test_after_failure"]["accuracy"]) for r in rows
               if r["test_after_failure"].get("n")]
        if rec:
            ax.plot(*zip(*rec), "s--", label=f"{d['task']}: decisions after a failure")
    _demo_axis(ax)
    ax.set_ylabel("held-out decision accuracy (mask on)")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("DiT arbiter: imitation accuracy vs demonstrations\n(offline, not task success)",
                 fontsize=9)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("offline", type=Path, nargs="*", help="bench/arbiter_offline.py results")
    ap.add_argument("--sr", type=Path, nargs="*", default=[], help="bench/arbiter_sr.py results")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    if not args.offline and not args.sr:
        ap.error("nothing to plot: give offline results, --sr results, or both")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(p, f) for p, f in ((args.sr, _sr_panel), (args.offline, _offline_panel)) if p]
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4), squeeze=False)
    for ax, (paths, draw) in zip(axes[0], panels):
        draw(ax, paths)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    return 0


if __name__ == "__main__":
    sys.exit(main())
