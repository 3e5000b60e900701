# Demonstrations for the learned Stool arbiter: episodes in which an injected fault causes a
# failure and the demonstrator recovers (a forced insertion failure on leg_2 in every episode,
# and, rarely, a grasp that slips). Seeds 6100+, disjoint from every evaluation suite.
schema: arch-bt/suite/1
name: demos_stool_recovery
description: "Stool demonstrations with failures and recoveries, oracle demonstrator, perception on"
task: ../../tasks/stool.yaml
tree: ../../tasks/trees/stool.yaml
policy: oracle
trials: 5
seed: 6100
horizon: 25000
perception: {enabled: true}
faults:
  - {kind: insert_fail, part: leg_2, attempts: 1}
  - {kind: grasp_slip, probability: 0.1}
