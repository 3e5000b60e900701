# Bad-input fixture: the base is fixed 1.6 m in front of the robot, far beyond the Panda's reach.
schema: arch-bt/task/1
name: out_of_reach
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
    pose: {xyz: [1.6, 0.0, 0.0], rpy_deg: [0, 0, 0]}
  leg_1:
    cad: {kind: stool_leg}
    spawn: {orientations: [upright]}
    goal: {receptacle: base, site: socket_1, depth: 0.02}
shortest_path:
  upright: [GRASP, INSERT]
