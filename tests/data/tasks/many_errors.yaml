# Bad-input fixture: several distinct problems in one file, all reported together. The broken
# leg_1 (unknown CAD kind) is still a defined part: foot_1's reference to it must not be flagged.
schema: arch-bt/task/1
name: many_errors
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
    cad: {kind: stool_pole}
    spawn: {orientations: [upright]}
    goal: {receptacle: base, site: socket_1, depth: 0.02}
  foot_1:
    cad: {kind: stool_foot}
    spawn: {orientations: [upright, flipped]}
    goal: {receptacle: leg_1, site: top, depth: 0.02}
  leg_2:
    cad: {kind: stool_leg}
    spawn: {orientations: [upright]}
    goal: {receptacle: base, site: socket_9, depth: 0.02}
    requires: [leg_8]
shortest_path:
  upright: [GRASP, WIGGLE, INSERT]
