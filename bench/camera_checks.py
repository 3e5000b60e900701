"""How well the camera's check of booked parts tells a part that left its joint from one that did
not, counted against the simulator's truth in a suite run's traces (perception on).

Each snapshot of a trace carries the last camera check of every part booked home
(``checks``: seen, lateral / along / tilt from its goal, ``contradicts``) and the parts' true
poses. Each distinct check (a new one comes with every re-estimate) is scored once: the part is
truly home or not by the task's tolerances (the suite's scoring), and the check contradicted the
booking or not. The four counts say whether withdrawing bookings on a contradiction would
recover more trials than it loses; ``withdrawals`` counts, for the rule "withdraw after N
contradicting checks in a row" (``perception: {unbook_after: N}`` in a suite; off by default),
how often it would fire on a part truly out (right) and on one truly home (wrong), and in how
many trials each.

    python bench/camera_checks.py runs/arch_beam_faults50 --out results/perception/camera_checks_beam_faults.json
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arch_bt.engine import read_trace  # noqa: E402
from arch_bt.tasks.joints import insertion_error  # noqa: E402
from arch_bt.suite.episode import RecordedPoses  # noqa: E402
from arch_bt.tasks import load_task  # noqa: E402
from arch_bt.world import GroundTruthWorld  # noqa: E402


IN_A_ROW = (1, 2, 3)  # the unbook_after rules scored


def score_run(run: Path) -> dict:
    suite = json.loads((run / "suite.json").read_text())
    task = load_task(Path(suite["settings"]["task"]))
    counts: collections.Counter = collections.Counter()
    withdrawals = {n: collections.Counter() for n in IN_A_ROW}
    examples: list[dict] = []
    for tf in sorted((run / "trials").glob("*.json")):
        rec = json.loads(tf.read_text())
        if not rec.get("trace"):
            continue
        last: dict[str, tuple] = {}
        run_length: dict[str, int] = {}  # part -> contradicting checks in a row
        fired: dict[int, set[str]] = {n: set() for n in IN_A_ROW}  # this trial, per rule
        for snap in read_trace(run / rec["trace"]).of_type("snapshot"):
            checks, truth = snap.get("checks"), snap.get("parts")
            if not checks or not truth:
                continue
            world = GroundTruthWorld(RecordedPoses(truth, task))
            for part, c in checks.items():
                key = tuple(sorted(c.items()))
                if last.get(part) == key:
                    continue  # the same check, snapshot after snapshot
                last[part] = key
                if not c.get("seen"):
                    counts["not_seen"] += 1
                    continue
                home = insertion_error(task, world, part).within(task.part(part).tolerances)
                said = bool(c.get("contradicts"))
                cls = {(True, False): "hit", (True, True): "false_alarm",
                       (False, False): "miss", (False, True): "confirmed"}[(said, home)]
                counts[cls] += 1
                run_length[part] = run_length.get(part, 0) + 1 if said else 0
                for n in IN_A_ROW:
                    if run_length[part] == n:  # the rule would withdraw the booking here
                        withdrawals[n]["wrong" if home else "right"] += 1
                        fired[n].add("wrong" if home else "right")
                if cls in ("false_alarm", "miss") and len(examples) < 40:
                    examples.append({"seed": rec["seed"], "t": snap.get("t"), "part": part,
                                     "class": cls, **c})
        for n in IN_A_ROW:
            for k in fired[n]:
                withdrawals[n][f"trials_{k}"] += 1
    said = counts["hit"] + counts["false_alarm"]
    out_truly = counts["hit"] + counts["miss"]
    return {"run": str(run), "task": task.name, "counts": dict(counts),
            "precision": round(counts["hit"] / said, 3) if said else None,
            "recall": round(counts["hit"] / out_truly, 3) if out_truly else None,
            "withdrawals": {f"after_{n}_in_a_row": dict(withdrawals[n]) for n in IN_A_ROW},
            "examples": examples}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", type=Path, nargs="+", help="suite output folders (with traces)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    res = {"command": "python bench/camera_checks.py " + " ".join(map(str, args.runs))
           + f" --out {args.out}", "runs": [score_run(r) for r in args.runs]}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1) + "\n")
    for r in res["runs"]:
        print(f"{r['run']}: {r['counts']} precision {r['precision']} recall {r['recall']}; "
              f"withdrawals {r['withdrawals']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
