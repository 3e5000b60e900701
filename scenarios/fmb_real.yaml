# FMB from the real CAD meshes (tasks/fmb_real.yaml, issue 20): the privileged oracle, true poses,
# 20 trials per peg, upright and side spawns. Needs the meshes: FMB_CAD=path/to/fmb_cad arch run ...
# Same seeds as scenarios/fmb.yaml (the parametric board: 97.8 % with side spawns too).
schema: arch-bt/suite/1
name: fmb_real
description: "FMB from the real CAD meshes, 20 trials per peg, oracle arbiter, true poses"
task: ../tasks/fmb_real.yaml
tree: ../tasks/trees/fmb.yaml
policy: oracle
trials: 20
seed: 3000
horizon: 25000
parts: [hexagon, star, squarecircle, 3prong, circle, oval, arch, doublesquare, rectangle]
per_part: true
