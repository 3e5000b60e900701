# FMB from the real CAD meshes (issue 20): the Small board and the nine Small_Short pegs as
# published (FMB, Luo et al., IJRR 2024, CC-BY-4.0; meshes as redistributed in
# github.com/Jiankai-Sun/ARCH), read from the folder in $FMB_CAD, e.g.
#   FMB_CAD=../shared/fmb_cad arch task validate tasks/fmb_real.yaml
# ARCH-BT does not ship the meshes and needs them only for this task.
#
# Frames. The board is re-framed to the parametric board's (origin at its bbox centre in x/y,
# z = 0 at the bottom), so the workcell places both alike. It collides as its own triangle mesh
# (static_trimesh: exact holes; it is fixed): CoACD's convex pieces (collision: auto, the
# default threshold) reach 0.25 mm and more into the 1.5 mm clearance of eight of the nine holes
# (measured with the loader's hole probe), which a peg would jam on. The hole sites are where each
# peg's own (file) origin sits in its hole (the README's "peg origin" minus the board's bbox
# centre, mm), at the top face. The straight pegs keep their file frame (either end goes in);
# the stepped pegs (squarecircle, doublesquare, 3prong) go in +z end first, so their part frame
# is the file's turned 180 deg about y (rpy_deg: [0, 180, 0]): the insertion end at part -z.
# The squarecircle is then mirrored in x, which its goal's yaw of 180 deg undoes; the 3prong
# hole is turned 180 deg (README). Each peg's tip site is on its file origin's axis (the hole
# sites are where that origin sits), its grasp site at the centre of its grasped section's
# bounding box; the finger span is measured from the mesh. Symmetries are those of
# the parametric pegs (arch_bt/cad/fmb.py). The loader's hole probe checks every peg against
# the board's collision pieces at its goal.
#
# Spawns are upright or on the side (REORIENT through the parametric fixture), as tasks/fmb.yaml.
schema: arch-bt/task/1
name: fmb_real
description: "FMB from the real CAD meshes: nine pegs into the Small board, upright or from their side"
workcell: workcells/panda_table.yaml

defaults:
  density: 1200
  friction: 0.8
  tolerances: {depth: 0.003, lateral: 0.002, angle_deg: 3.0}
  approach_height: 0.10

parts:
  board:
    cad: {kind: mesh, file: "${FMB_CAD}/board.obj", units: mm, origin: [4.143, -14.934, -25.723],
          collision: static_trimesh}
    fixed: true
    sites:
      hole_circle: {xyz: [-0.007033, -0.002471, 0.050]}
      hole_hexagon: {xyz: [-0.074113, -0.071345, 0.050]}
      hole_arch: {xyz: [0.067957, -0.074721, 0.050]}
      hole_rectangle: {xyz: [0.068913, 0.065475, 0.050]}
      hole_oval: {xyz: [-0.005984, 0.066810, 0.050]}
      hole_star: {xyz: [-0.073033, -0.000579, 0.050]}
      hole_doublesquare: {xyz: [0.067875, -0.003874, 0.050]}
      hole_squarecircle: {xyz: [-0.073294, 0.067799, 0.050]}
      hole_3prong: {xyz: [-0.007189, -0.069272, 0.050], rpy_deg: [0, 0, 180]}
  hexagon:
    cad: {kind: mesh, file: "${FMB_CAD}/hexagon.obj", units: mm}
    sites: {tip: {xyz: [0, 0, -0.050]}, grasp: {xyz: [0, 0, 0.025]}}
    symmetry: {z_order: 6, flip: true}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_hexagon, depth: 0.050, clearance_mm: 1.5}
  star:
    cad: {kind: mesh, file: "${FMB_CAD}/star.obj", units: mm}
    sites: {tip: {xyz: [0, 0, -0.050]}, grasp: {xyz: [0, 0.00147, 0.025]}}
    symmetry: {z_order: 5, flip: true, flip_axis_deg: 90}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_star, depth: 0.050, clearance_mm: 1.5}
  squarecircle:
    cad: {kind: mesh, file: "${FMB_CAD}/squarecircle.obj", units: mm, rpy_deg: [0, 180, 0]}
    sites: {tip: {xyz: [0, 0, -0.03879]}, grasp: {xyz: [-0.00129, 0, 0.03621]}}
    symmetry: {z_order: 1}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_squarecircle, depth: 0.050, yaw_deg: 180, clearance_mm: 1.5}
  3prong:
    cad: {kind: mesh, file: "${FMB_CAD}/3prong.obj", units: mm, rpy_deg: [0, 180, 0]}
    sites: {tip: {xyz: [0, 0, -0.05353]}, grasp: {xyz: [0, -0.00115, 0.02647], rpy_deg: [0, 0, 90]}}
    symmetry: {z_order: 3}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_3prong, depth: 0.050, clearance_mm: 1.5}
  circle:
    cad: {kind: mesh, file: "${FMB_CAD}/circle.obj", units: mm}
    sites: {tip: {xyz: [0, 0, -0.050]}, grasp: {xyz: [0, 0, 0.025]}}
    symmetry: {z_order: 0, flip: true}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_circle, depth: 0.050, clearance_mm: 1.5}
  oval:
    cad: {kind: mesh, file: "${FMB_CAD}/oval.obj", units: mm}
    sites: {tip: {xyz: [0, 0, -0.050]}, grasp: {xyz: [-0.000405, -0.000475, 0.025]}}
    symmetry: {z_order: 2, flip: true}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_oval, depth: 0.050, clearance_mm: 1.5}
  arch:
    cad: {kind: mesh, file: "${FMB_CAD}/arch.obj", units: mm}
    sites: {tip: {xyz: [0, 0, -0.050]}, grasp: {xyz: [0, 0.003245, 0.025]}}
    symmetry: {z_order: 1, flip: true, flip_axis_deg: 90}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_arch, depth: 0.050, clearance_mm: 1.5}
  doublesquare:
    cad: {kind: mesh, file: "${FMB_CAD}/doublesquare.obj", units: mm, rpy_deg: [0, 180, 0]}
    sites: {tip: {xyz: [0, 0, -0.0375]}, grasp: {xyz: [0, 0, 0.0375]}}
    symmetry: {z_order: 2}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_doublesquare, depth: 0.050, clearance_mm: 1.5}
  rectangle:
    cad: {kind: mesh, file: "${FMB_CAD}/rectangle.obj", units: mm}
    sites: {tip: {xyz: [0, 0, -0.050]}, grasp: {xyz: [0, 0, 0.025]}}
    symmetry: {z_order: 2, flip: true}
    spawn: {orientations: [upright, side]}
    goal: {receptacle: board, site: hole_rectangle, depth: 0.050, clearance_mm: 1.5}

  fixture:
    cad: {kind: fmb_fixture}
    fixed: true
    pose: fixture               # the workcell's re-orientation fixture pose

shortest_path:
  upright: [GRASP, INSERT]
  side: [GRASP, REORIENT, INSERT]
