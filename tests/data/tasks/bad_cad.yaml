# Bad-input fixture: an unknown CAD kind and an unknown CAD parameter.
schema: arch-bt/task/1
name: bad_cad
workcell: ../../../tasks/workcells/panda_table.yaml
defaults:
  density: 1200
  friction: 0.8
  tolerances: {depth: 0.003, lateral: 0.002, angle_deg: 3.0}
  approach_height: 0.10
parts:
  base:
    cad: {kind: stool_base}
    fixed: true
  seat:
    cad: {kind: stool_seat}
    spawn: {orientations: [upright]}
    goal: {receptacle: base, site: socket_1, depth: 0.02}
  leg_2:
    cad: {kind: stool_leg, colour: red}
    spawn: {orientations: [upright]}
    goal: {receptacle: base, site: socket_2, depth: 0.02}
shortest_path:
  upright: [GRASP, INSERT]
