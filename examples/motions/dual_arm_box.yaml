# The paper's dual-arm task as a tree's motion file (the tasks of
# examples/dual_arm_box_stack.yaml): the box frame, at the right hand's tool point, runs
# the paper's ellipse (Table II: centre h = -0.405 m, y-z plane at x = 0.386 m, T = 10 s,
# s = t/T) from the measured pose at q = 0, turning from R_i to R_f along the geodesic;
# the left hand holds its pose in the box frame as measured when the motion starts. Inside
# the stack file's limit_margin the start is the box's pose with theta1 a margin inside its
# limit, and the ellipse is moved onto it (docs/formats/stack.md, "A limit margin").
description: the paper's dual-arm box, both hands, one solve, 10 s
box:
  start: current              # P_i and R_i at q = 0: [0.386, -0.325, -0.244], R_i
  segments:
    - path: ellipse
      center: [0.386, -0.405, -0.244]
      semi_axes: [0.08, 0.05]
      first_axis: [0, 1, 0]
      second_axis: [0, 0, 1]
      goal:
        rotation: [[0, -0.174, 0.985], [0, 0.985, 0.174], [-1, 0, 0]]   # R_f, printed
      timing: linear
      duration: 10
grip:
  target: current             # 0.65 m along the box's y axis at q = 0, the same rotation
