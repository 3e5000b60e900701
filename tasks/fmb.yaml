# FMB single-object insertion (Functional Manipulation Benchmark, Luo et al., IJRR 2024): the
# Small board fixed at the workcell's receptacle pose, nine Small_Short pegs that each go into
# their own hole. Pegs spawn upright or lying on their side; a side spawn is re-grasped through
# the re-orientation fixture. No peg depends on another.
#
# Depth: the holes go straight through the 50 mm board, which stands on the table. `depth: full`
# takes the hole site's own depth from the CAD (the board thickness), so a goal is a peg pushed
# home with its insertion end on the table top, i.e. exactly the state a seated peg rests in (the
# table is a hard stop, there is no overshoot). The depth tolerance below absorbs contact margins.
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
    goal: {receptacle: board, site: hole_hexagon, depth: full}
  star:
    cad: {kind: fmb_peg, shape: star}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_star, depth: full}
  squarecircle:
    cad: {kind: fmb_peg, shape: squarecircle}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_squarecircle, depth: full}
  3prong:
    cad: {kind: fmb_peg, shape: 3prong}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_3prong, depth: full}
  circle:
    cad: {kind: fmb_peg, shape: circle}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_circle, depth: full}
  oval:
    cad: {kind: fmb_peg, shape: oval}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_oval, depth: full}
  arch:
    cad: {kind: fmb_peg, shape: arch}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_arch, depth: full}
  doublesquare:
    cad: {kind: fmb_peg, shape: doublesquare}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_doublesquare, depth: full}
  rectangle:
    cad: {kind: fmb_peg, shape: rectangle}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_rectangle, depth: full}

shortest_path:                  # primitives per peg, by spawn orientation (for SPL)
  upright: [GRASP, INSERT]
  side: [GRASP, REORIENT, GRASP, INSERT]
