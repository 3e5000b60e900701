"""Re-score a suite run's trials with the current scorer, from the true poses in their traces.

A trial the robot finished (its result a success) but the suite scored "not assembled" is scored
again from the last snapshot of its trace (the true poses after the last primitive; nothing moves
after it but the arm going home). Written for the scorer's fix of 2026-12-21: a foot seated on a
leg inserted end for end was scored 70 mm off and upside down (``arch_bt.tasks.joints.joint_goal``
ignored the leg's flip symmetry). Trials the robot did not finish keep their outcome.

    python bench/rescore.py runs/arch_beam_faults50_v5 --out results/arbiter/v4/rescored_beam_faults50.json

Writes the suite's records with ``success`` re-scored (``extra.rescored`` says what changed), in
the results-file layout that ``bench/compare_suites.py`` reads.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arch_bt.engine import read_trace  # noqa: E402
from arch_bt.suite.episode import RecordedPoses, truly_assembled  # noqa: E402
from arch_bt.tasks import load_task  # noqa: E402


def rescore(run: Path, task_file: Path | None = None) -> dict:
    results = json.loads((run / "results.json").read_text())
    task = load_task(task_file or Path(results["suite"]["task"]))
    changed = []
    for rec in results["trials"]:
        if rec["success"] or not rec.get("trace"):
            continue
        trace = read_trace(run / rec["trace"])
        if trace.result is None or trace.result.get("status") != "success":
            continue  # the robot did not finish: the scorer's verdict is not the question
        snaps = [s for s in trace.of_type("snapshot") if s.get("parts")]
        truly = truly_assembled(task, RecordedPoses(snaps[-1]["parts"], task))
        if truly == set(task.movable_parts):
            rec["success"] = True
            rec["extra"]["rescored"] = {"was": "not_assembled", "truly_assembled": sorted(truly)}
            rec["failure_reasons"] = [r for r in rec["failure_reasons"]
                                      if not r.startswith("not_assembled")]
            changed.append(rec["seed"])
    n = len(results["trials"])
    ok = sum(r["success"] for r in results["trials"])
    results["rescored"] = {"run": str(run), "seeds_now_successful": changed,
                           "sr": ok / n if n else None}
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="suite output folder (results.json and traces)")
    ap.add_argument("--task", type=Path, default=None,
                    help="task file (default: the one the run names, if it still exists)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    res = rescore(args.run, args.task)
    res["rescored"]["command"] = (f"python bench/rescore.py {args.run}"
                                  + (f" --task {args.task}" if args.task else "")
                                  + f" --out {args.out}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1) + "\n")
    r = res["rescored"]
    print(f"{args.run}: {len(r['seeds_now_successful'])} trials now successful "
          f"{r['seeds_now_successful']}; SR {100 * r['sr']:.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
