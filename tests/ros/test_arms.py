import shutil
from pathlib import Path

import numpy as np
import pytest

from helpers import TALOS_URDF
from pyclik.config import BUILTIN_MODEL
from pyclik.errors import ConfigError
from pyclik.robot.chain import SerialChain
from pyclik.ros.arms import build_arms, load_arms


def test_default_is_both_humanoid_arms_with_the_model_files_limits() -> None:
    arms = load_arms(None)
    assert list(arms) == ["right", "left"]
    assert arms["right"].chain.joint_names[0] == "joint1"
    assert arms["left"].chain.joint_names[0] == "joint8"
    for arm in arms.values():
        np.testing.assert_array_equal(arm.chain.lower, -2.9)
        np.testing.assert_array_equal(arm.chain.upper, 2.9)
        np.testing.assert_array_equal(arm.chain.velocity_limits, 2.0)
        # The hard-limit solver, position before orientation, by default.
        assert arm.solver == "sns"
        assert arm.priorities == ("position", "orientation")


def test_builtin_model_is_the_arm_built_in_code_without_limits() -> None:
    arms = build_arms({"arms": {"right": {"model": {"builtin": "humanoid"}}}})
    assert np.isinf(arms["right"].chain.upper).all()
    assert np.isinf(arms["right"].chain.velocity_limits).all()


def test_sections_are_those_of_a_simulation_file(tmp_path: Path) -> None:
    (tmp_path / "robot.yaml").write_text(BUILTIN_MODEL.read_text())
    path = tmp_path / "arms.yaml"
    path.write_text(
        "arms:\n"
        "  left:\n"
        "    model: {file: robot.yaml}\n"  # relative to this file; chain left_arm
        "    controller: {solver: pinv, gains: kp1}\n"
        "  right:\n"
        "    model: {limits: {joint1: [0, 0.05]}}\n"
    )
    arms = load_arms(path)
    assert list(arms) == ["left", "right"]
    assert arms["left"].chain.name == "left_arm"
    assert arms["left"].solver == "pinv"
    assert arms["left"].gains[0] == pytest.approx(0.0256)
    assert arms["right"].chain.upper[0] == 0.05
    assert arms["right"].chain.upper[1] == 2.9  # the others from the shipped model file


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (
            {"arms": {"middle": {}}},
            r"arms.yaml: arms: expected an arm of right, left \(or a model from a file or URDF\), "
            r"got 'middle'",
        ),
        ({"arm": {}}, r"arms.yaml: \(top level\): unknown key\(s\) arm"),
        ({"arms": {"right": {"controler": {}}}}, r"arms.right: unknown key\(s\) controler"),
        (
            {"arms": {"right": {"model": {"limits": {"joint9": [0, 1]}}}}},
            r"arms.yaml: arms.right: model.limits: expected a joint of right_arm \(joint1, ",
        ),
        (
            {"arms": {"left": {"controller": {"gains": "kp3"}}}},
            r"arms.yaml: arms.left: controller.gains: expected kp1, kp2",
        ),
        (
            {"arms": {"right": {"model": {"limit_margin": "auto"}}}},
            r"arms.yaml: arms.right.model.limit_margin: auto calibrates the margin on a "
            r"simulated run, which the ROS nodes do not make: expected the margin \[rad\]",
        ),
    ],
)
def test_errors_name_the_file_arm_and_key(data: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        build_arms(data, "arms.yaml")


TALOS_ARMS = """
urdf: talos.urdf
arms:
  left_arm: {model: {base: torso_2_link, tip: arm_left_7_link, velocity_limits: 1.0}}
  right_arm:
    model: {base: torso_2_link, tip: arm_right_7_link}
    controller: {solver: dls}
"""


def test_a_limit_margin_in_rad_has_the_arm_planned_inside_its_limits() -> None:
    model = {"limits": {"joint1": [0, 0.05]}, "limit_margin": 3e-5}
    (controller,) = build_arms({"arms": {"right": {"model": model}}}, "arms.yaml").values()
    assert controller.chain.lower[0] == pytest.approx(3e-5)
    assert controller.chain.upper[0] == pytest.approx(0.05 - 3e-5)


def test_arms_of_a_urdf_share_its_base_and_take_any_name(tmp_path: Path) -> None:
    shutil.copy(TALOS_URDF, tmp_path / "talos.urdf")
    path = tmp_path / "arms.yaml"
    path.write_text(TALOS_ARMS)
    arms = load_arms(path)
    assert list(arms) == ["left_arm", "right_arm"]
    left, right = arms["left_arm"].chain, arms["right_arm"].chain
    assert left.name == "left_arm"
    assert left.joint_names == tuple(f"arm_left_{k}_joint" for k in range(1, 8))
    np.testing.assert_array_equal(left.velocity_limits, np.ones(7))
    expected = SerialChain.from_urdf(TALOS_URDF, base="torso_2_link", tip="arm_right_7_link")
    np.testing.assert_array_equal(right.placements, expected.placements)
    np.testing.assert_array_equal(right.velocity_limits, expected.velocity_limits)
    assert arms["left_arm"].solver == "sns"
    assert arms["right_arm"].solver == "dls"


def test_an_arm_may_name_its_own_urdf(tmp_path: Path) -> None:
    shutil.copy(TALOS_URDF, tmp_path / "talos.urdf")
    data = {
        "arms": {
            "arm": {
                "model": {"urdf": "talos.urdf", "base": "torso_2_link", "tip": "arm_left_7_link"}
            }
        }
    }
    arms = build_arms(data, str(tmp_path / "arms.yaml"))
    assert arms["arm"].chain.dof == 7
    data["arms"]["arm"]["model"]["tip"] = "arm_left_9_link"
    with pytest.raises(ConfigError, match=r"tip link 'arm_left_9_link' is not in the URDF"):
        build_arms(data, str(tmp_path / "arms.yaml"))


def test_a_stack_file_given_as_an_arms_file_says_where_it_goes() -> None:
    stack = Path(__file__).parents[2] / "examples" / "dual_arm_box_stack.yaml"
    with pytest.raises(ConfigError, match=r"^.*dual_arm_box_stack.yaml: tasks: is a stack file's"):
        load_arms(stack)
