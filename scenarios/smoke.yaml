# A quick end-to-end check (the README's main command): two Beam trials with the learned DiT
# arbiter (shipped checkpoint), every pose from perception, one forced insertion failure so a
# recovery shows up in the trace.
schema: arch-bt/suite/1
name: smoke
description: "2 Beam trials, learned DiT arbiter, perception on, one forced insertion failure"
task: ../tasks/beam.yaml
tree: ../tasks/trees/beam.yaml
policy: {name: dit, options: {checkpoint: ../checkpoints/arbiter/beam.pt}}
trials: 2
seed: 7
horizon: 25000
perception: {enabled: true}
faults:
  - {kind: insert_fail, part: leg_1, attempts: 1}
