"""Convex decomposition of a real receptacle mesh (CoACD): time cold and cached, pieces, the
volume check, and how far the pieces reach into each hole where a peg goes (the loader's hole
probe, counted instead of refused).

    FMB_CAD=../shared/fmb_cad python bench/mesh_decompose.py --task tasks/fmb_real.yaml \\
        --receptacle board --out results/parts/decompose_fmb_board.json

The task's receptacle is decomposed with ``collision: decompose`` whatever the task file says
(tasks/fmb_real.yaml collides it as its mesh). The cache is a fresh folder, so the first build
is cold; the second reads the cache.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from arch_bt.cad.convex import hull_equations, hull_volume, points_inside  # noqa: E402
from arch_bt.suite.runner import machine_info  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", type=Path, required=True)
    ap.add_argument("--receptacle", required=True)
    ap.add_argument("--margin-mm", type=float, default=0.25,
                    help="depth into both the peg and the pieces that counts as an intrusion")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    os.environ["ARCH_BT_CACHE"] = tempfile.mkdtemp(prefix="arch_bt_cache_")
    from arch_bt.cad.registry import installed_library
    from arch_bt.tasks import load_task

    task = load_task(args.task)
    spec = task.part(args.receptacle)
    params = {**dict(spec.cad.params), "collision": "decompose"}
    lib = installed_library()
    times = []
    for _ in range(2):
        lib._factory.clear()  # the in-memory cache: the second build reads the disk cache
        t0 = time.perf_counter()
        rec = lib.build_part(spec.cad.kind, params, Path(task.file).parent)
        times.append(time.perf_counter() - t0)
    eqs = hull_equations(rec.collision)
    m = args.margin_mm / 1000
    holes = {}
    for peg in task.movable_parts:
        if task.part(peg).goal.receptacle != args.receptacle:
            continue
        g = task.geometry(peg)
        rel = task.fixed_pose(args.receptacle).inverse() @ task.goal_pose(peg)
        n = hit = 0
        worst = 0.0
        for piece in g.collision:
            loc = rel.transform_points(piece)
            lo, hi = loc.min(0), loc.max(0)
            top = rec.bounds()[1][2]
            zs = np.linspace(max(lo[2], 0.0) + 0.001, min(hi[2], top) - 0.001, 4)
            gx, gy = np.linspace(lo[0], hi[0], 15), np.linspace(lo[1], hi[1], 15)
            pts = np.array(np.meshgrid(gx, gy, zs)).reshape(3, -1).T
            pts = pts[points_inside([loc], pts, margin=m)]
            inside = points_inside(rec.collision, pts, margin=m, equations=eqs)
            n, hit = n + len(pts), hit + int(inside.sum())
            for depth in (0.5e-3, 1.0e-3, 1.5e-3):  # how deep the deepest intrusion reaches
                if points_inside(rec.collision, pts, margin=depth, equations=eqs).any():
                    worst = max(worst, depth)
        holes[peg] = {"probe_points": n, "inside_pieces": hit,
                      "share": round(hit / max(n, 1), 4),
                      "reaches_at_least_mm": round(worst * 1000, 2)}
        print(f"{peg}: {hit}/{n} probe points inside the pieces", flush=True)
    out = {"command": "python bench/mesh_decompose.py " + " ".join(
               sys.argv[1:] if argv is None else argv),
           "task": str(args.task), "receptacle": args.receptacle, "pieces": len(rec.collision),
           "cold_s": round(times[0], 2), "cached_s": round(times[1], 3),
           "volume_ratio": round(sum(hull_volume(p) for p in rec.collision) / rec.volume(), 4),
           "margin_mm": args.margin_mm, "holes": holes, "machine": machine_info(),
           "load_note": "measured while benchmark suites used both cores"}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(f"{len(rec.collision)} pieces, cold {times[0]:.1f} s, cached {times[1]:.3f} s; "
          f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
