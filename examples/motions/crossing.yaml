# The crossing hands as a tree's motion file (the tasks of examples/crossing_stack.yaml):
# each hand from its pose at q = 0 on a straight line, quintic timing over 4 s, to a point
# 8 cm past the body's mid-plane on the other side, the lines of pyclik/data/crossing.yaml.
# The posture holds the joints measured when the motion starts.
description: the crossing hands, both arms kept 2 cm apart, 4 s
right_hand:
  start: current              # [0.386, -0.325, -0.244] at q = 0
  segments:
    - {path: line, goal: {position: [0.40, 0.08, -0.10]}, timing: quintic, duration: 4}
left_hand:
  start: current              # [0.386, 0.325, -0.244] at q = 0
  segments:
    - {path: line, goal: {position: [0.40, -0.08, -0.10]}, timing: quintic, duration: 4}
