"""End to end over real DDS on the physics twin: the crossing hands kept apart by the limit."""

import re

import numpy as np
import pytest

from pyclik.limits import CollisionLimit
from pyclik.robot.configuration import Configuration
from pyclik.ros.stack_file import load_stack_file
from pyclik.sim.stack_run import joint_columns
from pyclik.sim.verdict import TRACKED_DISTANCE
from ros_e2e import MOTIONS, Launcher, run_stack_on_twin, settled, show, summary

CROSSING_STACK = MOTIONS.parent / "crossing_stack.yaml"

HANDS = ("joint7", "joint14")
"""The hands' links (their capsules' frames)."""

TWIN_DISTANCE_TOLERANCE = 2e-3
"""How far below the margin a pair may come on the twin over DDS [m]: 2 mm.

The limit acts at the measured joints each cycle; the references it commands lead them by
the servos' lag, and the twin's joints follow the references with their dynamics. Measured
on the 2-core machine with two busy processes beside it (2026-12-24, three runs): the
closest pair 0.70 to 0.95 mm below the margin at the references and 0.48 to 0.67 mm at the
measured joints, as both hands press at the margin. Arms that pass through each other
come 8 cm inside.
"""


def closest_pairs(limit: CollisionLimit, positions: np.ndarray) -> np.ndarray:
    """The least signed distance of any checked pair at each configuration [m], (K,)."""
    tree = limit.model.tree
    return np.array([np.min(limit.distances(Configuration(tree, q))) for q in positions])


def test_crossing_hands_on_the_physics_twin_keep_the_margin(
    ros: Launcher, capsys: pytest.CaptureFixture[str]
) -> None:
    stack_file = load_stack_file(CROSSING_STACK)
    tree, robot = stack_file.tree, stack_file.robot
    [limit] = [limit for limit in stack_file.stack.limits if isinstance(limit, CollisionLimit)]
    sim_hw, controller, status = run_stack_on_twin(ros, CROSSING_STACK, "crossing.yaml")
    output = controller.text()
    found = re.search(
        r"\[INFO\] .*finished crossing\.yaml after 4\.\d\d s: (\w+)((?:; task [^;]*)*); ", output
    )
    assert found, output
    sim_hw.stop()
    line = sim_hw.wait_for(r"physics over every step: (.*)", 10.0).group(1)
    extremes = re.findall(r"(joint\d+) \[(-?[\d.e-]+), (-?[\d.e-]+)\] rad", line)
    assert [joint for joint, *_ in extremes] == list(tree.joint_names)
    low, high = np.array([values for _, *values in extremes], dtype=float).T
    log = ros.folder / "runs" / "crossing_tree.csv"
    columns = log.read_text().partition("\n")[0].split(",")
    rows = np.loadtxt(log, delimiter=",", skiprows=1)
    stamps = rows[:, columns.index("time_s")]
    positions, references, _ = (
        rows[:, [columns.index(name) for name in names]] for names in joint_columns(tree)
    )
    measured, commanded = closest_pairs(limit, positions), closest_pairs(limit, references)
    numbers = summary(ros.folder, "crossing_tree")
    on_time = settled(stamps, numbers["late_states"])
    hands = {
        task: numbers["tasks"][task]["position_error_max_m"] for task in ("right_hand", "left_hand")
    }
    # Until the hands come within the influence distance of each other they track their
    # lines, judged on the cycles that came on time by the verdict's tolerance: the
    # forearms meet the torso first, which the arms' redundancy goes around (3.5 mm on the
    # twin, 2026-12-24, against 0.1 mm simulated without servos).
    hands_pair = [i for i, pair in enumerate(limit.links) if pair == HANDS]
    apart = np.array([limit.distances(Configuration(tree, q))[hands_pair].min() for q in positions])
    free = on_time & (apart > limit.influence)
    errors = rows[:, [columns.index(f"{task} position_m") for task in hands]]
    show(
        capsys,
        f"crossing on the twin over DDS: exit {status}, {found.group(1)}; closest pair "
        f"{measured.min() * 1e3:.4f} mm at the measured joints, {commanded.min() * 1e3:.4f} mm "
        f"at the references (margin {limit.margin * 1e3:g} mm; on-time cycles "
        f"{np.count_nonzero(on_time)} of {on_time.size}: {measured[on_time].min() * 1e3:.4f} "
        f"mm); hands' largest errors {hands['right_hand'] * 1e3:.1f} / "
        f"{hands['left_hand'] * 1e3:.1f} mm, {errors[free].max() * 1e3:.3f} mm before the hands "
        f"came within {limit.influence * 1e3:g} mm ({np.count_nonzero(free)} cycles); largest "
        "cycle gap "
        f"{np.max(np.diff(stamps)) * 1e3:.0f} ms",
    )
    assert np.count_nonzero(free) > 50
    worst = int(np.argmax(np.where(free[:, None], errors, 0.0).max(axis=1)))
    assert np.all(errors[free] <= TRACKED_DISTANCE), (
        f"{errors[worst].max() * 1e3:.3f} mm at t = {stamps[worst]:.3f} s, hands "
        f"{apart[worst] * 1e3:.1f} mm apart; cycle gaps over 20 ms at "
        f"{stamps[1:][np.diff(stamps) > 0.02].round(3).tolist()} s; late states "
        f"{numbers['late_states']}"
    )
    assert np.all(measured >= limit.margin - TWIN_DISTANCE_TOLERANCE)
    assert np.all(commanded >= limit.margin - TWIN_DISTANCE_TOLERANCE)
    # The hands meet 2 cm apart and stay there, short of their lines' ends: the limit held
    # them, which the verdict names, and the run passes.
    assert found.group(1) == "held", found.group(0)
    assert "held by limit 'collision'" in found.group(2)
    assert status == 0, output
    assert numbers["limit_violation_samples"] == 0
    assert numbers["velocity_violation_samples"] == 0
    assert numbers["clamp_cycles"] == 0
    assert np.all(positions >= robot.lower)
    assert np.all(positions <= robot.upper)
    assert np.all(low >= robot.lower)
    assert np.all(high <= robot.upper)
