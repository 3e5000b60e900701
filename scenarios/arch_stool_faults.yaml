# ARCH on the Stool with injected faults (the faults of scenarios/stool_faults.yaml), learned DiT
# arbiter, perception on. Same seeds as scenarios/arch_stool.yaml.
schema: arch-bt/suite/1
name: arch_stool_faults
description: "9-part Stool, learned DiT arbiter, perception on, injected faults, 50 seeded trials"
task: ../tasks/stool.yaml
tree: ../tasks/trees/stool.yaml
policy: {name: dit, options: {checkpoint: ../checkpoints/arbiter/stool.pt}}
trials: 50
seed: 2000
horizon: 25000
perception: {enabled: true}
faults:
  - {kind: grasp_slip, probability: 0.2}
  - {kind: push, after: "INSERT:leg_2", force_n: 12}
  - {kind: insert_fail, part: leg_3, attempts: 1}
  - {kind: insert_fail, part: foot_1, attempts: 1}
