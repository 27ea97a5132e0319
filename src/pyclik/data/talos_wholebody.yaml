# Whole body: Talos stands on both feet while its right hand follows the paper's ellipse
# (pyclik wholebody; run it with `pyclik simulate --config` on this file, --solver qp too).
#
# Talos (example-robot-data's talos_reduced, pip install 'pyclik[wholebody]') on a
# floating base, 38 velocity DOF, starts half-sitting (its SRDF's posture) with both
# soles on the ground. Both soles are flat contacts, hard equalities above every level;
# the centre of mass stays inside the soles' support polygon shrunk by 2 cm; every
# joint's position and speed limits (the URDF's) are hard.
#
# The right hand follows Table II's ellipse with its rotation (semi-axes 8 cm x 5 cm, the
# hand turning 10 degrees about z, T = 10 s, linear timing, 100 Hz, K_p2). The ellipse
# starts where the hand is at half-sitting, as Table II's starts at the tool, and its
# plane is the x-z plane turned by 45 degrees, so that it reaches 16 cm forward and down:
# out of reach of the right arm alone (it misses by about 11 cm), so the legs and the
# torso must move. The lower levels: the left hand holds its pose, then the posture to
# half-sitting.
#
# The soles are 0.21 m x 0.13 m: the collision boxes of talos_reduced_box.urdf (the
# reduced model's own collisions are meshes), centred under the sole frames.
#
# Chosen so that Talos also stands on the physics twin (pyclik wholebody --physics,
# docs/guides/wholebody.md): the start levels the soles (half-sitting tilts each by
# 1.7 mrad, which the floor would undo and the contacts would push back for); the
# contacts' gain 10 and the left hand's 3 [1/s] are slower than the standing servos
# follow (25 rad/s); the polygon's rows are a velocity damper (gain 2 [1/s]), so the CoM
# slows down as it nears the shrunk edge instead of stopping there within a period.
robot:
  urdf: {package: example-robot-data, path: talos_data/robots/talos_reduced.urdf}
  floating_base: true
constraints:
  - {type: contact, frame: left_sole_link, contact: flat, gain: 10, target: current}
  - {type: contact, frame: right_sole_link, contact: flat, gain: 10, target: current}
tasks:
  - - type: frame
      name: right hand
      frame: gripper_right_base_link
      gains: kp2
      trajectory:
        path: ellipse
        center: [0.165792, -0.434217, 0.72586]
        semi_axes: [0.08, 0.05]
        first_axis: [-0.7071067811865476, 0, 0.7071067811865476]
        second_axis: [0.7071067811865476, 0, 0.7071067811865476]
        # the hand's rotation at half-sitting, and that turned 10 degrees about z
        start_rotation:
          [[-0.901565, -0.250421, -0.352804], [0.163959, -0.952394, 0.257027],
           [-0.400374, 0.173881, 0.899704]]
        end_rotation:
          [[-0.916339, -0.081235, -0.392076], [0.004913, -0.98141, 0.191858],
           [-0.400374, 0.173881, 0.899704]]
        duration: 10
        timing: linear
  - [{type: frame, name: left hand, frame: gripper_left_base_link, gains: 3, target: current}]
  - [{type: posture, name: posture, gains: 0.5, weight: 0.0001, target: current}]
limits:
  box: {acceleration_limit: null}
  support_polygon:
    feet: {left_sole_link: [0.21, 0.13], right_sole_link: [0.21, 0.13]}
    margin: 0.02
    gain: 2
solver: {kind: sns, damping_sq: 1.0e-6}
simulation:
  rate_hz: 100
  plant: ideal
  label: talos whole body
  q0:
    reference: half_sitting
    srdf: {package: example-robot-data, path: talos_data/srdf/talos.srdf}
    on_ground: [left_sole_link, right_sole_link]
    level: true
