# Demonstrations for the learned Beam arbiter: episodes in which an injected fault causes a
# failure and the demonstrator recovers (a forced insertion failure on leg_2 in every episode,
# and grasps that slip). Seeds 5100+, disjoint from every evaluation suite.
schema: arch-bt/suite/1
name: demos_beam_recovery
description: "Beam demonstrations with failures and recoveries, oracle demonstrator, perception on"
task: ../../tasks/beam.yaml
tree: ../../tasks/trees/beam.yaml
policy: oracle
trials: 5
seed: 5100
horizon: 25000
perception: {enabled: true}
faults:
  - {kind: insert_fail, part: leg_2, attempts: 1}
  - {kind: grasp_slip, probability: 0.25}
