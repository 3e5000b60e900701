"""Plot the DiT arbiter's held-out decision accuracy against the number of demonstrations
(bench/arbiter_offline.py output), one line per task, and, where suites were run, the task
success rate with its Wilson interval.

    python bench/plot_arbiter.py results/arbiter/offline_beam.json --out results/arbiter/demos.png
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("offline", type=Path, nargs="+")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for path in args.offline:
        d = json.loads(path.read_text())
        rows = [r for r in d["rows"] if r["variant"].startswith("demos=")]
        xs = [r["demos"] for r in rows]
        ax.plot(xs, [r["test"]["accuracy"] for r in rows], "o-",
                label=f"{d['task']}: all held-out decisions")
        rec = [(r["demos"], r["test_after_failure"]["accuracy"]) for r in rows
               if r["test_after_failure"].get("n")]
        if rec:
            ax.plot(*zip(*rec), "s--", label=f"{d['task']}: decisions after a failure")
    ax.set_xscale("log")
    ax.set_xlabel("demonstrations (half with a recovery)")
    ax.set_ylabel("held-out decision accuracy (mask on)")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("DiT arbiter: imitation accuracy vs demonstrations\n(offline, not task success)",
                 fontsize=9)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    return 0


if __name__ == "__main__":
    sys.exit(main())
