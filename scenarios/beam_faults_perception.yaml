# scenarios/beam_faults.yaml with perception on (issue 17): the same faults and seeds; every
# pose the primitives use is estimated from the workcell camera (noise model on). The oracle is
# PRIVILEGED (it reads the simulator to decide what to do); ground truth otherwise only scores.
schema: arch-bt/suite/1
name: beam_faults_perception
description: "5-part Beam, privileged oracle arbiter, poses from perception, 20 seeded trials, with injected faults"
task: ../tasks/beam.yaml
tree: ../tasks/trees/beam.yaml
policy: oracle
trials: 20
seed: 1000
horizon: 25000
faults:
  - {kind: grasp_slip, probability: 0.25}             # a grasp lets go right after succeeding
  - {kind: push, after: "INSERT:leg_1", force_n: 12}   # someone bumps a part
  - {kind: insert_fail, part: leg_2, attempts: 1}       # a bad goal estimate for one attempt
perception: {enabled: true}
