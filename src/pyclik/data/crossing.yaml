# Crossing hands: the humanoid's two hands swap sides in front of its torso
# (pyclik crossing; run it with `pyclik simulate --config` on this file, --solver qp too).
#
# The paper's humanoid (Table I, both arms on the torso, 14 joints) starts at q = 0, its
# forearms and hands pointing forward, the tool points 0.65 m apart at y = -0.325 (right)
# and +0.325 (left), 0.244 m below the shoulders. Each hand follows a straight line,
# quintic timing over 4 s, to a point 8 cm past the body's mid-plane on the other side,
# 0.40 m forward and 0.10 m below the shoulders (within the arm's 0.63 m reach), the two
# points at the same height and depth: the lines cross on the mid-plane, so without the
# collision limit the hands' capsules meet and pass through each other. The hands'
# positions are one level (the orientation is free), the posture the level below.
#
# Collision shapes: the humanoid's own (pyclik.paper.humanoid.humanoid_shapes: a capsule
# per upper arm, forearm and hand, radii 5.0, 4.5, 4.0 cm, and a torso box), the pairs
# chosen automatically (15: the arms with each other, the forearms and hands with the
# torso, each hand with its upper arm). The limit keeps every pair 2 cm apart; its
# velocity damper (gain 10 1/s) slows two links down from 10 cm on.
#
# Joint limits: those of pyclik/data/humanoid_upper_body.yaml (pyclik's choice, the paper
# prints none): +-2.9 rad and 2 rad/s for every joint, hard.
robot:
  builtin: humanoid_tree
  limits:
    {joint1: [-2.9, 2.9], joint2: [-2.9, 2.9], joint3: [-2.9, 2.9], joint4: [-2.9, 2.9],
     joint5: [-2.9, 2.9], joint6: [-2.9, 2.9], joint7: [-2.9, 2.9], joint8: [-2.9, 2.9],
     joint9: [-2.9, 2.9], joint10: [-2.9, 2.9], joint11: [-2.9, 2.9], joint12: [-2.9, 2.9],
     joint13: [-2.9, 2.9], joint14: [-2.9, 2.9]}
  velocity_limits: 2.0
tasks:
  - - type: frame
      name: right hand
      frame: right_tool
      rows: position
      gains: 10
      trajectory:
        path: line
        start: [0.386, -0.325, -0.244]
        end: [0.40, 0.08, -0.10]
        duration: 4
        timing: quintic
    - type: frame
      name: left hand
      frame: left_tool
      rows: position
      gains: 10
      trajectory:
        path: line
        start: [0.386, 0.325, -0.244]
        end: [0.40, -0.08, -0.10]
        duration: 4
        timing: quintic
  - [{type: posture, name: posture, gains: 0.5, weight: 0.0001, target: current}]
limits:
  box: {acceleration_limit: null}
collision:
  limit: {margin: 0.02, influence: 0.1, gain: 10}
solver: {kind: sns, damping_sq: 1.0e-6}
simulation:
  rate_hz: 100
  plant: ideal
  time: 5
  label: crossing hands
