# ARCH on the Beam: the learned DiT arbiter (checkpoints/arbiter/beam.pt, trained on 10
# demonstrations) chooses primitive and part from perception's estimates and proprioception;
# every pose the robot uses comes from the camera. Same seeds as scenarios/beam.yaml and
# scenarios/beam_perception.yaml (the privileged oracle's upper bound); demonstrations used
# seeds 5000+.
schema: arch-bt/suite/1
name: arch_beam
description: "5-part Beam, learned DiT arbiter, perception on, 50 seeded trials"
task: ../tasks/beam.yaml
tree: ../tasks/trees/beam.yaml
policy: {name: dit, options: {checkpoint: ../checkpoints/arbiter/beam.pt}}
trials: 50
seed: 1000
horizon: 25000
perception: {enabled: true}
