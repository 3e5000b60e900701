# A quick end-to-end check (the README's main command): two Beam trials with the oracle, one
# with a forced insertion failure so a recovery shows up in the trace.
schema: arch-bt/suite/1
name: smoke
description: "2 Beam trials, oracle arbiter, true poses, one forced insertion failure"
task: ../tasks/beam.yaml
tree: ../tasks/trees/beam.yaml
policy: oracle
trials: 2
seed: 7
horizon: 25000
faults:
  - {kind: insert_fail, part: leg_1, attempts: 1}
