# Stool assembly with the oracle arbiter and true poses.
schema: arch-bt/suite/1
name: stool
description: "9-part Stool, oracle arbiter, true poses, 20 seeded trials"
task: ../tasks/stool.yaml
tree: ../tasks/trees/stool.yaml
policy: oracle
trials: 20
seed: 2000
horizon: 25000
