# Bad-input fixture: two dependency cycles. leg_1 requires foot_1, which sits on leg_1; and
# leg_2 -> leg_3 -> leg_4 -> leg_2 through requires.
schema: arch-bt/task/1
name: cycles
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
    requires: [foot_1]
  foot_1:
    cad: {kind: stool_foot}
    spawn: {orientations: [upright]}
    goal: {receptacle: leg_1, site: top, depth: 0.02}
  leg_2:
    cad: {kind: stool_leg}
    spawn: {orientations: [upright]}
    goal: {receptacle: base, site: socket_2, depth: 0.02}
    requires: [leg_3]
  leg_3:
    cad: {kind: stool_leg}
    spawn: {orientations: [upright]}
    goal: {receptacle: base, site: socket_3, depth: 0.02}
    requires: [leg_4]
  leg_4:
    cad: {kind: stool_leg}
    spawn: {orientations: [upright]}
    goal: {receptacle: base, site: socket_4, depth: 0.02}
    requires: [leg_2]
shortest_path:
  upright: [GRASP, INSERT]
