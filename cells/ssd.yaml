# An M.2 2280 SSD inserted into its M-key socket along the socket axis, 20 deg above the board.
# Every number is explained, with its source, in docs/cells.md.
name: ssd
description: M.2 2280 SSD (M key) into its socket, along the socket axis 20 deg above the board

part:
  name: M.2 2280 SSD, M key
  width: 0.022            # m, module width (along the socket)
  thickness: 0.0008       # m, PCB 0.8 mm
  height: 0.080           # m, module length (along the insertion axis)
  mass: 0.008             # kg
  notch_offset: -0.006125 # m, M-key notch centre from the module centreline
  notch_width: 0.0012     # m
  notch_depth: 0.0035     # m
  tcp_to_edge: 0.068      # m, the hand holds the last 12 mm of the module
  chamfer: 0.0            # m, the edge's bevel is in slot.lead_in (docs/cells.md)

slot:
  clearance: 0.00030      # m, socket opening 1.1 mm for a 0.8 mm module
  end_clearance: 0.0006   # m
  depth: 0.0040           # m, opening to the socket's back stop
  wall_thickness: 0.0015  # m
  key_offset: -0.006125   # m, the socket's M-key post
  key_width: 0.0008       # m
  key_height: 0.0025      # m
  success_depth: 0.0033   # m, contact tongue mated
  lead_in: 0.0003         # m, 45 deg mouth chamfer (bevelled card edge + socket entry) [C]
  end_lead_in: 0.0        # m, square ends: the paper's module "stuck by the short side of the slot"

board:
  size: [0.305, 0.244, 0.0016]         # m, ATX motherboard, 1.6 mm FR-4
  pose: {xyz: [0.55, 0.0, 0.05], rpy_deg: [0, 0, 45]}
  slot_pose: {xyz: [-0.125, 0.02, 0.0040], rpy_deg: [70, 0, -90]}
  texture: assets/motherboard.png
  randomisation: {xy: 0.05, yaw_deg: 15}

taught:
  global_view: {xyz: [-0.086, -0.150, 0.42], rpy_deg: [180, 0, -120]}  # camera axis on the board centre
  detailed_view: {xyz: [-0.1936, 0.02, 0.029], rpy_deg: [-110, 0, -90]}
  approach_height: 0.005  # m

camera:
  width: 640
  height: 480
  fx: 615.0
  fy: 615.0
  cx: 320.0
  cy: 240.0
  depth_min: 0.105
  depth_max: 3.0
  mount: {xyz: [0.065, 0.0, -0.09], rpy_deg: [0, -25, 0]}

calibration:              # tools/calibrate.py: a ChArUco target beside the board
  target:                 # printed at 100 % on A4 (OpenCV's CharucoBoard); measure the square
    squares: [7, 5]
    square: 0.030         # m
    marker: 0.022         # m
    dictionary: DICT_4X4_50
  pose: {xyz: [0.55, 0.25, 0.05], rpy_deg: [0, 0, 0]}  # m, base frame, to a few cm: where it lies
  distance: 0.40          # m, camera to target: the 7x5 target fills the image the hand leaves free
  tilt_deg: 30            # deg, the views' largest tilt off the target's normal

controller:
  translational_stiffness: 3000.0
  rotational_stiffness: 300.0
  damping_ratio: 1.0
  max_velocity: [0.15, 0.6]
  max_acceleration: [0.6, 2.0]
  max_jerk: [6.0, 20.0]
  torque_rate_limit: 1000.0
  free_space:             # moves where nothing is near and the camera is not capturing
    # Within the arm's Cartesian limits (libfranka: 1.7 m/s, 13 m/s^2, 6500 m/s^3; rotation
    # 2.5 rad/s, 25 rad/s^2, 12500 rad/s^3). Each move is slowed further where a joint would
    # pass half its speed limit (skills/control/joint_speed.py). Before that slowing existed, a
    # RAM run at 1.0 m/s turned joint 4 at 2.73 rad/s (its limit 2.62), one at 0.7 m/s at 2.06.
    # 4 m/s^2 lets the impedance (3000 N/m) lag its set-point by 22 mm at most on a line; where
    # quicker, a move takes the joints' own path instead, fed forward, each joint at 0.7 of its
    # limits, the tool point within max_velocity (skills/control/joint_move.py).
    max_velocity: [0.7, 2.0]
    max_acceleration: [4.0, 10.0]
    max_jerk: [100.0, 250.0]

# contact: the encoding's thresholds are derived from press.force and part.width
# (docs/cells.md, "Contact thresholds"); give force_threshold or moment_threshold to override.

press:
  force: 25.0
  duration: 1.0
  max_travel: 0.003
  ramp_time: 0.15
  reached_ratio: 0.95
  hold_time: 0.05        # s, the estimate must stay at the force this long

safety:
  max_force: 60.0         # N, estimated; the press pushes 25 N, the arm's reflexes act at 80 N
  workspace:              # m, base frame: the tool point stays 9-11 mm above the seated one
    low: [0.25, -0.35, 0.065]
    high: [0.80, 0.40, 0.65]
  max_speed: 1.0          # m/s, measured; moves are planned at 0.7 at most: a runaway arm
  joint_margin: 0.02     # rad, inside either end of each joint's range (the FR3's)

franka:                   # a real arm's own reflexes (libfranka setCollisionBehavior)
  contact_torque: [20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0]      # Nm, joints 1-7
  collision_torque: [40.0, 40.0, 36.0, 36.0, 32.0, 28.0, 24.0]    # Nm
  contact_force: [20.0, 20.0, 30.0, 25.0, 25.0, 25.0]             # N, Nm
  collision_force: [80.0, 80.0, 80.0, 30.0, 30.0, 30.0]           # N, Nm

rl:
  alpha: 0.5
  alpha_far: 0.0          # the paper's schedule: vision alone 2 mm out (docs/skill.md)
  alpha_range: 0.002      # m
  step: 0.002
  k_p: [1.0, 1.0, 0.3, 0.0, 0.0, 0.0]
  reward_distance_weight: 150.0
  max_steps: 50
  eval_max_steps: 10
  learning_rate: 0.2
  discount: 0.9
  epsilon: 0.2
  initial_error: [0.002, 0.003]
  episodes: 1000          # training episodes: twice the paper's, 500 left near ties (results.md)

uncertainty:
  model:
    payload_mass_error: 0.1      # kg
    payload_com_error: 0.01      # m
    link_mass_error: 0.05
    joint_friction_scale: 1.0
  wrench:
    torque_noise: 0.05           # Nm
    torque_offset: 0.1           # Nm
    observer_gain: 60.0          # 1/s
    filter_hz: 30.0
  camera:
    depth_subpixel: 0.08
    depth_baseline: 0.050
    depth_dropout: 0.01
    focal_error: 0.01
    mount_translation_error: 0.001
    mount_rotation_error_deg: 0.3
  grasp:
    # picked anew for every insertion. Along the edge: its tray pocket's end play (+-0.3 mm)
    # and the arm's repeatability (+-0.1 mm).
    # Across it the parallel fingers centre the PCB. Along z the pick height repeats to +-0.1 mm.
    translation: [0.0004, 0.00005, 0.0001]

home_q: [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785]
