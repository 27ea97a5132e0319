"""Every example of examples/ runs as a user runs it: a process of its own, in an empty folder."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from pyclik.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# What each example must print: a result that holds, not only that it ran.
EXPECTED = {
    "quickstart": r"max position error [0-9.]+e-0[3-6] m",
    "hard_limits": r"hard: .*θ1 in \[0\.0000, 0\.0500\] rad, 0 samples past a limit",
    "urdf_waypoints": r"pyclik_arm: max position error [0-9.]+e-0[5-9] m, .* 0 samples past",
    "ik_batch": r"1000 of 1000 solved(.|\n)*inside the limits +1000 of 1000",
    "batch_simulation": r"200 runs of 10 s",
    "tuning": r"search +[0-9.]+e-0\d .* 0 samples past θ1's limits",
    "physics_twin": r"pyclik_arm on the twin: max position distance 0\.\d+ mm",
    "ros_nodes": r"finished waypoints\.yaml after .*clamp acted in 0 of",
    "view": r"Wrote .*view\.png: both arms",
    "motion_file": r"right: 2 segments over 8 s(.|\n)*left: 2 segments over 8 s",
    "dual_arm_box": r"hands' relative pose: max 0\.0\d+ mm, 0\.0\d+ mrad \(held",
    "crossing": r"without the limit: closest pair -[1-9][0-9.]* mm apart(.|\n)*with the limit: "
    r"closest pair 20\.0 mm apart; right hand [1-9][0-9.]* mm from .* 0 samples past a limit",
    "wholebody": r"right hand: max 0\.0\d\d mm from the ellipse; feet drift max \d\.\de-0[7-9] m; "
    r"CoM clearance min [1-9][0-9.]* mm; 0 samples past a limit \(tracked\)",
}

TIMEOUT = 900.0
"""Longest run of one example [s]: a cold numba cache compiles for a minute or two, on a
loaded machine longer; a warm one runs each in seconds."""


def test_every_example_is_tested() -> None:
    assert sorted(path.stem for path in EXAMPLES.glob("*.py")) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_example_runs_and_saves_its_figure(name: str, tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / f"{name}.py")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert re.search(EXPECTED[name], done.stdout), done.stdout
    figure = tmp_path / f"{name}.png"
    assert figure.stat().st_size > 10_000
    assert f"Wrote {figure.name}" in done.stdout or f"Wrote ./{figure.name}" in done.stdout


def test_examples_command_copies_them_out(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["examples"]) == 0
    copied = tmp_path / "pyclik-examples"
    shipped = sorted(p.relative_to(EXAMPLES) for p in EXAMPLES.rglob("*") if p.is_file())
    assert sorted(p.relative_to(copied) for p in copied.rglob("*") if p.is_file()) == shipped
    for path in shipped:
        assert (copied / path).read_bytes() == (EXAMPLES / path).read_bytes()
    assert "pyclik-examples" in capsys.readouterr().out
    # The copied files are what the README's commands name.
    out = tmp_path / "set2"
    argv = ["simulate", "--config", "pyclik-examples/paper_set2_kp2.yaml", "--out", str(out)]
    # Set 2's soft joint-limit avoidance lets θ1 leave its range (degraded, exit 1), as the
    # paper's claim 3 is reported.
    assert main([*argv, "--keep-going"]) == 0
    assert (out / "run.png").is_file()
    argv = ["simulate", "--path", "waypoints", "--points", "pyclik-examples/square.csv"]
    assert main([*argv, "--solver", "sns", "--out", str(out)]) == 0
    assert "Verdict: tracked" in capsys.readouterr().out


def test_examples_command_keeps_a_folder_that_is_not_empty(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "mine.txt").write_text("keep me")
    assert main(["examples", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1
    assert "is not empty" in error
    assert (tmp_path / "mine.txt").read_text() == "keep me"
