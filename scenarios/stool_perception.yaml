# Stool with poses from perception: every pose the skills see is estimated from the workcell
# RGB-D camera (noise model on). The oracle is PRIVILEGED: it reads the simulator's true poses
# and contacts to decide what to do (the paper's Human Oracle upper bound); the primitives act
# on the estimates. Same seeds as scenarios/stool.yaml.
schema: arch-bt/suite/1
name: stool_perception
description: "9-part Stool, privileged oracle arbiter, poses from perception, 20 seeded trials"
task: ../tasks/stool.yaml
tree: ../tasks/trees/stool.yaml
policy: oracle
trials: 20
seed: 2000
horizon: 25000
perception: {enabled: true}
