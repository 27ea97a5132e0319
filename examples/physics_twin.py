"""The physics twin: the URDF arm in MuJoCo behind its joint servos (needs pyclik[physics,urdf]).

MujocoPlant loads pyclik_arm.urdf with its masses and inertias, puts each joint behind a
cascaded servo (position loop, velocity loop, gravity compensation, torque limit) and runs
the physics at 1 kHz under the 100 Hz CLIK loop. The task is the URDF arm's default circle
at the tool, under SNS; the twin reports the torques and how far the joints went.

    python physics_twin.py [OUT]    # writes OUT/physics_twin.png
"""

import argparse
from pathlib import Path

import numpy as np

from pyclik import ClikController, SerialChain, forward_kinematics, plot_run
from pyclik.sim.mujoco_plant import CascadedServo, MujocoPlant
from pyclik.sim.twin import simulate_physics
from pyclik.trajectory.paths import EllipsePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory
from pyclik.trajectory.timing import time_scaling


def main() -> None:
    """Run the circle on the twin, print torques and tracking, save the figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=".", help="folder for the figure")
    out = Path(parser.parse_args().out)

    urdf = Path(__file__).with_name("pyclik_arm.urdf")
    arm = SerialChain.from_urdf(urdf, base="base_link", tip="tool", name="pyclik_arm")
    q0 = (arm.lower + arm.upper) / 2.0
    tool = forward_kinematics(arm, q0)
    # A 5 cm circle in the y-z plane through the tool, once in 5 s, quintic.
    center = tool.position - np.array([0.0, 0.05, 0.0])
    trajectory = PoseTrajectory(
        EllipsePath.circle(center, 0.05),
        GeodesicRotation(tool.rotation, tool.rotation),
        time_scaling("quintic", 5.0),
    )
    controller = ClikController(arm, solver="sns", priorities=["position", "orientation"])
    # The servos feed the references' velocity and M(q) q̈ forward: the arm keeps up with them.
    plant = MujocoPlant(arm, urdf=urdf, servo=CascadedServo(feedforward="inertia"))
    run = simulate_physics(controller, trajectory, plant, q0, label="twin")

    m = run.result.metrics()
    print(f"{arm.name} on the twin: max position distance {m.position_distance_max * 1e3:.3f} mm")
    print("  peak |τ| [N·m]  " + " ".join(f"{tau:5.2f}" for tau in run.peak_efforts))
    print("  limit  [N·m]    " + " ".join(f"{tau:5.1f}" for tau in run.torque_limits))
    print(f"  closest to a limit {run.limit_margin:.3f} rad")
    out.mkdir(parents=True, exist_ok=True)
    print(f"Wrote {plot_run(run.result, out / 'physics_twin.png', title='On the twin')}")


if __name__ == "__main__":
    main()
