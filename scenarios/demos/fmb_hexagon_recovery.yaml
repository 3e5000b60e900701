# Demonstrations for the learned FMB arbiter: the Hexagon with injected faults (a forced
# insertion failure in every episode; the peg knocked out of the re-orientation fixture half
# the time), so each episode has a failure and the demonstrator's recovery. Seeds 7100+.
schema: arch-bt/suite/1
name: demos_fmb_hexagon_recovery
description: "FMB Hexagon demonstrations with failures and recoveries, oracle demonstrator, perception on"
task: ../../tasks/fmb.yaml
tree: ../../tasks/trees/fmb.yaml
policy: oracle
trials: 10
seed: 7100
horizon: 25000
parts: [hexagon]
perception: {enabled: true}
faults:
  - {kind: insert_fail, attempts: 1}
  - {kind: knock_out_of_fixture, probability: 0.5, force_n: 15}
