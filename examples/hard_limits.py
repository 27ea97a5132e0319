"""Hard limits: the paper's Set 2 with θ1 in [0, 0.05] rad, soft avoidance against SNS.

The soft method (DLS with joint-limit avoidance in the null space, the paper's) only
pushes θ1 away from its limits; the hard one (SNS: the joint-velocity box of the position
and velocity limits, position before orientation) never lets it pass them.

    python hard_limits.py [OUT]     # writes OUT/hard_limits.png
"""

import argparse
from pathlib import Path

from pyclik import ClikController, JointLimitAvoidance, humanoid_arm, simulate
from pyclik.paper import GAINS_KP2, THETA1_LIMITS, ellipse_trajectory
from pyclik.plotting import plot_limit_comparison


def main() -> None:
    """Run both methods, print their errors and limit violations, save the figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=".", help="folder for the figure")
    out = Path(parser.parse_args().out)

    free = humanoid_arm("right")
    lower, upper = free.lower.copy(), free.upper.copy()
    lower[0], upper[0] = THETA1_LIMITS
    arm = free.with_limits(lower=lower, upper=upper, velocity_limits=[1.0] * free.dof)
    trajectory = ellipse_trajectory(duration=10.0)

    soft = ClikController(
        arm, gains=GAINS_KP2, objectives=[JointLimitAvoidance.from_chain(arm, 0.005)]
    )
    hard = ClikController(
        arm, solver="sns", gains=GAINS_KP2, priorities=["position", "orientation"]
    )
    runs = soft_run, hard_run = (
        simulate(soft, trajectory, label="soft"),
        simulate(hard, trajectory, label="hard"),
    )
    for run in runs:
        m = run.metrics()
        print(
            f"{run.label}: max position error {m.position_error_max:.3e} m, "
            f"θ1 in [{run.joint_positions[:, 0].min():.4f}, {run.joint_positions[:, 0].max():.4f}]"
            f" rad, {m.limit_violation_samples} samples past a limit"
        )
    out.mkdir(parents=True, exist_ok=True)
    figure = plot_limit_comparison(soft_run, hard_run, out / "hard_limits.png", "Set 2: soft, hard")
    print(f"Wrote {figure}")


if __name__ == "__main__":
    main()
