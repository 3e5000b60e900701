"""Pose-estimation benchmark: translation error, symmetry-aware rotation error, ADD-S and time per
part, over random placements (standing and lying), with and without the sensor noise model, and
for FMB also with the real FMB meshes (/work/shared/fmb_cad) as the models.

    nice -n 5 .venv/bin/python bench/pose_eval.py --scenes 50 --tasks fmb beam stool \
        --out results/pose_eval.json          # also writes results/pose_eval.md

Every part may spawn upright or on its side here (the task files let Beam/Stool parts spawn only
upright; lying parts are the harder case for perception, so the bench samples both). Each scene
is rendered once; the conditions degrade the same frame. Ground truth is used only to score.
The JSON is rewritten after every scene, so a partial run still leaves numbers.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from pathlib import Path

import numpy as np

from arch_bt.backends.scene import build_scene, spawn_items
from arch_bt.spawn import SpawnItem, sample_placements
from arch_bt.tasks import load_task
from perception.estimator import PoseEstimator
from perception.models import align_model, model_from_geometry
from perception.sensor import Sensor, SensorConfig
from perception.symmetry import add_s, pose_error

log = logging.getLogger("pose_eval")
REPO = Path(__file__).resolve().parent.parent
FMB_CAD = REPO.parent / "shared" / "fmb_cad"


def fmb_mesh_models(task, param_models):
    """The real FMB meshes as models, expressed in the parametric part frames (ICP-aligned once
    to the parametric shape; the scene's parts are the parametric ones)."""
    from arch_bt.cad.importer import load_mesh_file

    out, align = {}, {}
    for name in task.movable_parts:
        kind = task.part(name).cad.params.get("shape", name)
        geom = load_mesh_file(FMB_CAD / f"{kind}.obj", scale=0.001, name=f"mesh_{kind}")
        m = model_from_geometry(geom, detect_symmetry=False)
        pm = param_models[name]
        mesh_in_part, rms = align_model(m, pm)
        out[name] = m.transformed(mesh_in_part).with_symmetry(pm.z_symmetry_order, pm.flip_axis)
        align[name] = {"rms_mm": rms * 1e3, "mesh_in_part": [list(mesh_in_part.position),
                                                              list(mesh_in_part.orientation)]}
    return out, align


def summarize(rows):
    def stats(v):
        v = np.asarray(v, float)
        v = v[np.isfinite(v)]
        if len(v) == 0:
            return None
        return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)),
                "mean": float(np.mean(v)), "max": float(np.max(v))}

    if not rows:
        return {}
    good = [r for r in rows if not r["poor"]]

    def wrong(rs):  # outside the accuracy target's p95 bounds (4 mm / 5 deg)
        return sum(1 for r in rs if not (r["t_mm"] <= 4.0 and r["r_deg"] <= 5.0))

    reasons: dict = {}
    for r in rows:
        for x in r["reasons"]:
            reasons[x] = reasons.get(x, 0) + 1
    return {"n": len(rows), "poor_rate": float(np.mean([r["poor"] for r in rows])),
            "reasons": reasons, "wrong": wrong(rows), "wrong_not_flagged": wrong(good),
            "t_mm": stats([r["t_mm"] for r in rows]), "r_deg": stats([r["r_deg"] for r in rows]),
            "add_s_mm": stats([r["add_s_mm"] for r in rows]),
            "seconds": stats([r["seconds"] for r in rows]),
            "not_flagged": {"n": len(good),
                            "t_mm": stats([r["t_mm"] for r in good]),
                            "r_deg": stats([r["r_deg"] for r in good]),
                            "add_s_mm": stats([r["add_s_mm"] for r in good])}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=50)
    ap.add_argument("--tasks", nargs="+", default=["fmb", "beam", "stool"])
    ap.add_argument("--out", type=Path, default=REPO / "results" / "pose_eval.json")
    ap.add_argument("--seed0", type=int, default=1000)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    rows: list[dict] = []
    meta: dict = {"command": "bench/pose_eval.py " + " ".join(argv or __import__("sys").argv[1:]),
                  "scenes_per_task": args.scenes, "alignment": {}}
    for tname in args.tasks:
        task = load_task(REPO / "tasks" / f"{tname}.yaml")
        param = {n: model_from_geometry(task.geometry(n)) for n in task.movable_parts}
        estimators = {"noisy": PoseEstimator(param), "ideal": PoseEstimator(param)}
        if tname == "fmb" and FMB_CAD.is_dir():
            mesh, align = fmb_mesh_models(task, param)
            estimators["noisy_fmb_mesh"] = PoseEstimator(mesh)
            meta["alignment"] = align
        items = [SpawnItem(i.name, i.vertices, ("upright", "side")) for i in spawn_items(task)]
        for k in range(args.scenes):
            seed = args.seed0 + k
            rng = np.random.default_rng(seed)
            placements = {p.name: p for p in sample_placements(items, task.workcell.grasp_region, rng)}
            scene = build_scene(task, seed=seed, placements=placements)
            try:
                img = scene.backend.render()
                truth = {n: scene.backend.body_pose(n) for n in task.movable_parts}
            finally:
                scene.close()
            obs = {"noisy": Sensor(SensorConfig.structured_light(seed)).degrade(img),
                   "ideal": Sensor(SensorConfig.ideal()).degrade(img)}
            obs["noisy_fmb_mesh"] = obs["noisy"]
            for cond, est in estimators.items():
                for n in task.movable_parts:
                    e = est.estimate(obs[cond], n)
                    model = param[n]
                    if e.pose is None:
                        t, r, a = math.inf, math.inf, math.inf
                    else:
                        t, r = pose_error(e.pose, truth[n], model)
                        a = add_s(e.pose, truth[n], model)
                    rows.append({"task": tname, "scene_seed": seed, "condition": cond, "part": n,
                                 "kind": task.part(n).cad.kind + (":" + task.part(n).cad.params["shape"] if "shape" in task.part(n).cad.params else ""),
                                 "orientation": placements[n].orientation,
                                 "t_mm": t * 1e3, "r_deg": math.degrees(r), "add_s_mm": a * 1e3,
                                 "seconds": e.seconds, "poor": e.poor, "reasons": list(e.reasons),
                                 "fitness": e.fitness, "residual_mm": e.residual_m * 1e3,
                                 "violation": e.violation,
                                 "rival_score_gap": _finite(e.rival_score_gap),
                                 "rival_chamfer_gap_mm": _finite(e.rival_chamfer_gap_m * 1e3)})
            write(args.out, meta, rows)
            log.warning("%s scene %d/%d done", tname, k + 1, args.scenes)
    write(args.out, meta, rows)
    return 0


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def write(path: Path, meta: dict, rows: list[dict]) -> None:
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["task"], r["condition"]), []).append(r)
    summary = {}
    for (t, c), rs in sorted(groups.items()):
        parts: dict = {}
        for r in rs:
            parts.setdefault(r["kind"], []).append(r)
        summary[f"{t}/{c}"] = {"all": summarize(rs),
                               "by_orientation": {o: summarize([r for r in rs if r["orientation"] == o])
                                                  for o in ("upright", "side")},
                               "by_kind": {k: summarize(v) for k, v in sorted(parts.items())}}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"meta": meta, "summary": summary, "rows": rows}, indent=1))
    path.with_suffix(".md").write_text(markdown(meta, summary))


def markdown(meta: dict, summary: dict) -> str:
    """Per part kind: errors of all estimates and of the unflagged ones, flagged %, time."""
    def f(s, k, key="median", d=2):
        v = (s.get(k) or {}).get(key) if s else None
        return "-" if v is None else f"{v:.{d}f}"

    out = [f"# Pose estimation benchmark\n\n`{meta['command']}`; "
           f"{meta['scenes_per_task']} scenes per task, every part in every scene (standing or "
           "lying at random). Errors: translation mm, symmetry-aware rotation deg (median / p95); "
           "ADD-S mm (median); *wrong* = outside 4 mm / 5 deg; flagged = `poor` (any reason); "
           "time = seconds per part (median / p95).\n"]
    hdr = ("| task/condition | part | n | all mm | all deg | ADD-S | flagged % | wrong "
           "(unflagged) | unflagged mm | unflagged deg | s |")
    out += [hdr, "|" + "---|" * (hdr.count("|") - 1)]
    for key, sec in summary.items():
        for kind, s in [("**all**", sec["all"])] + list(sec["by_kind"].items()):
            nf = s["not_flagged"]
            out.append(
                f"| {key} | {kind} | {s['n']} | {f(s, 't_mm')} / {f(s, 't_mm', 'p95')} | "
                f"{f(s, 'r_deg')} / {f(s, 'r_deg', 'p95')} | {f(s, 'add_s_mm')} | "
                f"{100 * s['poor_rate']:.0f} | {s['wrong']} ({s['wrong_not_flagged']}) | "
                f"{f(nf, 't_mm')} / {f(nf, 't_mm', 'p95')} | {f(nf, 'r_deg')} / "
                f"{f(nf, 'r_deg', 'p95')} | {f(s, 'seconds')} / {f(s, 'seconds', 'p95')} |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
