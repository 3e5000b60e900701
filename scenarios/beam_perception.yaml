# Beam with poses from perception (issue 7 "in the loop"): every pose the skills see is
# estimated from the workcell RGB-D camera (noise model on) at the start and again on request.
# The oracle is PRIVILEGED: it still reads the simulator's true poses and contacts to decide
# *what* to do (the paper's Human Oracle upper bound); the primitives act on the estimates.
# Ground truth otherwise only scores the episode. Same seeds as scenarios/beam.yaml.
schema: arch-bt/suite/1
name: beam_perception
description: "5-part Beam, oracle arbiter, poses from perception, 20 seeded trials"
task: ../tasks/beam.yaml
tree: ../tasks/trees/beam.yaml
policy: oracle
trials: 20
seed: 1000
horizon: 25000
perception: {enabled: true}
