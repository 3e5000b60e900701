# ARCH on the FMB board: the learned DiT arbiter trained on Hexagon demonstrations only
# (checkpoints/arbiter/fmb.pt) runs every one of the nine pegs, one per trial, perception on.
# Same seeds as scenarios/fmb.yaml and scenarios/fmb_perception.yaml.
schema: arch-bt/suite/1
name: arch_fmb
description: "FMB, one peg per trial, learned DiT arbiter (Hexagon-trained), perception on"
task: ../tasks/fmb.yaml
tree: ../tasks/trees/fmb.yaml
# the tree also offers PLACE (a recovery added after this arbiter was trained): never chosen
policy: {name: dit, options: {checkpoint: ../checkpoints/arbiter/fmb.pt, unknown_options: ignore}}
trials: 20
seed: 3000
horizon: 25000
parts: [hexagon, star, squarecircle, 3prong, circle, oval, arch, doublesquare, rectangle]
per_part: true
perception: {enabled: true}
