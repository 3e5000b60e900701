# FMB per object (the paper's Table 2): each trial spawns one peg alone, upright or on its side,
# and the oracle assembles it (re-orienting through the fixture when it lies on its side).
schema: arch-bt/suite/1
name: fmb
description: "FMB single-object insertion, 20 trials per peg, oracle arbiter, true poses"
task: ../tasks/fmb.yaml
tree: ../tasks/trees/fmb.yaml
policy: oracle
trials: 20
seed: 3000
horizon: 25000
parts: [hexagon, star, squarecircle, 3prong, circle, oval, arch, doublesquare, rectangle]
per_part: true
