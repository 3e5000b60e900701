# Demonstrations for the learned FMB arbiter: the Hexagon only (the paper trains on it and
# tests on all nine pegs), spawned upright or on its side (then REORIENT through the fixture),
# successful episodes. Privileged oracle demonstrator, perception on. Seeds 7000+, disjoint from
# every evaluation suite (scenarios/fmb*.yaml and arch_fmb*.yaml use 3000+).
schema: arch-bt/suite/1
name: demos_fmb_hexagon
description: "FMB Hexagon demonstrations, oracle demonstrator, perception on, no faults"
task: ../../tasks/fmb.yaml
tree: ../../tasks/trees/fmb.yaml
policy: oracle
trials: 10
seed: 7000
horizon: 25000
parts: [hexagon]
perception: {enabled: true}
