# Bad-input fixture: unknown keys at four levels (document, part, goal, tolerances override).
schema: arch-bt/task/1
name: unknown_keys
workcell: ../../../tasks/workcells/panda_table.yaml
colour: red
defaults:
  density: 1200
  friction: 0.8
  tolerances: {depth: 0.003, lateral: 0.002, angle_deg: 3.0}
  approach_height: 0.10
parts:
  base:
    cad: {kind: stool_base}
    fixed: true
  leg_1:
    cad: {kind: stool_leg}
    weight: 0.2
    spawn: {orientations: [upright]}
    goal: {receptacle: base, site: socket_1, depth: 0.02, offset: 0.01}
    tolerances: {depth: 0.004, twist: 1.0}
shortest_path:
  upright: [GRASP, INSERT]
