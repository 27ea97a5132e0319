# The crossing hands for the ROS nodes (pyclik.paper.crossing): the humanoid's two hands
# swap sides in front of its torso, the collision limit keeping its arms 2 cm apart, every
# joint in one solve. Both nodes read this file:
#
#   pyclik ros sim-hw --stack examples/crossing_stack.yaml --physics mujoco
#   pyclik ros controller --stack examples/crossing_stack.yaml \
#       --motion examples/motions/crossing.yaml
#
# The robot, tasks, limits, collision limit and solver of pyclik/data/crossing.yaml (the
# simulation file of the same scenario; tests/paper/test_crossing.py checks that the two
# agree), the hands' tasks named right_hand and left_hand (a task names its ROS topics);
# the hands' lines are the motion file's, apart from the controller.
robot:
  builtin: humanoid_tree
  limits:
    {joint1: [-2.9, 2.9], joint2: [-2.9, 2.9], joint3: [-2.9, 2.9], joint4: [-2.9, 2.9],
     joint5: [-2.9, 2.9], joint6: [-2.9, 2.9], joint7: [-2.9, 2.9], joint8: [-2.9, 2.9],
     joint9: [-2.9, 2.9], joint10: [-2.9, 2.9], joint11: [-2.9, 2.9], joint12: [-2.9, 2.9],
     joint13: [-2.9, 2.9], joint14: [-2.9, 2.9]}
  velocity_limits: 2.0
tasks:
  - - {type: frame, name: right_hand, frame: right_tool, rows: position, gains: 10}
    - {type: frame, name: left_hand, frame: left_tool, rows: position, gains: 10}
  - [{type: posture, name: posture, gains: 0.5, weight: 0.0001}]
limits:
  box: {acceleration_limit: null}
collision:
  limit: {margin: 0.02, influence: 0.1, gain: 10}
solver: {kind: sns, damping_sq: 1.0e-6}
