# Stool assembly with the oracle arbiter and true poses.
schema: arch-bt/suite/1
name: stool_faults
description: "9-part Stool, oracle arbiter, true poses, 20 seeded trials, with injected faults"
task: ../tasks/stool.yaml
tree: ../tasks/trees/stool.yaml
policy: oracle
trials: 20
seed: 2000
horizon: 25000
faults:
  - {kind: grasp_slip, probability: 0.2}
  - {kind: push, after: "INSERT:leg_2", force_n: 12}
  - {kind: insert_fail, part: leg_3, attempts: 1}
  - {kind: insert_fail, part: foot_1, attempts: 1}
