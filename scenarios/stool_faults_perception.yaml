# scenarios/stool_faults.yaml with perception on (issue 17): the same faults and seeds; every
# pose the primitives use is estimated from the workcell camera (noise model on). The oracle is
# PRIVILEGED (it reads the simulator to decide what to do); ground truth otherwise only scores.
schema: arch-bt/suite/1
name: stool_faults_perception
description: "9-part Stool, privileged oracle arbiter, poses from perception, 20 seeded trials, with injected faults"
task: ../tasks/stool.yaml
tree: ../tasks/trees/stool.yaml
policy: oracle
trials: 20
seed: 2000
horizon: 25000
faults:
  - {kind: grasp_slip, probability: 0.2}
  - {kind: push, after: "INSERT:leg_2", force_n: 12}
  - {kind: insert_fail, part: leg_3, attempts: 1}
  - {kind: insert_fail, part: foot_1, attempts: 1}
perception: {enabled: true}
