"""pyclik crossing: the humanoid's hands crossing, without and with the collision limit."""

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from pyclik.cli import main
from pyclik.paper.crossing import (
    HAND_TASKS,
    SCENARIO,
    CrossingReport,
    crossing_report,
)
from pyclik.robot.kinematics import Pose
from pyclik.ros.stack_file import load_stack_file
from pyclik.tasks import FrameTask
from pyclik.trajectory.motion import load_motion

DUAL_ARM = SCENARIO.parent / "dual_arm_box.yaml"

HANDS = ("joint7", "joint14")
"""The hands' links (their capsules' frames)."""


def cut_down(folder: Path, **ends: list[float]) -> Path:
    """The shipped scenario at twice the speed (2 s lines, 2.5 s run), as a file in ``folder``.

    ``ends`` moves a hand's line's end, by task name with ``_`` for spaces.
    """
    data: dict[str, Any] = copy.deepcopy(yaml.safe_load(SCENARIO.read_text()))
    for task in data["tasks"][0]:
        task["trajectory"]["duration"] = 2.0
        task["trajectory"]["end"] = ends.get(
            task["name"].replace(" ", "_"), task["trajectory"]["end"]
        )
    data["simulation"]["time"] = 2.5
    path = folder / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def short(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return cut_down(tmp_path_factory.mktemp("crossing"))


@pytest.fixture(scope="module")
def report(short: Path) -> CrossingReport:
    return crossing_report(short)


def test_with_the_limit_every_pair_keeps_the_margin_and_without_it_the_arms_pass_through(
    report: CrossingReport,
) -> None:
    margin = report.limit.margin
    assert [(entry.solver, entry.limited) for entry in report.runs] == [
        ("sns", False),
        ("sns", True),
        ("qp", False),
        ("qp", True),
    ]
    hands = report.limit.links.index(HANDS)
    for entry in report.runs:
        assert entry.distances.shape == (entry.time.shape[0], report.limit.rows)
        assert entry.time.shape[0] == entry.run.samples  # every sample measured
        closest, _, _ = entry.closest()
        if entry.limited:
            assert closest >= margin - report.tolerance
            # The hands are stopped at the margin, not short of it.
            assert np.min(entry.distances[:, hands]) < margin + 1e-4
        else:
            assert closest < 0.0
            assert report.pair(entry) == HANDS
            for task in HAND_TASKS:
                assert np.max(entry.hands[task]) < 1e-3
        summary = entry.run.summary
        assert summary.limit_violation_samples == summary.velocity_violation_samples == 0
    assert report.failures() == []


def test_the_limit_costs_the_hands_nothing_until_they_meet(report: CrossingReport) -> None:
    links = report.limit.links
    hands = links.index(HANDS)
    forearm = links.index(("joint5", "torso"))
    for entry in (entry for entry in report.runs if entry.limited):
        apart = entry.distances[:, hands] > report.limit.influence
        # The forearms come within a millimetre of the margin to the torso while the hands
        # are still apart …
        assert np.min(entry.distances[apart, forearm]) < report.limit.margin + 1e-3
        # … and the hands follow their lines around that, within a millimetre.
        for task in HAND_TASKS:
            assert np.max(entry.hands[task][apart]) < 1e-3
        # Once they meet, each ends about the distance between them short of its line.
        for task, cost in report.degradation(entry).items():
            assert cost["final_m"] > 0.1, task


def test_a_start_in_collision_is_refused_naming_the_pair_and_the_distance(
    report: CrossingReport, short: Path, tmp_path: Path, capsys: Any
) -> None:
    refusal = report.refusal
    assert refusal.pair == HANDS
    assert refusal.distance < 0.0
    assert refusal.names_the_pair
    assert "\n" not in refusal.message
    # The same start as a user's file: the command refuses it in one line, before any run.
    data = yaml.safe_load(short.read_text())
    free = report.runs[0]
    _, _, k = free.closest()
    data["simulation"]["q0"] = free.positions[k].tolist()
    crossed = tmp_path / "crossed.yaml"
    crossed.write_text(yaml.safe_dump(data))
    out = tmp_path / "report"
    assert main(["crossing", "--config", str(crossed), "--out", str(out)]) == 2
    error = capsys.readouterr().err.strip()
    assert error == (
        f"pyclik: error: {crossed}: simulation.q0: collision: links 'joint7' and 'joint14' "
        f"start {refusal.distance:.4g} m apart, closer than the margin 0.02 m"
    )
    assert not out.exists()


def test_the_command_writes_its_report_and_exits_0(
    short: Path, tmp_path: Path, capsys: Any
) -> None:
    out = tmp_path / "report"
    assert main(["crossing", "--config", str(short), "--solver", "sns", "--out", str(out)]) == 0
    files = {path.name for path in out.iterdir()}
    tables = {"sns.csv", "sns_without_limit.csv"}
    assert files == {"report.md", "metrics.json", "crossing.png", *tables}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["holds"]
    assert sorted(metrics["runs"]) == ["sns", "sns without limit"]
    limited, free = metrics["runs"]["sns"], metrics["runs"]["sns without limit"]
    goals = metrics["goals"]
    assert limited["closest_distance_m"] >= goals["closest_with_limit_min_m"]
    assert goals["distance_tolerance_m"] == pytest.approx(1e-8)  # 1e-9 / (10 1/s · 0.01 s)
    assert free["closest_distance_m"] < 0.0
    assert metrics["start_in_collision"]["names_the_pair"]
    assert metrics["degradation"]["sns"]["right hand"]["final_m"] > 0.1
    assert (out / "crossing.png").stat().st_size > 20_000
    assert "| sns without limit | tracked |" in (out / "report.md").read_text()
    assert "| sns | held |" in (out / "report.md").read_text()
    assert limited["verdict"]["verdict"] == "held"
    printed = capsys.readouterr().out
    assert "Verdict: the crossing holds" in printed
    assert "margin costs the hands (sns) at the end" in printed


def test_simulate_on_the_scenario_exits_0_with_the_hands_held_by_the_collision_limit(
    short: Path, tmp_path: Path, capsys: Any
) -> None:
    # The hands' errors grow tenfold where they meet at the margin: the collision limit
    # held them, which is what it is for, not a divergence.
    assert main(["simulate", "--config", str(short), "--out", str(tmp_path / "run")]) == 0
    printed = capsys.readouterr().out
    assert "Verdict: held" in printed
    for task in HAND_TASKS:
        assert f"task {task!r} held by limit 'collision': its position error grew" in printed
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["verdict"]["verdict"] == "held"


def test_no_plot_writes_no_figure(short: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    argv = ["crossing", "--config", str(short), "--solver", "qp", "--no-plot"]
    assert main([*argv, "--out", str(out)]) == 0
    assert {path.name for path in out.iterdir()} == {
        "report.md",
        "metrics.json",
        "qp.csv",
        "qp_without_limit.csv",
    }
    assert "crossing.png" not in (out / "report.md").read_text()


def test_lines_that_do_not_cross_fail_the_scenario(tmp_path: Path, capsys: Any) -> None:
    # Each hand forward on its own side: the arms never meet.
    apart = cut_down(tmp_path, right_hand=[0.45, -0.3, -0.1], left_hand=[0.45, 0.3, -0.1])
    argv = ["crossing", "--config", str(apart), "--solver", "sns", "--no-plot"]
    assert main([*argv, "--out", str(tmp_path / "report")]) == 1
    printed = capsys.readouterr().out
    assert "Verdict: the crossing DOES NOT HOLD" in printed
    assert "sns without limit: no pair penetrates" in printed


def test_a_file_that_is_not_a_crossing_is_one_line(tmp_path: Path, capsys: Any) -> None:
    argv = ["crossing", "--config", str(DUAL_ARM), "--out", str(tmp_path / "report")]
    assert main(argv) == 2
    assert capsys.readouterr().err.strip() == (
        f"pyclik: error: {DUAL_ARM}: expected a crossing file: collision.limit and tasks named "
        "'right hand' and 'left hand'"
    )
    assert not (tmp_path / "report").exists()


def test_the_ros_stack_and_motion_files_are_the_scenarios_stack_and_lines() -> None:
    # The ROS nodes' files split the simulation file: the stack without what the motion
    # gives (the lines, the posture's target at the start) and without the simulator's
    # section, and the motion's lines from each hand's start at q = 0 to its line's end.
    # A task's name there names its topics: right_hand for "right hand".
    examples = Path(__file__).parents[2] / "examples"
    stack = load_stack_file(examples / "crossing_stack.yaml")
    scenario: dict[str, Any] = yaml.safe_load(SCENARIO.read_text())
    shipped: dict[str, Any] = yaml.safe_load((examples / "crossing_stack.yaml").read_text())
    del scenario["simulation"]
    lines = {}
    for level in scenario["tasks"]:
        for task in level:
            task["name"] = task["name"].replace(" ", "_")
            lines[task["name"]] = task.pop("trajectory", None)
            task.pop("target", None)
    assert shipped == scenario
    motion = load_motion(examples / "motions" / "crossing.yaml", tasks=stack.motion_tasks)
    tree = stack.tree
    poses = tree.forward_kinematics(tree.neutral())[1]
    for name in (hand.replace(" ", "_") for hand in HAND_TASKS):
        [task] = [task for task in stack.stack.tasks if task.name == name]
        assert isinstance(task, FrameTask)
        start = poses[tree.frame_index(task.frame)]
        np.testing.assert_allclose(start[:3, 3], lines[name]["start"], atol=5e-4)
        trajectory = motion.arms[name].build(Pose(start[:3, 3], start[:3, :3]))
        assert trajectory.duration == lines[name]["duration"]
        halfway = trajectory.sample(trajectory.duration / 2).position
        np.testing.assert_allclose(
            halfway, (start[:3, 3] + np.array(lines[name]["end"])) / 2, atol=1e-12
        )
        np.testing.assert_allclose(
            trajectory.sample(trajectory.duration).position, lines[name]["end"], atol=1e-12
        )
