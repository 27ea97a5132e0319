"""pyclik wholebody: the scenario with SNS and the QP against the arm alone, its report."""

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from pyclik.cli import main
from pyclik.limits import SupportPolygon
from pyclik.paper.wholebody import ARM_ALONE_MISS, SCENARIO, shrunk_polygon

DUAL_ARM = SCENARIO.parent / "dual_arm_box.yaml"


def cut_down(tmp_path: Path, seconds: float, **simulation: Any) -> Path:
    """The shipped scenario simulated for ``seconds`` only, as a file in ``tmp_path``."""
    data: dict[str, Any] = copy.deepcopy(yaml.safe_load(SCENARIO.read_text()))
    data["simulation"].update(time=seconds, **simulation)
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_the_whole_body_tracks_and_holds_where_the_arm_alone_misses(
    tmp_path: Path, capsys: Any
) -> None:
    out = tmp_path / "report"
    # By 4 s the ellipse is far out of the arm's reach (it misses from about 2.2 s on).
    assert main(["wholebody", "--config", str(cut_down(tmp_path, 4.0)), "--out", str(out)]) == 0
    tables = {"sns.csv", "qp.csv", "arm_alone.csv"}
    files = {path.name for path in out.iterdir()}
    assert files == {"report.md", "metrics.json", "wholebody.png", *tables}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["failures"] == []
    assert metrics["holds"]
    assert (metrics["velocity_dof"], metrics["levels"]) == (38, 4)
    for solver in ("sns", "qp"):
        run = metrics["runs"][solver]
        assert run["verdict"]["verdict"] == "tracked"
        assert run["hand_position_error_max_m"] < 1e-3
        assert run["feet_drift_max_m"] < 1e-6
        assert run["feet_turn_max_rad"] < 1e-5
        assert run["com_clearance_min_m"] >= 0.0
        assert run["limit_violation_samples"] == run["velocity_violation_samples"] == 0
        assert run["step_time_median_s"] > 0.0
    assert metrics["arm_alone_miss_m"] >= ARM_ALONE_MISS
    assert metrics["runs"]["arm alone"]["hand_position_error_max_m"] >= ARM_ALONE_MISS
    assert (out / "wholebody.png").stat().st_size > 20_000
    assert "| sns | tracked |" in (out / "report.md").read_text()
    assert "Verdict: the whole body holds" in capsys.readouterr().out


def test_a_scenario_the_arm_alone_follows_exits_1_with_a_verdict(
    tmp_path: Path, capsys: Any
) -> None:
    # For its first 1.5 s the ellipse is within the arm's reach: nothing needs the body.
    argv = ["wholebody", "--config", str(cut_down(tmp_path, 1.5)), "--solver", "sns"]
    assert main([*argv, "--out", str(tmp_path / "report")]) == 1
    printed = capsys.readouterr().out
    assert "Verdict: the whole body DOES NOT HOLD" in printed
    assert "the arm alone follows the ellipse within" in printed
    metrics = json.loads((tmp_path / "report" / "metrics.json").read_text())
    assert sorted(metrics["runs"]) == ["arm alone", "sns"]


def test_a_file_that_is_not_a_whole_body_is_one_line(tmp_path: Path, capsys: Any) -> None:
    argv = ["wholebody", "--config", str(DUAL_ARM), "--out", str(tmp_path / "report")]
    assert main(argv) == 2
    error = capsys.readouterr().err.strip()
    assert error == (
        f"pyclik: error: {DUAL_ARM}: expected a whole-body file: contacts in constraints, "
        "limits.support_polygon and a task named 'right hand'"
    )
    assert not (tmp_path / "report").exists()


def test_the_shrunk_polygon_is_the_polygon_moved_inward_by_its_margin() -> None:
    square = SupportPolygon([[0, 0], [0.4, 0], [0.4, 0.2], [0, 0.2]], margin=0.05)
    corners = shrunk_polygon(square)
    expected = [[0.05, 0.05], [0.35, 0.05], [0.35, 0.15], [0.05, 0.15]]
    assert sorted(map(tuple, np.round(corners, 12))) == sorted(map(tuple, expected))
    assert all(square.clearance(corner) == pytest.approx(0.0, abs=1e-12) for corner in corners)


def test_the_step_is_timed_on_the_engine_the_run_chose(tmp_path: Path) -> None:
    # auto steps the polygon's rows with numpy, and so must the timing.
    config = cut_down(tmp_path, 0.5, engine="auto")
    argv = ["wholebody", "--config", str(config), "--solver", "qp", "--out", str(tmp_path / "r")]
    assert main(argv) == 1  # half a second in, the arm alone still follows
    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert metrics["engine"] == "auto"
    assert metrics["runs"]["qp"]["step_time_median_s"] > 0.0


def test_physics_adds_the_scenario_on_the_twin_to_the_report(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "report"
    argv = ["wholebody", "--config", str(cut_down(tmp_path, 1.0)), "--solver", "sns"]
    # A second in, the arm alone still follows: exit 1 for that, not for the twin.
    assert main([*argv, "--physics", "--out", str(out)]) == 1
    assert (out / "wholebody_twin.png").stat().st_size > 20_000
    metrics = json.loads((out / "metrics.json").read_text())
    twin = metrics["twin"]
    assert twin["solver"] == "sns"
    assert twin["stance"]["stood"]
    assert twin["stance"]["smallest_com_margin_m"] > 0.05
    weight = twin["stance"]["weight_n"]
    low, high = twin["carried_range_n"]
    assert low < weight < high
    assert "first_contact_lost" not in twin
    assert not any("physics twin" in reason for reason in metrics["failures"])
    report = (out / "report.md").read_text()
    assert "## On the physics twin" in report
    assert "On the physics twin (sns, 1 s) Talos stood." in report
    assert "on the twin (sns)" in capsys.readouterr().out


def test_a_fall_on_the_twin_fails_the_scenario_and_says_why(tmp_path: Path) -> None:
    data: dict[str, Any] = copy.deepcopy(yaml.safe_load(SCENARIO.read_text()))
    data["simulation"]["time"] = 1.0
    # One period's rows, not the damper: they let the CoM run at the edge at full speed.
    data["limits"]["support_polygon"].update(margin=0.0, gain=None)
    hand = data["tasks"][0][0]
    del hand["trajectory"]
    # Far forward and down: the CoM follows the hand to the soles' front edge, and past it.
    hand.update(target={"position": [0.9, -0.4, 0.5], "rpy": [0, 1.2, 0]}, gains=1.0)
    config = tmp_path / "lean.yaml"
    config.write_text(yaml.safe_dump(data))
    out = tmp_path / "report"
    argv = ["wholebody", "--config", str(config), "--solver", "sns", "--physics"]
    assert main([*argv, "--out", str(out)]) == 1
    metrics = json.loads((out / "metrics.json").read_text())
    twin = metrics["twin"]
    assert not twin["stance"]["stood"]
    first = twin["first_contact_lost"]
    assert first["foot"] in twin["stance"]["contact_lost_s"]
    assert first["time_s"] == min(twin["stance"]["contact_lost_s"].values())
    # It tipped: the CoM had left the soles before the first foot lifted.
    assert first["com_margin_m"] < 0.0
    assert all(time <= first["time_s"] for time in first["torque_limited_s"].values())
    falls = [reason for reason in metrics["failures"] if reason.startswith("on the physics twin")]
    assert falls == [f"on the physics twin: {reason}" for reason in twin["stance"]["reasons"]]
    report = (out / "report.md").read_text()
    assert "Talos did NOT stand." in report
    assert f"- Why: foot {first['foot']!r} lost contact first, at t = {first['time_s']:.3f} s" in (
        report
    )


def test_physics_without_the_sns_run_is_one_line(tmp_path: Path, capsys: Any) -> None:
    argv = ["wholebody", "--solver", "qp", "--physics", "--out", str(tmp_path / "report")]
    assert main(argv) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("pyclik: error: --physics: the twin runs sns beside its ideal run")
    assert not (tmp_path / "report").exists()


def test_physics_on_a_file_not_on_the_ideal_plant_is_one_line(tmp_path: Path, capsys: Any) -> None:
    config = cut_down(tmp_path, 0.5, plant="mujoco")
    argv = ["wholebody", "--config", str(config), "--solver", "sns", "--physics"]
    assert main([*argv, "--out", str(tmp_path / "report")]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith(f"pyclik: error: {config}: simulation.plant: the physics twin's run")
    assert "\n" not in error
