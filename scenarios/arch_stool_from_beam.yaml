# Beyond the paper (its stated limitation): the arbiter trained on Beam demonstrations only
# (checkpoints/arbiter/beam.pt) runs the 9-part Stool unchanged: per-part tokens carry no part
# names or counts. Perception on; same seeds as scenarios/arch_stool.yaml.
schema: arch-bt/suite/1
name: arch_stool_from_beam
description: "9-part Stool, DiT arbiter trained on the Beam only, perception on"
task: ../tasks/stool.yaml
tree: ../tasks/trees/stool.yaml
policy: {name: dit, options: {checkpoint: ../checkpoints/arbiter/beam.pt, allow_other_task: true}}
trials: 20
seed: 2000
horizon: 25000
perception: {enabled: true}
