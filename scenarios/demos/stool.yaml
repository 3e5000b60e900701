# Demonstrations for the learned Stool arbiter: successful episodes. The privileged oracle
# demonstrates (it stands in for the paper's keyboard operator, who also sees the real scene);
# the robot's observations are from perception, as at evaluation. Seeds 6000+, disjoint from
# every evaluation suite (scenarios/stool*.yaml and arch_stool*.yaml use 2000-2049).
schema: arch-bt/suite/1
name: demos_stool
description: "Stool demonstrations, oracle demonstrator, perception on, no faults"
task: ../../tasks/stool.yaml
tree: ../../tasks/trees/stool.yaml
policy: oracle
trials: 5
seed: 6000
horizon: 25000
perception: {enabled: true}
