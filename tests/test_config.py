import shutil
from pathlib import Path

import numpy as np
import pytest

from helpers import PANDA_URDF, TALOS_URDF
from pyclik.config import BUILTIN_MODEL, build_simulation, load_model, load_simulation
from pyclik.control.objectives import JointLimitAvoidance, Manipulability
from pyclik.errors import ConfigError
from pyclik.paper import GAINS_KP1, GAINS_KP2
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import forward_kinematics
from pyclik.sim.mujoco_plant import MujocoPlant, chain_mjcf
from pyclik.sim.plants import FirstOrderServoPlant

EXAMPLES = Path(__file__).parent.parent / "examples"


def write(tmp_path: Path, text: str, name: str = "file.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(("chain", "side"), [("right_arm", "right"), ("left_arm", "left")])
def test_builtin_model_file_matches_python_builder(chain: str, side: str) -> None:
    loaded = load_model(BUILTIN_MODEL)[chain]
    built = humanoid_arm(side)  # type: ignore[arg-type]
    rng = np.random.default_rng(3)
    for q in rng.uniform(-np.pi, np.pi, (5, 7)):
        a, b = forward_kinematics(loaded, q), forward_kinematics(built, q)
        np.testing.assert_allclose(a.position, b.position, atol=1e-12)
        np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-12)
    assert loaded.joint_names == built.joint_names


def test_model_file_reads_limits_expressions_and_tool(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        """
chains:
  arm:
    convention: standard
    tool: {xyz: [0, 0, 0.1]}
    joints:
      - {a: 0.5, alpha: -pi/2, lower: -0.5*pi, upper: pi/4, velocity_limit: 2}
      - {a: 0.3}
""",
    )
    chain = load_model(path)["arm"]
    np.testing.assert_allclose(chain.lower, [-np.pi / 2, -np.inf])
    np.testing.assert_allclose(chain.upper, [np.pi / 4, np.inf])
    np.testing.assert_allclose(chain.velocity_limits, [2.0, np.inf])
    # At q = 0: x = 0.5 + 0.3 along x; alpha1 = -pi/2 turns z1 onto +y0; tool 0.1 along z2.
    pose = forward_kinematics(chain, [0.0, 0.0])
    np.testing.assert_allclose(pose.position, [0.8, 0.1, 0.0], atol=1e-12)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            "chains: {arm: {joints: [{alpha: pi/}]}}",
            "chains.arm.joints[0].alpha: expected a number",
        ),
        ("chains: {arm: {joints: [{alpah: 1}]}}", "chains.arm.joints[0]: unknown key(s) alpah"),
        ("chains: {arm: {joints: []}}", "chains.arm.joints: expected a non-empty list"),
        (
            "chains: {arm: {convention: dh, joints: [{}]}}",
            "chains.arm.convention: expected one of modified, standard",
        ),
        ("chains: {}", "chains: expected at least one chain"),
        ("chains: {arm: {joints: [{lower: 1, upper: 0}]}}", "expected lower <= upper"),
        ("chains: [1, 2]", "chains: expected a mapping, got list"),
        ("chains: {arm: {joints: [{a: 1}]\n", "line 2, column 1: malformed YAML"),
    ],
)
def test_malformed_model_files_name_file_key_and_expectation(
    tmp_path: Path, text: str, expected: str
) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_model(path)
    assert str(path) in str(info.value)
    assert expected in str(info.value)


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read the file"):
        load_model(tmp_path / "nope.yaml")


def test_simulation_defaults() -> None:
    setup = build_simulation({})
    assert setup.controller.solver == "dls"
    np.testing.assert_allclose(setup.controller.gains, GAINS_KP2)
    assert setup.controller.objectives == ()
    assert setup.rate_hz == 100.0
    assert setup.trajectory.duration == 10.0
    np.testing.assert_array_equal(setup.q0, np.zeros(7))


def test_simulation_config_builds_what_it_says(tmp_path: Path) -> None:
    setup = build_simulation(
        {
            "model": {
                "arm": "left",
                "dimensions": {"l3": 0.2, "l4": 0.186},
                "limits": {"joint8": [0, 0.05]},
            },
            "trajectory": {"path": "circle", "radius": 0.03, "timing": "quintic", "duration": 4},
            "controller": {
                "solver": "pinv",
                "gains": "kp1",
                "objectives": [
                    {"type": "manipulability", "beta": 2},
                    {"type": "joint_limits", "beta": 0.1},
                ],
            },
            "simulation": {"plant": "servo", "bandwidth": 20, "rate_hz": 50},
        }
    )
    chain = setup.controller.chain
    assert chain.name == "humanoid_left_arm"
    assert (chain.lower[0], chain.upper[0]) == (0.0, 0.05)
    assert setup.controller.solver == "pinv"
    np.testing.assert_allclose(setup.controller.gains, GAINS_KP1)
    first, second = setup.controller.objectives
    assert isinstance(first, Manipulability)
    assert first.gain == 2
    assert isinstance(second, JointLimitAvoidance)
    assert second.gain == 0.1
    assert isinstance(setup.plant, FirstOrderServoPlant)
    assert setup.plant.bandwidth == 20
    assert setup.trajectory.duration == 4
    # A circle of radius 0.03 about the left arm's default centre, starting at centre − r·ŷ.
    start = setup.trajectory.sample(0.0).position
    np.testing.assert_allclose(start, [0.386, 0.405 - 0.03, -0.244])
    # l3 + l4 = 0.386 still: the tool position at q = 0 is unchanged for the left arm.
    np.testing.assert_allclose(
        forward_kinematics(chain, np.zeros(7)).position, [0.386, 0.325, -0.244]
    )


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        (
            {"controller": {"solver": "foo"}},
            "controller: solver: expected one of pinv, dls, sns, qp; got 'foo'",
        ),
        ({"controler": {}}, "(top level): unknown key(s) controler"),
        (
            {"controller": {"solver": "sns", "tasks": ["position", "elbow"]}},
            "controller: priorities[1]: expected one of position, orientation, pose",
        ),
        ({"controller": {"tasks": "position"}}, "controller.tasks: expected a list of task"),
        (
            {"controller": {"tasks": ["position"], "task_weights": [1, 2]}},
            "controller.task_weights",
        ),
        ({"controller": {"acceleration_limit": -1}}, "acceleration_limit [rad/s²]: expected"),
        (
            {"controller": {"curvature_compensation": True}},
            "curvature_compensation: only the hard solvers",
        ),
        ({"model": {"velocity_limits": 0}}, "velocity_limits: expected positive"),
        (
            {"trajectory": {"duration": -1}},
            "trajectory.duration: duration [s]: expected a positive",
        ),
        (
            {"trajectory": {"path": "spiral"}},
            "trajectory.path: expected one of ellipse, circle, line",
        ),
        ({"controller": {"gains": [1, 2, 3]}}, "controller.gains: expected a list of 6 numbers"),
        ({"controller": {"gains": "kp9"}}, "controller.gains: expected kp1, kp2"),
        ({"controller": {"objectives": [{"type": "speed", "beta": 1}]}}, "objectives[0].type"),
        ({"controller": {"objectives": [{"type": "manipulability"}]}}, "objectives[0].beta"),
        (
            {"controller": {"objectives": [{"type": "joint_limits", "beta": 1}]}},
            "at least one joint with finite",
        ),
        (
            {"model": {"limits": {"jointX": [0, 1]}}},
            "model.limits: expected a joint of humanoid_right_arm",
        ),
        ({"model": {"arm": "middle"}}, "model.arm: expected one of right, left"),
        (
            {"trajectory": {"end_rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}},
            "end (R_f): expected a rotation",
        ),
        ({"simulation": {"q0": [0, 0]}}, "simulation.q0: expected a list of 7 numbers"),
        ({"simulation": {"rate_hz": 0}}, "simulation.rate_hz: expected a positive rate"),
        (
            {"simulation": {"plant": "servo", "bandwidth": -3}},
            "bandwidth [rad/s]: expected a positive",
        ),
        (
            {"simulation": {"plant": "servo", "physics": {"torque_limit": 5}}},
            "simulation.physics: has no effect without plant: mujoco",
        ),
        (
            {"simulation": {"plant": "mujoco", "physics": {"torque_limt": 5}}},
            "simulation.physics: unknown key(s) torque_limt",
        ),
        (
            {"simulation": {"plant": "mujoco", "physics": {"torque_limit": [1, 2]}}},
            "simulation.physics.torque_limit: expected a list of 7 numbers",
        ),
        (
            {"simulation": {"plant": "mujoco", "physics": {"mjcf": "nowhere.xml"}}},
            "simulation.physics.mjcf: expected an MJCF file",
        ),
        ([1, 2], "(top level): expected a mapping, got list"),
    ],
)
def test_bad_simulation_configs_are_named(data: object, expected: str) -> None:
    with pytest.raises(ConfigError) as info:
        build_simulation(data, "sim.yaml")
    assert str(info.value).startswith("sim.yaml: ")
    assert expected in str(info.value)


def test_mujoco_plant_takes_its_physics_settings(tmp_path: Path) -> None:
    mjcf = tmp_path / "arm.xml"
    mjcf.write_text(chain_mjcf(humanoid_arm("right")))
    config = tmp_path / "sim.yaml"
    config.write_text(
        "simulation: {plant: mujoco, bandwidth: 12, physics: {velocity_bandwidth: 150, "
        "torque_limit: [9, 9, 9, 9, 2, 2, 2], gravity_compensation: false, rate_hz: 2000, "
        "feedforward: inertia, mjcf: arm.xml}}\n"
    )
    plant = load_simulation(config).plant
    assert isinstance(plant, MujocoPlant)
    assert plant.servo.bandwidth == 12
    assert plant.servo.velocity_bandwidth == 150
    assert not plant.servo.gravity_compensation
    assert plant.servo.feedforward == "inertia"
    np.testing.assert_allclose(plant.torque_limits, [9, 9, 9, 9, 2, 2, 2])
    assert plant.timestep == pytest.approx(5e-4)


@pytest.mark.parametrize("path", ["ellipse", "circle", "line"])
def test_left_arm_defaults_to_the_mirrored_task(path: str) -> None:
    setup = build_simulation({"model": {"arm": "left"}, "trajectory": {"path": path}})
    start = forward_kinematics(setup.controller.chain, np.zeros(7)).position
    if path == "line":
        np.testing.assert_allclose(setup.trajectory.sample(0.0).position, start, atol=1e-12)
    else:  # the centre sits on the outward side of the left arm: +y
        center = setup.trajectory.path.center  # type: ignore[attr-defined]
        assert center[1] == pytest.approx(0.405)
        if path == "ellipse":
            np.testing.assert_allclose(setup.trajectory.sample(0.0).position, start, atol=1e-12)


def test_simulation_model_from_file_relative_to_config(tmp_path: Path) -> None:
    write(tmp_path, BUILTIN_MODEL.read_text(), "robot.yaml")
    config = write(tmp_path, "model: {file: robot.yaml, chain: left_arm}\n", "sim.yaml")
    assert load_simulation(config).controller.chain.name == "left_arm"
    wrong = write(tmp_path, "model: {file: robot.yaml, chain: leg}\n", "wrong.yaml")
    with pytest.raises(ConfigError, match=r"model.chain: expected one of right_arm, left_arm"):
        load_simulation(wrong)


def test_shipped_example_config_loads() -> None:
    setup = load_simulation(EXAMPLES / "paper_set2_kp2.yaml")
    assert setup.controller.chain.upper[0] == 0.05
    assert isinstance(setup.controller.objectives[0], JointLimitAvoidance)


def test_hard_solver_config() -> None:
    setup = build_simulation(
        {
            "model": {"limits": {"joint1": [0, 0.05]}, "velocity_limits": 1.0},
            "controller": {
                "solver": "sns",
                "tasks": ["position", "orientation"],
                "acceleration_limit": [50] * 7,
                "damping_threshold": 0.02,
            },
        }
    )
    controller = setup.controller
    assert controller.solver == "sns"
    assert controller.priorities == ("position", "orientation")
    assert controller.acceleration_limit is not None
    np.testing.assert_array_equal(controller.acceleration_limit, np.full(7, 50.0))
    np.testing.assert_array_equal(controller.chain.velocity_limits, np.ones(7))
    assert controller.damping_threshold == 0.02
    assert controller.curvature_compensation
    uncompensated = build_simulation(
        {"controller": {"solver": "sns", "curvature_compensation": False}}
    )
    assert not uncompensated.controller.curvature_compensation
    weighted = build_simulation(
        {
            "controller": {
                "solver": "qp",
                "tasks": ["position", "orientation"],
                "task_weights": [1e4, 1],
            }
        }
    )
    np.testing.assert_array_equal(weighted.controller.task_weights, [1e4, 1.0])


def test_model_file_chains_of_one_urdf_share_its_base(tmp_path: Path) -> None:
    # Two arms of Talos from one URDF named once, relative to the model file.
    shutil.copy(TALOS_URDF, tmp_path / "talos.urdf")
    path = write(
        tmp_path,
        """
urdf: talos.urdf
chains:
  left_arm: {base: torso_2_link, tip: arm_left_7_link}
  right_arm: {base: torso_2_link, tip: arm_right_7_link, tool: {xyz: [0, 0, -0.1]}}
""",
    )
    chains = load_model(path)
    assert list(chains) == ["left_arm", "right_arm"]
    left = SerialChain.from_urdf(TALOS_URDF, base="torso_2_link", tip="arm_left_7_link")
    assert chains["left_arm"].joint_names == left.joint_names
    np.testing.assert_array_equal(chains["left_arm"].placements, left.placements)
    np.testing.assert_array_equal(chains["left_arm"].upper, left.upper)
    right = chains["right_arm"]
    assert right.name == "right_arm"
    assert right.joint_names[0] == "arm_right_1_joint"
    np.testing.assert_allclose(right.tool[:3, 3], [0.0, 0.0, -0.1], atol=1e-15)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "chains:\n  arm: {urdf: missing.urdf, base: a, tip: b}\n",
            r"missing.urdf: cannot read the file",
        ),
        (
            "urdf: talos.urdf\nchains:\n  arm: {base: torso_2_link, tip: leg_left_6_link}\n",
            r"tip link 'leg_left_6_link' is not below base link 'torso_2_link'",
        ),
        (
            "urdf: talos.urdf\nchains:\n  arm: {base: torso_2_link}\n",
            r"chains.arm.tip: expected a string",
        ),
        (
            "urdf: talos.urdf\nchains:\n  arm: {base: torso_2_link, tip: arm_left_7_link, "
            "convention: standard}\n",
            r"chains.arm: unknown key\(s\) convention",
        ),
    ],
)
def test_bad_urdf_chains_in_a_model_file_are_named(tmp_path: Path, text: str, message: str) -> None:
    shutil.copy(TALOS_URDF, tmp_path / "talos.urdf")
    with pytest.raises(ConfigError, match=message):
        load_model(write(tmp_path, text))


def test_urdf_simulation_starts_at_the_tool_mid_limits(tmp_path: Path) -> None:
    shutil.copy(PANDA_URDF, tmp_path / "panda.urdf")
    config = write(
        tmp_path,
        "model: {urdf: panda.urdf, base: panda_link0, tip: panda_hand, velocity_limits: 1.0}\n"
        "trajectory: {path: circle}\n",
        "sim.yaml",
    )
    setup = load_simulation(config)
    chain = setup.controller.chain
    assert chain.name == "panda_hand"
    np.testing.assert_array_equal(chain.velocity_limits, np.ones(7))
    np.testing.assert_allclose(setup.q0, (chain.lower + chain.upper) / 2, rtol=1e-15)
    tool = forward_kinematics(chain, setup.q0)
    start = setup.trajectory.sample(0.0)
    np.testing.assert_allclose(start.position, tool.position, atol=1e-12)
    np.testing.assert_allclose(start.rotation, tool.rotation, atol=1e-12)
    # The circle's far side is one diameter (2 × 0.08 m) from the start, along −y.
    halfway = setup.trajectory.sample(setup.trajectory.duration / 2)
    np.testing.assert_allclose(halfway.position - tool.position, [0, -0.16, 0], atol=1e-12)
    turn = setup.trajectory.sample(setup.trajectory.duration).rotation @ tool.rotation.T
    angle = np.radians(10.0)
    rz = [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    np.testing.assert_allclose(turn, rz, atol=1e-12)


def test_limit_margin_takes_the_limits_inside_and_is_checked() -> None:
    model = {"limits": {"joint1": [0.0, 0.05]}, "limit_margin": 2e-4}
    chain = build_simulation({"model": model}).controller.chain
    np.testing.assert_allclose([chain.lower[0], chain.upper[0]], [2e-4, 0.05 - 2e-4])
    assert np.isinf(chain.lower[1])  # an unlimited joint stays so
    for margin, expected in ((-1e-4, "expected a margin >= 0"), (0.03, "leaves joint1 a range")):
        with pytest.raises(ConfigError, match=expected):
            build_simulation({"model": {**model, "limit_margin": margin}})


def test_mujoco_plant_loads_the_models_urdf_with_its_inertias(tmp_path: Path) -> None:
    shutil.copy(PANDA_URDF, tmp_path / "panda.urdf")
    config = write(
        tmp_path,
        "model: {urdf: panda.urdf, base: panda_link0, tip: panda_hand}\n"
        "simulation: {plant: mujoco, physics: {urdf: panda.urdf, torque_limit: 100}}\n",
        "sim.yaml",
    )
    plant = load_simulation(config).plant
    assert isinstance(plant, MujocoPlant)
    assert plant.model.body("panda_hand").mass[0] == pytest.approx(0.73)
    np.testing.assert_allclose(plant.torque_limits, [87.0] * 4 + [12.0] * 3)
    both = config.read_text().replace("physics: {", "physics: {mjcf: sim.yaml, ")
    with pytest.raises(ConfigError, match="expected an mjcf or a urdf, got both"):
        load_simulation(write(tmp_path, both, "both.yaml"))
