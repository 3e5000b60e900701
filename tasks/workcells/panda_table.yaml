# Default ARCH-BT workcell: a Franka Panda on a table, a grasp region where parts spawn, the
# receptacle (FMB board / Beam base / Stool base, chosen by the task) fixed to the table, the FMB
# re-orientation fixture and one overhead RGB-D camera. World frame: robot base at the origin,
# x forward, z up, table top at z = 0. Lengths in metres, angles in degrees.
schema: arch-bt/workcell/1
name: panda_table

robot:
  urdf: pybullet_data:franka_panda/panda.urdf
  base: {xyz: [0.0, 0.0, 0.0], rpy_deg: [0, 0, 0]}
  ee_link: panda_grasptarget        # TCP between the fingertips
  arm_joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
  # Franka datasheet limits (rad, rad/s, rad/s^2, N m).
  joint_lower: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
  joint_upper: [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
  velocity_limits: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
  acceleration_limits: [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
  torque_limits: [87, 87, 87, 87, 12, 12, 12]
  home: [0.0, -1.0, 0.0, -2.6, 0.0, 1.6, 0.785]   # tucked: keeps the arm out of the camera view
  reach: 0.855                      # max distance from the shoulder (base + 0.333 m up)
  shoulder_height: 0.333

gripper:
  finger_joints: [panda_finger_joint1, panda_finger_joint2]
  max_width: 0.08
  max_force: 70.0                   # N, the real hand's rating
  grasp_force: 30.0                 # N, default closing force (20-40 N holds a 0.1 kg peg)
  finger_friction: 1.0

ft_sensor:
  joint: panda_hand_joint           # wrench from flange onto hand, hand frame
  filter_alpha: 0.2                 # first-order low-pass on the raw reaction (0 < a <= 1)

table:
  size: [1.4, 1.4, 0.05]            # x, y, z extents; the top face is at z = 0
  center_xy: [0.45, 0.0]
  friction: 0.6

grasp_region:                       # axis-aligned rectangle on the table top
  center_xy: [0.48, -0.28]
  size_xy: [0.30, 0.24]

receptacle: {xyz: [0.55, 0.16, 0.0], rpy_deg: [0, 0, 0]}   # where the task's fixed base goes
fixture: {xyz: [0.30, 0.36, 0.0], rpy_deg: [0, 0, 90]}

camera:
  width: 512
  height: 512
  fov_y_deg: 50.0
  eye: [0.52, -0.03, 1.0]
  target: [0.52, -0.03, 0.0]
  up: [1.0, 0.0, 0.0]
  near: 0.05
  far: 2.0

physics:
  control_hz: 125
  substeps: 8                       # 1 kHz physics: keeps 1.5 mm-clearance insertion stable
  free_substeps: 4                  # 2 ms in free motion only (arch_bt/backends/stepping.py)
  solver_iterations: 50
  collision_margin: 0.0001          # PyBullet's default margin wrongly blocks tight pegs
  gravity: -9.81
  freeze_resting_parts: true        # resting parts static until a mover is near (backends/resting.py)
