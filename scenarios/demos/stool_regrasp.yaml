# Demonstrations for the learned Stool arbiter: recoveries that need a new grasp. In every
# episode the first two INSERT attempts of leg_2 and of foot_3 see their receptacle's estimate
# 12 mm off (beyond the 6 mm reach of INSERT's spiral search, so both attempts truly fail);
# the demonstrator retries once, then puts the part down and grasps it anew (the tree's
# retry_limit offers no third attempt from the same grasp), and the third attempt sees the
# true estimate. Seeds 6200+, disjoint from every evaluation suite (2000-2049).
# Measured at the default shift (4 x clearance): most forced attempts still went home, and the
# earlier recovery set (stool_recovery.yaml) only ever showed "retry once".
schema: arch-bt/suite/1
name: demos_stool_regrasp
description: "Stool demonstrations whose failures need a regrasp, oracle demonstrator, perception on"
task: ../../tasks/stool.yaml
tree: ../../tasks/trees/stool.yaml
policy: oracle
trials: 10
seed: 6200
horizon: 25000
perception: {enabled: true}
faults:
  - {kind: insert_fail, part: leg_2, attempts: 2, shift_mm: 12.0}
  - {kind: insert_fail, part: foot_3, attempts: 2, shift_mm: 12.0}
