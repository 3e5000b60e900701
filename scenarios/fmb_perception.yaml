# FMB with poses from perception and the PRIVILEGED oracle (it reads the simulator to decide
# what to do; the primitives act on the estimates): the upper bound for scenarios/arch_fmb.yaml,
# same seeds.
schema: arch-bt/suite/1
name: fmb_perception
description: "FMB, one peg per trial, privileged oracle arbiter, perception on"
task: ../tasks/fmb.yaml
tree: ../tasks/trees/fmb.yaml
policy: oracle
trials: 20
seed: 3000
horizon: 25000
parts: [hexagon, star, squarecircle, 3prong, circle, oval, arch, doublesquare, rectangle]
per_part: true
perception: {enabled: true}
