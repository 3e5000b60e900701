"""Pose-estimation benchmark: translation error, symmetry-aware rotation error, ADD-S and time per
part, over random placements (standing and lying), with and without the sensor noise model, and
for FMB also with the real FMB meshes (/work/shared/fmb_cad) as the models.

    .venv/bin/python bench/pose_eval.py --scenes 50 --tasks fmb beam stool --out results/pose_eval.json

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
    return {"n": len(rows), "poor_rate": float(np.mean([r["poor"] for r in rows])),
            "t_mm": stats([r["t_mm"] for r in rows]), "r_deg": stats([r["r_deg"] for r in rows]),
            "add_s_mm": stats([r["add_s_mm"] for r in rows]),
            "seconds": stats([r["seconds"] for r in rows]),
            "not_flagged": {"n": sum(not r["poor"] for r in rows),
                            "t_mm": stats([r["t_mm"] for r in rows if not r["poor"]]),
                            "r_deg": stats([r["r_deg"] for r in rows if not r["poor"]])}}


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
                                 "violation": e.violation})
            write(args.out, meta, rows)
            log.warning("%s scene %d/%d done", tname, k + 1, args.scenes)
    write(args.out, meta, rows)
    return 0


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


if __name__ == "__main__":
    raise SystemExit(main())
