# ARCH on the Stool: the learned DiT arbiter (checkpoints/arbiter/stool.pt, trained on 10
# demonstrations) chooses primitive and part from perception's estimates and proprioception;
# every pose the robot uses comes from the camera. Same seeds as scenarios/stool.yaml and
# scenarios/stool_perception.yaml (the privileged oracle's upper bound); demonstrations used
# seeds 6000+.
schema: arch-bt/suite/1
name: arch_stool
description: "9-part Stool, learned DiT arbiter, perception on, 50 seeded trials"
task: ../tasks/stool.yaml
tree: ../tasks/trees/stool.yaml
policy: {name: dit, options: {checkpoint: ../checkpoints/arbiter/stool.pt}}
trials: 50
seed: 2000
horizon: 25000
perception: {enabled: true}
