# Beam assembly with the oracle arbiter and true poses (the paper's Human Oracle upper bound).
schema: arch-bt/suite/1
name: beam
description: "5-part Beam, oracle arbiter, true poses, 20 seeded trials"
task: ../tasks/beam.yaml
tree: ../tasks/trees/beam.yaml
policy: oracle
trials: 20
seed: 1000
horizon: 25000
