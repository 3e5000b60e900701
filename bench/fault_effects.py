"""What the injected faults of a suite run did: how often each kind fired, and, for
``insert_fail`` (a receptacle estimate shifted by four times the clearance for one INSERT
attempt), the outcome of the very attempt it shifted. The INSERT search may find the hole
anyway; this counts how often the "forced failure" was one. And the trials' success by how many
grasp slips they met.

    python bench/fault_effects.py runs/arch_beam_faults50 --out results/arbiter/v2/fault_effects_beam.json
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arch_bt.engine import read_trace  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="a suite output folder (with its traces)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    fired: collections.Counter = collections.Counter()
    outcomes: collections.Counter = collections.Counter()
    trials = 0
    by_slips: dict[int, list[int]] = collections.defaultdict(lambda: [0, 0])  # [trials, ok]
    for tf in sorted((args.run / "trials").glob("*.json")):
        rec = json.loads(tf.read_text())
        if not rec.get("trace"):
            continue
        trials += 1
        events = (rec.get("extra") or {}).get("faults") or []
        for e in events:
            fired[e["kind"]] += 1
        row = by_slips[sum(e["kind"] == "grasp_slip" for e in events)]
        row[0] += 1
        row[1] += bool(rec.get("success"))
        trace = read_trace(args.run / rec["trace"])
        inserts: dict[str, list[dict]] = collections.defaultdict(list)
        started: dict[int, str] = {}  # node -> the part its running primitive acts on
        for r in trace.records:
            if r.get("type") == "primitive_start" and r.get("skill") == "INSERT":
                started[r["node"]] = (r.get("params") or {}).get("part")
            elif r.get("type") == "primitive_end" and r.get("skill") == "INSERT":
                inserts[started.pop(r["node"], None)].append(r)
        for e in events:
            if e["kind"] != "insert_fail":
                continue
            runs = inserts.get(e.get("part"), [])
            k = int(e.get("attempt", 1)) - 1
            outcome = "no such attempt" if k >= len(runs) else (
                "failure: " + str(runs[k].get("reason")) if runs[k].get("outcome") == "failure"
                else "success (the search found the hole)")
            outcomes[outcome] += 1
    out = {"command": "python bench/fault_effects.py " + " ".join(
               sys.argv[1:] if argv is None else argv),
           "run": str(args.run), "trials": trials, "fired": dict(fired),
           "insert_fail_attempt_outcomes": dict(outcomes),
           "success_by_grasp_slips": {str(k): {"trials": n, "successes": ok}
                                      for k, (n, ok) in sorted(by_slips.items())}}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
