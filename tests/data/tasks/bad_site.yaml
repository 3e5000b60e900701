# Bad-input fixture: a goal site that the stool base does not have.
schema: arch-bt/task/1
name: bad_site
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
    goal: {receptacle: base, site: socket_7, depth: 0.02}
shortest_path:
  upright: [GRASP, INSERT]
