# The paper's dual-arm task: the humanoid carries a box with both hands
# (pyclik.paper.dual_arm; run it with `pyclik simulate --config` on this file).
#
# The box is held at the right hand's tool point: its frame follows the paper's ellipse
# with its rotation (Table II, centre h = -0.405, R(s) = R_i exp(log(R_i^T R_f) s),
# T = 10 s, 100 Hz). The left hand holds its pose relative to the box as at q = 0, the
# box's width (0.65 m) between the hands. Both tasks in one level, solved by SNS inside
# the hard joint limits of the single-arm hard runs: theta1 in [0, 0.05] rad, every
# joint's speed at most 1 rad/s.
robot:
  builtin: humanoid_tree
  frames:
    box: {parent: right_tool}
  limits:
    joint1: [0, 0.05]
  velocity_limits: 1.0
tasks:
  - - type: frame
      name: box
      frame: box
      gains: kp2
      trajectory:
        path: ellipse
        center: [0.386, -0.405, -0.244]
        semi_axes: [0.08, 0.05]
        first_axis: [0, 1, 0]
        second_axis: [0, 0, 1]
        start_rotation: [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]
        end_rotation: [[0, -0.174, 0.985], [0, 0.985, 0.174], [-1, 0, 0]]
        duration: 10
        timing: linear
    - type: relative_frame
      name: grip
      frame_a: box
      frame_b: left_tool
      gains: 20
      target: current
limits:
  box: {acceleration_limit: null}
solver: {kind: sns, damping_sq: 0.001}
simulation: {rate_hz: 100, plant: ideal, label: dual-arm box}
