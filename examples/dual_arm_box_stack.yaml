# The paper's dual-arm task for the ROS nodes (pyclik.paper.dual_arm): the humanoid carries
# a box with both hands, every joint in one solve. Both nodes read this file:
#
#   pyclik ros sim-hw --stack examples/dual_arm_box_stack.yaml
#   pyclik ros controller --stack examples/dual_arm_box_stack.yaml \
#       --motion examples/motions/dual_arm_box.yaml
#
# The tasks as in pyclik/data/dual_arm_box.yaml (the simulation file of the same task);
# their motion (the box's ellipse, the grip held) is the motion file's, apart from the
# controller. The box is held at the right hand's tool point; the left hand holds its pose
# relative to the box. Both tasks in one level, solved by SNS inside the hard joint limits
# of the single-arm hard runs: theta1 in [0, 0.05] rad, every joint's speed at most 1 rad/s.
# The stack plans limit_margin inside those limits, the room the physics twin's servos need
# past their references (pyclik ros sim-hw --physics mujoco): measured by
#   pyclik twin --config src/pyclik/data/dual_arm_box.yaml --start current
# (theta1 0.062 mrad past its references, x 1.5). The run is judged by the limits above; a
# real robot needs its own margin. The robot may rest on theta1 = 0: a motion starts from
# the measured joints taken inside the margin (docs/guides/ros.md).
robot:
  builtin: humanoid_tree
  frames:
    box: {parent: right_tool}
  limits:
    joint1: [0, 0.05]
  velocity_limits: 1.0
  limit_margin: 9.3e-5        # [rad]
tasks:
  - - {type: frame, name: box, frame: box, gains: kp2}
    - {type: relative_frame, name: grip, frame_a: box, frame_b: left_tool, gains: 20}
limits:
  box: {acceleration_limit: null}
solver: {kind: sns, damping_sq: 0.001}
