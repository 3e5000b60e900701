"""Why the failed trials of suite runs failed: each failed trial's last reason, grouped by
class (not_assembled, a give-up, the failure budget and its last primitive failure, the
horizon).

    python bench/failure_classes.py runs/arch_beam runs/beam_perception50 --out results/arbiter/failure_classes.json
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
from pathlib import Path


def classify(reason: str) -> str:
    if reason.startswith("not_assembled"):
        return "not_assembled (booked in, truly out)"
    if "policy_gave_up" in reason:
        return "policy gave up"
    if "too_many_failures" in reason:
        last = reason.split("last: ", 1)[-1].split(":", 1)[0]
        return f"failure budget (last: {last})"
    if reason.startswith("horizon"):
        return "horizon"
    return reason.split(":", 1)[0] or "other"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    out = {"command": "python " + " ".join(sys.argv), "runs": {}}
    for run in args.runs:
        d = json.loads((run / "results.json").read_text())
        failed = [t for t in d["trials"] if not t["success"]]
        c = collections.Counter(classify((t["failure_reasons"] or [""])[-1]) for t in failed)
        out["runs"][str(run)] = {"trials": len(d["trials"]), "failed": len(failed),
                                 "classes": dict(c.most_common())}
        print(run, len(failed), dict(c.most_common()))
    args.out.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
