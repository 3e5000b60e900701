# Demonstrations for the learned Beam arbiter: successful episodes. The privileged oracle
# demonstrates (it stands in for the paper's keyboard operator, who also sees the real scene);
# the robot's observations are from perception, as at evaluation. Seeds 5000+, disjoint from
# every evaluation suite (scenarios/beam*.yaml and arch_beam*.yaml use 1000-1049).
schema: arch-bt/suite/1
name: demos_beam
description: "Beam demonstrations, oracle demonstrator, perception on, no faults"
task: ../../tasks/beam.yaml
tree: ../../tasks/trees/beam.yaml
policy: oracle
trials: 5
seed: 5000
horizon: 25000
perception: {enabled: true}
