# Beam assembly (ARCH, CoRL 2025): the beam base fixed at the workcell's receptacle pose, two legs
# into its sockets, then a foot onto each leg.
#
# Depths come from the CAD (arch_bt/cad/furniture.py, defaults in arch_bt/cad/registry.py):
# a leg goes `socket_depth_mm` = 30 mm into the base's blind socket_<i>; a foot's `tip` is its
# socket opening, so it goes onto the leg's `top` by the foot's own `socket_depth_mm` = 25 mm
# (the leg end then touches the socket bottom). The CAD does not expose a site's depth, so the
# numbers are written here; tests/test_task_shipped.py fails if they drift from the CAD. A foot's
# goal pose is chained through its leg's goal.
schema: arch-bt/task/1
name: beam
description: "5-part Beam: two legs into the base, then a foot onto each leg"
workcell: workcells/panda_table.yaml

defaults:
  density: 1200                 # kg/m^3
  friction: 0.8
  tolerances: {depth: 0.003, lateral: 0.002, angle_deg: 3.0}
  approach_height: 0.10

parts:
  base:
    cad: {kind: beam_base, clearance_mm: 1.0}
    fixed: true                 # at the workcell's receptacle pose
  leg_1:
    cad: {kind: beam_leg}
    spawn: {orientations: [upright]}
    goal: {receptacle: base, site: socket_1, depth: 0.030}   # = beam_base socket_depth_mm
  leg_2:
    cad: {kind: beam_leg}
    spawn: {orientations: [upright]}
    goal: {receptacle: base, site: socket_2, depth: 0.030}   # = beam_base socket_depth_mm
  foot_1:
    cad: {kind: beam_foot}
    spawn: {orientations: [upright]}
    goal: {receptacle: leg_1, site: top, depth: 0.025}   # = beam_foot socket_depth_mm
  foot_2:
    cad: {kind: beam_foot}
    spawn: {orientations: [upright]}
    goal: {receptacle: leg_2, site: top, depth: 0.025}   # = beam_foot socket_depth_mm

shortest_path:                  # primitives per part, by spawn orientation (for SPL)
  upright: [GRASP, INSERT]
