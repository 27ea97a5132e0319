"""Tests of pyclik.tuning's Optuna studies: samplers, constraints, SQLite storage, resume."""

from __future__ import annotations

import os
import pickle
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

optuna = pytest.importorskip("optuna")

from pyclik.cli import main  # noqa: E402
from pyclik.control.controller import ClikController  # noqa: E402
from pyclik.control.objectives import JointLimitAvoidance  # noqa: E402
from pyclik.errors import InvalidInputError, StudyError  # noqa: E402
from pyclik.paper import DAMPING_SQ, GAINS_KP2, ellipse_trajectory  # noqa: E402
from pyclik.paper.humanoid import HumanoidDimensions  # noqa: E402
from pyclik.paper.runs import right_arm  # noqa: E402
from pyclik.tuning import (  # noqa: E402
    CONSTRAINTS,
    Goal,
    SearchSpace,
    StudyOptions,
    TuneResult,
    evaluate_batch,
    factory_from,
    load_study,
    tune,
)

ARM = right_arm(HumanoidDimensions(), theta1_limited=True)
TEMPLATE = ClikController(ARM, objectives=[JointLimitAvoidance.from_chain(ARM, 1.0)])
SHORT = ellipse_trajectory(duration=2.0)
SRC = Path(__file__).resolve().parents[1] / "src"


def study(options: StudyOptions, **settings: object) -> TuneResult:
    return tune(
        factory_from(TEMPLATE),
        SHORT,
        max_joint_speed=2.0,
        baselines={"K_p2": (GAINS_KP2, DAMPING_SQ, 0.005)},
        study=options,
        **settings,  # type: ignore[arg-type]
    )


def parameters(result: TuneResult) -> list[tuple[float, ...]]:
    return [(*c.gains, c.damping_sq, c.beta) for c in result.candidates]


@pytest.mark.parametrize("sampler", ["tpe", "cmaes", "nsga2"])
def test_samplers_find_feasible_candidates(sampler: str) -> None:
    result = study(StudyOptions(sampler=sampler, trials=120, batch=40))
    assert len(result.candidates) == 120
    assert [c.trial for c in result.candidates] == list(range(120))
    assert result.best is not None
    assert result.best.feasible
    assert result.best is min(result.ranked(), key=lambda c: c.position_error_max)
    for candidate in result.candidates:
        respects = (
            not candidate.diverged
            and candidate.limit_violation_samples == 0
            and candidate.max_joint_speed <= 2.0
        )
        assert candidate.feasible == respects
    assert [b.label for b in result.baselines] == ["K_p2"]


def test_constraints_reach_the_sampler(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'tune.db'}"
    result = study(StudyOptions(trials=200, batch=40, storage=url, name="tpe"))
    trials = optuna.load_study(study_name="tpe", storage=url).trials
    by_number = {c.trial: c for c in result.candidates}
    for trial in trials:
        candidate = by_number[trial.number]
        # trial.constraints is what TPE splits the trials by, infeasible ones apart.
        assert trial.constraints == dict(zip(CONSTRAINTS, candidate.constraints(2.0), strict=True))
        assert candidate.feasible == all(v <= 0 for v in trial.constraints.values())
    # The first batch is drawn at random; the sampler, told which trials were infeasible,
    # then draws feasible ones far more often.
    feasible = [sum(c.feasible for c in result.candidates[i : i + 40]) for i in (0, 160)]
    assert feasible[1] >= 5 * max(feasible[0], 1)


def test_tpe_draws_a_third_at_random_then_learns_every_20_trials() -> None:
    done: list[int] = []
    study(StudyOptions(trials=150, batch=40), progress=lambda n, _: done.append(n))
    # The random startup (50 trials) in batches of 40, the last cut where it ends.
    assert done == [40, 50, 70, 90, 110, 130, 150]


def test_a_seed_gives_the_same_study() -> None:
    options = StudyOptions(trials=60, batch=20)
    first, second = study(options, seed=3), study(options, seed=3)
    assert parameters(first) == parameters(second)
    assert parameters(study(options, seed=4)) != parameters(first)


def test_a_resumed_study_is_the_unbroken_one(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'tune.db'}"
    unbroken = study(StudyOptions(sampler="cmaes", trials=80, batch=20))
    study(StudyOptions(sampler="cmaes", trials=40, batch=20, storage=url, name="s"))
    resumed = study(
        StudyOptions(sampler="cmaes", trials=80, batch=20, storage=url, name="s", resume=True)
    )
    assert parameters(resumed) == parameters(unbroken)
    assert [c.trial for c in resumed.candidates] == list(range(80))


def test_multi_objective_front_is_not_dominated(tmp_path: Path) -> None:
    result = study(StudyOptions(trials=120, batch=40, goals=("position", "angle")))
    front = result.pareto()
    assert front
    assert result.goals == (Goal.POSITION, Goal.ANGLE)
    values = [(c.position_error_max, c.angle_error_max) for c in result.candidates if c.feasible]
    for candidate in front:
        mine = (candidate.position_error_max, candidate.angle_error_max)
        assert not any(
            other[0] <= mine[0] and other[1] <= mine[1] and other != mine for other in values
        )
    outside = [c for c in result.candidates if c.feasible and c not in front]
    assert outside, "every feasible candidate on the front: the test checks nothing"
    for candidate in outside:
        mine = (candidate.position_error_max, candidate.angle_error_max)
        assert any(p.position_error_max <= mine[0] and p.angle_error_max <= mine[1] for p in front)


def test_cli_multi_objective_writes_the_front(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    arguments = ["tune", "--trials", "80", "--batch", "40", "--max-joint-speed", "3"]
    assert main([*arguments, "--objectives", "position,joint_speed", "--out", str(out)]) == 0
    assert (out / "pareto.png").stat().st_size > 10_000
    front = (out / "pareto.csv").read_text().splitlines()
    assert front[0].startswith("label,gains,")
    assert f"Pareto front: {len(front) - 1} candidates over position, joint_speed" in (
        capsys.readouterr().out
    )
    assert len(front) >= 2


def test_study_in_sqlite_then_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    url = f"sqlite:///{tmp_path / 'tune.db'}"
    arguments = ["--storage", url, "--study", "set2", "--trials", "40", "--batch", "20"]
    assert main(["tune", *arguments, "--out", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert f"optuna-dashboard {url}" in out
    assert main(["tune", "--report", "set2", "--storage", url, "--out", str(tmp_path / "r")]) == 0
    assert "Study 'set2' in" in capsys.readouterr().out
    for name in ("tune.csv", "tune.png"):
        assert (tmp_path / "r" / name).exists()
    assert (tmp_path / "r" / "tune.csv").read_text() == (tmp_path / "run" / "tune.csv").read_text()
    stored = load_study(url, "set2")
    assert stored.task == "Set 2 tuning"
    assert len(stored.result.candidates) == 40
    assert [b.label for b in stored.result.baselines] == ["K_p1", "K_p2"]


def complete_trials(database: Path) -> list[int]:
    """Numbers of the COMPLETE trials, read by sqlite3 while another process may write."""
    if not database.exists():
        return []
    try:
        with sqlite3.connect(database, timeout=30) as connection:
            rows = connection.execute(
                "SELECT number FROM trials WHERE state = 'COMPLETE' ORDER BY number"
            ).fetchall()
    except sqlite3.OperationalError:  # the tables are not created yet
        return []
    return [number for (number,) in rows]


@pytest.fixture
def tune_process(tmp_path: Path) -> Iterator[list[subprocess.Popen[bytes]]]:
    processes: list[subprocess.Popen[bytes]] = []
    yield processes
    for process in processes:
        if process.poll() is None:
            process.kill()
        process.wait(timeout=60)


def test_killed_study_resumes_without_losing_or_repeating_trials(
    tmp_path: Path, tune_process: list[subprocess.Popen[bytes]]
) -> None:
    database = tmp_path / "tune.db"
    url = f"sqlite:///{database}"
    arguments = ["--storage", url, "--study", "s", "--batch", "20", "--trials", "2000"]
    environment = {**os.environ, "PYTHONPATH": str(SRC)}
    process = subprocess.Popen(
        [sys.executable, "-m", "pyclik", "tune", *arguments, "--out", str(tmp_path / "a")],
        env=environment,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    tune_process.append(process)
    deadline = time.monotonic() + 600
    while len(complete_trials(database)) < 60:
        assert process.poll() is None, process.stderr.read().decode() if process.stderr else ""
        assert time.monotonic() < deadline, "the study told no 3 batches in 10 minutes"
        time.sleep(0.2)
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=60)
    before = complete_trials(database)
    assert before == list(range(len(before)))
    assert 60 <= len(before) < 2000

    budget = len(before) + 40
    resumed = ["--storage", url, "--study", "s", "--batch", "20", "--trials", str(budget)]
    assert main(["tune", *resumed, "--resume", "--out", str(tmp_path / "b")]) == 0
    after = optuna.load_study(study_name="s", storage=url).trials
    complete = [t for t in after if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(complete) == budget
    assert [t.number for t in complete][: len(before)] == before
    drawn = [tuple(t.params.values()) for t in complete]
    assert len(set(drawn)) == len(drawn)


def test_evaluate_batch_pickles_and_gives_the_same_candidates() -> None:
    arguments = (
        factory_from(TEMPLATE),
        SHORT,
        None,
        None,
        100.0,
        [(np.full(6, k), 1e-3, 0.01) for k in (1.0, 5.0, 20.0)],
        2.0,
    )
    here = evaluate_batch(*arguments)
    there = evaluate_batch(*pickle.loads(pickle.dumps(arguments)))
    assert here == there
    assert [c.gains[0] for c in here] == [1.0, 5.0, 20.0]


def test_stored_study_differing_from_the_request_is_refused(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'tune.db'}"
    study(StudyOptions(trials=20, batch=20, storage=url, name="s"))
    again = StudyOptions(trials=40, batch=20, storage=url, name="s", resume=True)
    with pytest.raises(StudyError, match="was run with space"):
        study(again, space=SearchSpace(beta=(1e-2, 1.0)))
    with pytest.raises(StudyError, match="was run with goals"):
        study(
            StudyOptions(trials=40, batch=20, storage=url, name="s", resume=True, goals=("angle",))
        )
    with pytest.raises(StudyError, match="was run with max_joint_speed"):
        tune(factory_from(TEMPLATE), SHORT, max_joint_speed=3.0, study=again)
    with pytest.raises(StudyError, match="exists: resume it"):
        study(StudyOptions(trials=40, batch=20, storage=url, name="s"))
    with pytest.raises(StudyError, match="no study 'other' to resume"):
        study(StudyOptions(trials=40, batch=20, storage=url, name="other", resume=True))
    with pytest.raises(StudyError, match="no study 'other'"):
        load_study(url, "other")


def test_bad_study_settings_are_refused() -> None:
    with pytest.raises(InvalidInputError, match="CMA-ES is single-objective"):
        study(StudyOptions(sampler="cmaes", goals=("position", "angle")))
    with pytest.raises(InvalidInputError, match="sampler"):
        study(StudyOptions(sampler="grid"))
    with pytest.raises(InvalidInputError, match="goal"):
        study(StudyOptions(goals=("speed",)))
    with pytest.raises(InvalidInputError, match="trials"):
        study(StudyOptions(trials=0))
    with pytest.raises(InvalidInputError, match="resume needs the storage"):
        study(StudyOptions(resume=True))


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (
            ["--storage", "sqlite:////nonexistent-folder/tune.db", "--study", "s"],
            "pyclik: error: storage sqlite:////nonexistent-folder/tune.db: cannot open it: "
            "unable to open database file",
        ),
        (["--storage", "nonsense://x", "--study", "s"], "storage nonsense://x: cannot open it"),
        (["--storage", "sqlite:///x.db"], "expected --study NAME"),
        (["--sampler", "random", "--trials", "5"], "--trials: an option of Optuna's samplers"),
        (["--objectives", "position,angle", "--sampler", "cmaes"], "CMA-ES is single-objective"),
        (["--report", "s"], "--report: expected --storage URL"),
    ],
    ids=["unopenable", "bad-url", "no-study", "random", "cmaes-multi", "report-no-storage"],
)
def test_cli_bad_study_input_is_one_line(
    arguments: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["tune", *arguments, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1


def test_locked_storage_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    database = tmp_path / "tune.db"
    url = f"sqlite:///{database}"
    study(StudyOptions(trials=20, batch=20, storage=url, name="s"))
    holder = sqlite3.connect(database, isolation_level=None)
    holder.execute("BEGIN EXCLUSIVE")
    try:
        arguments = ["--storage", url, "--study", "t", "--trials", "20"]
        assert main(["tune", *arguments, "--out", str(tmp_path / "out")]) == 2
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    err = capsys.readouterr().err
    assert err.startswith(f"pyclik: error: storage {url}: ")
    assert "database is locked" in err
    assert err.count("\n") == 1


def without_optuna(*arguments: str) -> subprocess.CompletedProcess[str]:
    """``pyclik tune`` in a process where ``import optuna`` fails, as without the extra."""
    code = (
        "import sys; sys.modules['optuna'] = None; from pyclik.cli import main; "
        f"sys.exit(main(['tune', *{list(arguments)!r}]))"
    )
    return subprocess.run(
        [sys.executable, "-c", code],
        env={**os.environ, "PYTHONPATH": str(SRC)},
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )


def test_without_optuna_the_random_search_runs(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run = without_optuna("--samples", "10", "--rounds", "1", "--out", str(out))
    assert run.returncode == 0, run.stderr
    assert "10 candidates in" in run.stdout
    assert "(random search)" in run.stdout
    assert len((out / "tune.csv").read_text().splitlines()) == 1 + 2 + 10


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--sampler", "tpe"], "--sampler tpe needs Optuna, which is not installed"),
        (["--storage", "sqlite:///t.db", "--study", "s"], "--storage needs Optuna"),
        (["--report", "s", "--storage", "sqlite:///t.db"], "need optuna and cmaes"),
    ],
    ids=["sampler", "storage", "report"],
)
def test_without_optuna_its_options_name_the_extra(
    arguments: list[str], message: str, tmp_path: Path
) -> None:
    run = without_optuna(*arguments, "--out", str(tmp_path / "out"))
    assert run.returncode == 2
    assert message in run.stderr
    assert "pip install 'pyclik[tune]'" in run.stderr
    assert run.stderr.count("\n") == 1
    assert not (tmp_path / "t.db").exists()


def test_a_hard_limit_controller_is_tuned_inside_its_box() -> None:
    arm = ARM.with_limits(velocity_limits=np.full(7, 1.0))
    hard = ClikController(arm, solver="sns", objectives=[JointLimitAvoidance.from_chain(arm, 1.0)])
    result = tune(
        factory_from(hard), SHORT, max_joint_speed=1.0, study=StudyOptions(trials=40, batch=20)
    )
    assert len(result.candidates) == 40
    # SNS keeps θ̇ in the box of the position and velocity limits, whatever the gains.
    assert all(c.limit_violation_samples == 0 for c in result.candidates if not c.diverged)
    assert all(c.max_joint_speed <= 1.0 + 1e-9 for c in result.candidates if not c.diverged)
    assert result.best is not None
