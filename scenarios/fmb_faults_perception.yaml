# scenarios/fmb_faults.yaml with perception on (issue 17): the same faults and seeds; every
# pose the primitives use is estimated from the workcell camera (noise model on). The oracle is
# PRIVILEGED (it reads the simulator to decide what to do); ground truth otherwise only scores.
schema: arch-bt/suite/1
name: fmb_faults_perception
description: "FMB single-object insertion, 20 trials per peg, privileged oracle arbiter, poses from perception, with injected faults"
task: ../tasks/fmb.yaml
tree: ../tasks/trees/fmb.yaml
policy: oracle
trials: 20
seed: 3000
horizon: 25000
parts: [hexagon, star, squarecircle, 3prong, circle, oval, arch, doublesquare, rectangle]
per_part: true
faults:
  - {kind: grasp_slip, probability: 0.2}
  - {kind: knock_out_of_fixture, probability: 0.5, force_n: 15}
  - {kind: insert_fail, attempts: 1}
perception: {enabled: true}
