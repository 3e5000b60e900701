# Beam assembly (ARCH, CoRL 2025): the beam base fixed at the workcell's receptacle pose, two legs
# into its sockets, then a foot onto each leg.
#
# Depths are `depth: full`: each goal takes its site's own depth from the CAD
# (arch_bt/cad/furniture.py: the base's leg sockets and the feet's blind sockets), so the task
# file cannot drift from the geometry. A leg is in the base's socket_<i>; a foot goes onto its
# leg's `top` site, so its goal pose is chained through the leg's goal.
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
    goal: {receptacle: base, site: socket_1, depth: full}
  leg_2:
    cad: {kind: beam_leg}
    spawn: {orientations: [upright]}
    goal: {receptacle: base, site: socket_2, depth: full}
  foot_1:
    cad: {kind: beam_foot}
    spawn: {orientations: [upright]}
    goal: {receptacle: leg_1, site: top, depth: full}
  foot_2:
    cad: {kind: beam_foot}
    spawn: {orientations: [upright]}
    goal: {receptacle: leg_2, site: top, depth: full}

shortest_path:                  # primitives per part, by spawn orientation (for SPL)
  upright: [GRASP, INSERT]
