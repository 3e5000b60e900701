# Bad-input fixture: required keys missing (document name, a goal's site, a part's spawn).
schema: arch-bt/task/1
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
  leg_1:
    cad: {kind: stool_leg}
    spawn: {orientations: [upright]}
    goal: {receptacle: base, depth: 0.02}
  leg_2:
    cad: {kind: stool_leg}
    goal: {receptacle: base, site: socket_2, depth: 0.02}
shortest_path:
  upright: [GRASP, INSERT]
