# Set 2 of the paper with K_p2: DLS, joint-limit avoidance on theta1 in [0, 0.05] rad.
# Run:  pyclik simulate --config examples/paper_set2_kp2.yaml --out results/set2
model:
  builtin: humanoid
  arm: right
  dimensions: {l1: 0.325, l2: 0.244, l3: 0.236, l4: 0.150}   # [m]
  limits:
    joint1: [0, 0.05]          # [rad]
trajectory:
  path: ellipse                # Table II, centre h = -0.405 (docs/paper.md)
  center: [0.386, -0.405, -0.244]
  semi_axes: [0.08, 0.05]      # [m]
  start_rotation: [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]
  end_rotation: [[0, -0.174, 0.985], [0, 0.985, 0.174], [-1, 0, 0]]   # projected onto SO(3)
  duration: 10                 # [s]
  timing: linear               # s = t/T, as the paper
controller:
  solver: dls
  damping_sq: 0.001
  gains: kp2                   # or kp1, one number, or six [1/s]
  orientation_feedback: log
  objectives:
    - {type: joint_limits, beta: 0.005}
simulation:
  rate_hz: 100
  plant: ideal                 # or servo, with bandwidth [rad/s]
  label: set2_kp2_with_avoidance
