# Bad-input fixture: the workcell file it names is itself invalid.
schema: arch-bt/task/1
name: broken_workcell
workcell: broken_workcell/workcell.yaml
defaults:
  density: 1200
  friction: 0.8
  tolerances: {depth: 0.003, lateral: 0.002, angle_deg: 3.0}
  approach_height: 0.10
parts:
  base:
    cad: {kind: stool_base}
    fixed: true
shortest_path:
  upright: [GRASP, INSERT]
