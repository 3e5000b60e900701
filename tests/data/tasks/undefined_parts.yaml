# Bad-input fixture: a receptacle and a prerequisite that name parts the file does not define.
schema: arch-bt/task/1
name: undefined_parts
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
    goal: {receptacle: base, site: socket_1, depth: 0.02}
  foot_1:
    cad: {kind: stool_foot}
    spawn: {orientations: [upright]}
    goal: {receptacle: leg_9, site: top, depth: 0.02}
    requires: [leg_1, leg_7]
shortest_path:
  upright: [GRASP, INSERT]
