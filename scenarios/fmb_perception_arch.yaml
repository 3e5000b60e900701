# The Arch's 20 trials of scenarios/fmb_perception.yaml alone (the same seeds, 3120-3139, as
# its trials 120-139 there and in scenarios/fmb.yaml): for re-measuring one peg.
schema: arch-bt/suite/1
name: fmb_perception_arch
description: "FMB Arch alone, privileged oracle arbiter, perception on, its 20 seeds of fmb_perception"
task: ../tasks/fmb.yaml
tree: ../tasks/trees/fmb.yaml
policy: oracle
trials: 20
seed: 3120
horizon: 25000
parts: [arch]
per_part: true
perception: {enabled: true}
