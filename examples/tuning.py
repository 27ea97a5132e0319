"""Tuning: a random search for K_p, λ² and β on the paper's Set 2, no limit violation allowed.

tune() samples the gains in log space, runs every candidate in one batch, and refines
around the best; a candidate is feasible when θ1 stays in [0, 0.05] rad and every |θ̇|
stays under 1 rad/s. ``pyclik tune`` runs the same search at full size.

    python tuning.py [OUT]          # writes OUT/tuning.png
"""

import argparse
from pathlib import Path

from pyclik import ClikController, JointLimitAvoidance, humanoid_arm, tune
from pyclik.paper import GAINS_KP2, THETA1_LIMITS, ellipse_trajectory
from pyclik.plotting import plot_tuning
from pyclik.tuning import factory_from


def main() -> None:
    """Search, print the best candidates beside the paper's, save the figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=".", help="folder for the figure")
    out = Path(parser.parse_args().out)

    free = humanoid_arm("right")
    lower, upper = free.lower.copy(), free.upper.copy()
    lower[0], upper[0] = THETA1_LIMITS
    arm = free.with_limits(lower=lower, upper=upper)
    template = ClikController(
        arm, gains=GAINS_KP2, objectives=[JointLimitAvoidance.from_chain(arm, 0.005)]
    )
    result = tune(
        factory_from(template),
        ellipse_trajectory(duration=10.0),
        samples=200,
        rounds=2,
        baselines={"K_p2": (GAINS_KP2, 1e-3, 0.005)},
    )

    print(f"{len(result.candidates)} candidates; max position error [m], K_p, λ², β:")
    for row in [*result.baselines, *result.ranked()[:5]]:
        print(
            f"  {row.label:<6} {row.position_error_max:.3e}  K_p {row.gains[0]:7.3g} "
            f"{row.gains[3]:7.3g}  λ² {row.damping_sq:.3g}  β {row.beta:.3g}  "
            f"{row.limit_violation_samples} samples past θ1's limits"
        )
    out.mkdir(parents=True, exist_ok=True)
    print(f"Wrote {plot_tuning(result, out / 'tuning.png', 'Set 2 tuning')}")


if __name__ == "__main__":
    main()
