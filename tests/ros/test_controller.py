from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import pyclik
from helpers import TALOS_URDF
from pyclik.cli import main
from pyclik.paper import R_INITIAL
from pyclik.ros.arms import build_arms, load_arms
from pyclik.ros.controller import PATH_DEFAULTS, path_defaults, quaternion_xyzw


@pytest.mark.parametrize("seed", range(20))
def test_quaternion_matches_scipy(seed: int) -> None:
    rotation = Rotation.random(random_state=seed)
    expected = rotation.as_quat()
    expected = expected if expected[3] >= 0 else -expected
    np.testing.assert_allclose(quaternion_xyzw(rotation.as_matrix()), expected, atol=1e-12)


@pytest.mark.parametrize(
    "matrix",
    [
        np.eye(3),
        R_INITIAL,
        np.diag([1.0, -1.0, -1.0]),
        np.diag([-1.0, 1.0, -1.0]),
        np.diag([-1.0, -1.0, 1.0]),
    ],
)
def test_quaternion_at_the_branches(matrix: np.ndarray) -> None:
    x, y, z, w = quaternion_xyzw(matrix)
    np.testing.assert_allclose(Rotation.from_quat([x, y, z, w]).as_matrix(), matrix, atol=1e-12)
    assert w >= 0.0


def test_paper_ellipse_defaults_go_to_the_humanoid_arms_only() -> None:
    assert path_defaults(load_arms(None)) == PATH_DEFAULTS
    model = {"urdf": str(TALOS_URDF), "base": "torso_2_link", "tip": "arm_right_7_link"}
    assert path_defaults(build_arms({"arms": {"right": {"model": model}}})) == {}


STACK_FILE = Path(__file__).parents[2] / "examples" / "dual_arm_box_stack.yaml"
MOTIONS = Path(__file__).parents[2] / "examples" / "motions"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["ros", "controller", "--stack", str(STACK_FILE), "--arms", str(STACK_FILE)],
            "parameter stack_file: drives one tree, whose joints are the commanded ones; "
            "expected it or arms_file (--arms), not both",
        ),
        (
            ["ros", "controller", "--stack", "{simulation}"],
            "{simulation}: simulation: is the simulator's (pyclik simulate --config): the "
            "controller runs at its rate_hz, the hardware answering on /joint_states is the "
            "plant, and the motion file gives the start and time; remove the section",
        ),
        (
            ["ros", "controller", "--stack", str(STACK_FILE), "--motion", "{arms_motion}"],
            "{arms_motion}: line 6: right: unknown task 'right'; expected one of the stack's "
            "tasks (box, grip)",
        ),
        (
            ["ros", "controller", "--stack", "{spaced}"],
            "{spaced}: 'the box': names the topics ~/the box/actual_pose, … of its frame; expected "
            "letters, digits and _, not starting with a digit",
        ),
    ],
    ids=["both files", "simulation section", "arm motion", "task name not a topic's"],
)
def test_a_bad_stack_run_exits_2_with_one_line(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    simulation = tmp_path / "box.yaml"
    simulation.write_text((Path(pyclik.__file__).parent / "data" / "dual_arm_box.yaml").read_text())
    spaced = tmp_path / "spaced.yaml"
    spaced.write_text(STACK_FILE.read_text().replace("name: box,", "name: the box,"))
    files = {
        "simulation": str(simulation),
        "arms_motion": str(MOTIONS / "paper_ellipse.yaml"),
        "spaced": str(spaced),
    }
    argv = [arg.format(**files) for arg in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err == f"pyclik: error: {message.format(**files)}\n"
