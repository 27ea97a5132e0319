"""Validate pyclik's URDF import against Pinocchio's own URDF loader on real arms.

Usage: ``python scripts/validate_urdf.py [--configs 1000] [--seed 0]`` (needs the test
extra: yourdfpy, pin, example-robot-data). For each robot of :data:`ROBOTS`, from the URDF
that the example-robot-data wheel installs, it builds the chain with
:meth:`~pyclik.SerialChain.from_urdf` and the model with ``pinocchio.buildModelFromUrdf``,
then at seeded random configurations within the limits (``SerialChain.random_configurations``)
compares the tip pose (relative to
the base link) and the geometric Jacobian (the tip's ``LOCAL_WORLD_ALIGNED`` Jacobian,
rotated into the base link's axes), and checks the limits are the URDF's. It prints one
row per robot and exits 1 if an error exceeds :data:`TOLERANCE` or a limit differs.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path
from typing import Any

import numpy as np

from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import forward_kinematics_kernel, jacobian_kernel
from pyclik.typing import FloatArray

TOLERANCE = 1e-12
"""Largest FK error [m or rotation-matrix entry] and Jacobian error the validation accepts."""


@dataclass(frozen=True)
class Robot:
    """A robot of the validation: a URDF of example-robot-data and the chain's two links.

    Attributes:
        label: The name printed.
        urdf: The URDF's path under example-robot-data's ``robots`` folder.
        base: Base link of the chain.
        tip: Tip link of the chain.
    """

    label: str
    urdf: str
    base: str
    tip: str


ROBOTS = (
    Robot("Franka Panda", "panda_description/urdf/panda.urdf", "panda_link0", "panda_hand"),
    Robot(
        "Kinova j2s6s200",
        "kinova_description/robots/kinova.urdf",
        "base",
        "j2s6s200_end_effector",
    ),
    Robot("UR5", "ur_description/urdf/ur5_robot.urdf", "base_link", "tool0"),
    Robot(
        "Talos left arm",
        "talos_data/robots/talos_reduced.urdf",
        "torso_2_link",
        "wrist_left_ft_tool_link",
    ),
)
"""The four arms of issue 12: a 7-joint arm, one with continuous joints, a UR, a humanoid's."""


def robots_folder() -> Path:
    """The ``robots`` folder that the example-robot-data wheel installs (never downloaded)."""
    try:
        wheel = distribution("example-robot-data")
    except PackageNotFoundError as exc:
        raise SystemExit("example-robot-data is not installed: pip install -e '.[test]'") from exc
    return Path(str(wheel.locate_file("cmeel.prefix/share/example-robot-data/robots")))


@dataclass(frozen=True)
class Agreement:
    """How closely pyclik and Pinocchio agree on one robot.

    Attributes:
        fk_error: Largest difference of the tip pose's entries [m, 1] over all configurations.
        jacobian_error: Largest difference of the Jacobians' entries [m/rad, 1].
        limits_equal: Whether position and velocity limits equal Pinocchio's (the URDF's).
        configurations: How many configurations were compared.
        dof: The chain's number of joints.
    """

    fk_error: float
    jacobian_error: float
    limits_equal: bool
    configurations: int
    dof: int

    @property
    def passed(self) -> bool:
        """Both errors within :data:`TOLERANCE` and the limits equal."""
        return self.limits_equal and max(self.fk_error, self.jacobian_error) <= TOLERANCE


def pinocchio_configuration(model: Any, joints: list[Any], q: FloatArray) -> FloatArray:
    """Pinocchio's configuration vector for the chain's ``q``, other joints at neutral.

    Args:
        model: The Pinocchio model.
        joints: The model's joints of the chain, base to tip.
        q: The chain's joint positions [rad or m].
    """
    import pinocchio as pin

    q_pin: FloatArray = pin.neutral(model)
    for joint, value in zip(joints, q, strict=True):
        if joint.nq == 2:  # a continuous joint: Pinocchio stores (cos q, sin q)
            q_pin[joint.idx_q : joint.idx_q + 2] = np.cos(value), np.sin(value)
        else:
            q_pin[joint.idx_q] = value
    return q_pin


def compare(robot: Robot, configurations: int, seed: int) -> Agreement:
    """Compare pyclik's chain of ``robot`` with Pinocchio's model of the same URDF."""
    import pinocchio as pin

    path = robots_folder() / robot.urdf
    chain = SerialChain.from_urdf(path, base=robot.base, tip=robot.tip)
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    joints = [model.joints[model.getJointId(name)] for name in chain.joint_names]
    columns = [joint.idx_v for joint in joints]
    base_frame, tip_frame = model.getFrameId(robot.base), model.getFrameId(robot.tip)
    fk_error = jacobian_error = 0.0
    for q in chain.random_configurations(configurations, np.random.default_rng(seed)):
        pin.computeJointJacobians(model, data, pinocchio_configuration(model, joints, q))
        pin.updateFramePlacements(model, data)
        base = data.oMf[base_frame]
        expected_pose = (base.inverse() * data.oMf[tip_frame]).homogeneous
        aligned = pin.getFrameJacobian(model, data, tip_frame, pin.LOCAL_WORLD_ALIGNED)
        rotation = base.rotation.T
        expected_jacobian = np.vstack([rotation @ aligned[:3], rotation @ aligned[3:]])[:, columns]
        frames, pose = forward_kinematics_kernel(chain.placements, chain.kernel_axes, chain.tool, q)
        jacobian = jacobian_kernel(frames, chain.kernel_axes, pose)
        fk_error = max(fk_error, float(np.max(np.abs(pose - expected_pose))))
        jacobian_error = max(jacobian_error, float(np.max(np.abs(jacobian - expected_jacobian))))
    return Agreement(
        fk_error, jacobian_error, limits_agree(chain, model, joints), configurations, chain.dof
    )


def limits_agree(chain: SerialChain, model: Any, joints: list[Any]) -> bool:
    """Whether the chain's limits are Pinocchio's: position (±inf for continuous), speed."""
    lower, upper, speed = [], [], []
    for joint in joints:
        continuous = joint.nq == 2
        lower.append(-np.inf if continuous else model.lowerPositionLimit[joint.idx_q])
        upper.append(np.inf if continuous else model.upperPositionLimit[joint.idx_q])
        speed.append(model.velocityLimit[joint.idx_v])
    return bool(
        np.array_equal(chain.lower, lower)
        and np.array_equal(chain.upper, upper)
        and np.array_equal(chain.velocity_limits, speed)
    )


def main(argv: list[str] | None = None) -> int:
    """Print the table; 0 if every robot agrees within :data:`TOLERANCE`, else 1."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", type=int, default=1000, help="configurations per robot")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    args = parser.parse_args(argv)
    header = f"{'robot':<18}{'joints':>7}{'configs':>9}{'max FK error':>15}{'max J error':>14}"
    print(f"{header}  limits")
    ok = True
    for robot in ROBOTS:
        result = compare(robot, args.configs, args.seed)
        ok = ok and result.passed
        print(
            f"{robot.label:<18}{result.dof:>7}{result.configurations:>9,}"
            f"{result.fk_error:>15.1e}{result.jacobian_error:>14.1e}  "
            f"{'equal' if result.limits_equal else 'DIFFERENT'}"
        )
    print(f"tolerance {TOLERANCE:g}: {'all agree' if ok else 'DISAGREEMENT'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
