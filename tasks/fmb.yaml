# FMB single-object insertion (Functional Manipulation Benchmark, Luo et al., IJRR 2024): the
# Small board fixed at the workcell's receptacle pose, nine Small_Short pegs that each go into
# their own hole. Pegs spawn upright or lying on their side; a side spawn is re-grasped through
# the re-orientation fixture. No peg depends on another.
#
# Depth: the holes go straight through the board (fmb_board thickness_mm = 50, arch_bt/cad/fmb.py)
# and hole sites are on its top face, the board standing on the table. depth = 0.050 = the full
# thickness puts a peg's insertion end on the table top: exactly where a peg pushed home comes to
# rest (the table is a hard stop; the stepped pegs' shoulders then reach the board top), so a
# seated peg meets the goal and nothing has to stop short in mid-air. The 3 mm depth tolerance
# absorbs contact margins. tests/test_task_shipped.py checks this against the board's geometry.
schema: arch-bt/task/1
name: fmb
description: "FMB: nine pegs into the Small board, each upright or from its side via the fixture"
workcell: workcells/panda_table.yaml

defaults:
  density: 1200                 # kg/m^3, ABS-like printed plastic
  friction: 0.8
  tolerances: {depth: 0.003, lateral: 0.002, angle_deg: 3.0}
  approach_height: 0.10

parts:
  board:
    cad: {kind: fmb_board}
    fixed: true                 # at the workcell's receptacle pose
  fixture:
    cad: {kind: fmb_fixture}
    fixed: true
    pose: fixture               # the workcell's re-orientation fixture pose
  hexagon:
    cad: {kind: fmb_peg, shape: hexagon}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_hexagon, depth: 0.050}
  star:
    cad: {kind: fmb_peg, shape: star}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_star, depth: 0.050}
  squarecircle:
    cad: {kind: fmb_peg, shape: squarecircle}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_squarecircle, depth: 0.050}
  3prong:
    cad: {kind: fmb_peg, shape: 3prong}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_3prong, depth: 0.050}
  circle:
    cad: {kind: fmb_peg, shape: circle}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_circle, depth: 0.050}
  oval:
    cad: {kind: fmb_peg, shape: oval}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_oval, depth: 0.050}
  arch:
    cad: {kind: fmb_peg, shape: arch}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_arch, depth: 0.050}
  doublesquare:
    cad: {kind: fmb_peg, shape: doublesquare}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_doublesquare, depth: 0.050}
  rectangle:
    cad: {kind: fmb_peg, shape: rectangle}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_rectangle, depth: 0.050}

shortest_path:                  # primitives per peg, by spawn orientation (for SPL)
  upright: [GRASP, INSERT]
  side: [GRASP, REORIENT, INSERT]     # REORIENT stands the peg in the fixture and regrasps it
