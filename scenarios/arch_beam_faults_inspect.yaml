# scenarios/arch_beam_faults.yaml with the Beam tree that inspects the assembly from home at the
# end (tasks/trees/beam_inspect.yaml, skills/inspect.py). Same seeds, faults and checkpoint.
schema: arch-bt/suite/1
name: arch_beam_faults_inspect
description: "5-part Beam, learned DiT arbiter, perception on, injected faults, final inspection, 50 seeded trials"
task: ../tasks/beam.yaml
tree: ../tasks/trees/beam_inspect.yaml
policy: {name: dit, options: {checkpoint: ../checkpoints/arbiter/beam.pt}}
trials: 50
seed: 1000
horizon: 25000
perception: {enabled: true}
faults:
  - {kind: grasp_slip, probability: 0.25}             # a grasp lets go right after succeeding
  - {kind: push, after: "INSERT:leg_1", force_n: 12}   # someone bumps a part
  - {kind: insert_fail, part: leg_2, attempts: 1}       # a bad goal estimate for one attempt
