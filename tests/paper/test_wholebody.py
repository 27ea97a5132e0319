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
