# Beam assembly with the oracle arbiter and true poses (the paper's Human Oracle upper bound).
schema: arch-bt/suite/1
name: beam_faults
description: "5-part Beam, oracle arbiter, true poses, 20 seeded trials, with injected faults"
task: ../tasks/beam.yaml
tree: ../tasks/trees/beam.yaml
policy: oracle
trials: 20
seed: 1000
horizon: 25000
faults:
  - {kind: grasp_slip, probability: 0.25}             # a grasp lets go right after succeeding
  - {kind: push, after: "INSERT:leg_1", force_n: 12}   # someone bumps a part
  - {kind: insert_fail, part: leg_2, attempts: 1}       # a bad goal estimate for one attempt
