import os
import re
from pathlib import Path

import numpy as np
import pytest

from pyclik.errors import ConfigError
from pyclik.paper import motion_path_defaults
from pyclik.trajectory.motion import load_motion

ROOT = Path(__file__).parent.parent
README = ROOT / "README.md"
MOTION_FORMAT = ROOT / "docs" / "formats" / "motion.md"


def python_block_after(heading: str) -> str:
    text = README.read_text()
    section = text.split(heading, 1)[1]
    match = re.search(r"```python\n(.*?)```", section, re.DOTALL)
    assert match, f"no python block after {heading!r}"
    return match.group(1)


def test_quick_start_runs_as_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    code = python_block_after("## Quick start: the paper's humanoid")
    statements = [
        line
        for line in code.splitlines()
        if line.strip() and not line.startswith(("from", "import"))
    ]
    assert len(statements) <= 10
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(README), "exec"), {"__name__": "__quickstart__"})
    printed = capsys.readouterr().out
    assert "verdict tracked" in printed
    error = float(re.search(r"max position error (\S+) m", printed).group(1))  # type: ignore[union-attr]
    assert 0.0 < error < 1e-3
    assert (tmp_path / "quickstart.png").stat().st_size > 10_000


def test_urdf_quick_start_runs_as_written_inside_the_limits(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    code = python_block_after("## Quick start: a URDF arm under hard limits")
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "__quickstart__"}
    exec(compile(code, str(README), "exec"), namespace)
    printed = capsys.readouterr().out
    assert "verdict tracked" in printed
    error = float(re.search(r"max position error (\S+) m", printed).group(1))  # type: ignore[union-attr]
    assert 0.0 < error < 1e-3
    assert (tmp_path / "panda_circle.png").stat().st_size > 10_000
    # Under hard limits: no joint left its range or its 1 rad/s at any sample.
    result = namespace["result"]
    metrics = result.metrics()  # type: ignore[attr-defined]
    assert metrics.limit_violation_samples == 0
    assert np.max(np.abs(result.joint_velocities)) <= 1.0 + 1e-9  # type: ignore[attr-defined]


def test_tree_quick_start_holds_the_grip_inside_the_limits(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = python_block_after("## Quick start: two hands, one box (tasks on a tree)")
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "__quickstart__"}
    exec(compile(code, str(README), "exec"), namespace)
    printed = capsys.readouterr().out
    assert "verdict tracked" in printed
    grip = float(re.search(r"max grip error (\S+) m", printed).group(1))  # type: ignore[union-attr]
    assert 0.0 < grip < 1e-4
    run = namespace["run"]
    velocities = run.series.velocities  # type: ignore[attr-defined]
    assert np.max(np.abs(velocities)) <= 1.0 + 1e-9


def test_readme_is_a_user_document() -> None:
    text = README.read_text()
    assert len(text.splitlines()) <= 250
    # Measurements and their history live in docs/benchmarks.md, not here.
    for pattern in (r"\b20\d\d-\d\d-\d\d\b", r"load average", r"\bissue \d+", r"#\d+\b"):
        assert not re.search(pattern, text, re.IGNORECASE), pattern
    for target in re.findall(r"\]\(((?:docs|examples)/[^)#]*)", text):
        if target.startswith("docs/"):
            assert (ROOT / target).exists(), target


def test_readme_commands_exist_in_makefile() -> None:
    makefile = (ROOT / "Makefile").read_text()
    text = README.read_text() + (ROOT / "docs" / "development.md").read_text()
    for target in ("demo", "test", "test-loaded", "docs"):
        assert f"make {target}" in text
        assert re.search(rf"^{target}:", makefile, re.MULTILINE)
    ci = (ROOT / ".ci" / "run").read_text()
    assert re.search(r"^make test$", ci, re.MULTILINE)
    assert os.access(ROOT / ".ci" / "run", os.X_OK)


def test_motion_example_and_error_are_what_pyclik_does(tmp_path: Path) -> None:
    text = MOTION_FORMAT.read_text()
    example = re.search(r"```yaml\n(.*?)```", text, re.DOTALL)
    assert example
    path = tmp_path / "motion.yaml"
    path.write_text(example.group(1))
    # The format page shows the file as the ROS node reads it: with the paper's ellipse defaults.
    trajectory = load_motion(path, defaults=motion_path_defaults()).arms["right"].build()
    assert trajectory.duration == 12.0
    np.testing.assert_allclose(trajectory.sample(12.0).position, [0.386, -0.325, -0.2])
    quoted = re.search(r"`(bad\.yaml: line 4: .*?)`", text)
    assert quoted
    bad = tmp_path / "bad.yaml"
    bad.write_text("right:\n  start: current\n  segments:\n    - path: spline\n      duration: 2\n")
    with pytest.raises(ConfigError) as error:
        load_motion(bad)
    assert str(error.value) == f"{tmp_path}/{quoted.group(1)}"
