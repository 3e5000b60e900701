# Bad-input fixture: a mesh part whose file does not exist.
schema: arch-bt/task/1
name: missing_mesh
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
  bracket:
    cad: {kind: mesh, file: meshes/no_such_bracket.obj, units: mm}
    fixed: true
    pose: {xyz: [0.4, -0.1, 0.0]}
shortest_path:
  upright: [GRASP, INSERT]
