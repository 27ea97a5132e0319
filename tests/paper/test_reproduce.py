import json
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageSequence

import pyclik
from helpers import evaluate
from pyclik import paper
from pyclik.control.objectives import JointLimitAvoidance, Manipulability
from pyclik.control.solvers import null_space_projector
from pyclik.paper.claims import POSITION_FIRST_GOAL, check_claims
from pyclik.paper.floor import FLOOR_TIMES, theta1_floor
from pyclik.paper.humanoid import HumanoidDimensions
from pyclik.paper.parameters import HARD_VELOCITY_LIMIT
from pyclik.paper.reproduce import ANIMATION_FILE, Reproduction, reproduce
from pyclik.paper.runs import (
    HARD_KEYS,
    HARD_POSITION_FIRST,
    HARD_WEIGHTED,
    ExperimentSettings,
    paper_betas,
    right_arm,
    rule_beta,
)
from pyclik.paper.sweep import claim3_sweep
from pyclik.paper.tradeoff import TRADEOFF_RUNS, TRADEOFF_SEED, WEIGHT_RATIOS
from pyclik.robot.kinematics import jacobian, thin_svd
from pyclik.sim.simulation import SimulationResult

FAST = ExperimentSettings(
    sweep_l3=(0.236,), sweep_beta_factors=(100.0,), tune_samples=40, tune_rounds=2
)


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory: pytest.TempPathFactory) -> tuple[Reproduction, Path]:
    out = tmp_path_factory.mktemp("reproduce")
    return reproduce(out, FAST), out


def test_reproduction_writes_every_file(reproduction: tuple[Reproduction, Path]) -> None:
    result, out = reproduction
    for name in ("fig4_set1.png", "fig5_set2_kp1.png", "fig6_set2_kp2.png"):
        assert (out / name).stat().st_size > 50_000, name
    for key in result.runs:
        lines = (out / "runs" / f"{key}.csv").read_text().splitlines()
        assert len(lines) == 1 + 1001
    payload = json.loads((out / "metrics.json").read_text())
    assert set(payload["runs"]) == set(result.runs)
    assert payload["pyclik_version"] == pyclik.__version__
    assert datetime.fromisoformat(payload["written_at"]).tzinfo is not None
    assert payload["settings"]["duration"] == FAST.duration
    assert [c["key"] for c in payload["claims"]] == ["1a", "1b", "1c", "2", "3", "3-hard"]
    assert len(payload["claim3_sweep"]) == 2 * 2  # one l3 × two gains × (none, β × 100)
    report = (out / "report.md").read_text()
    for claim in result.claims:
        verdict = "**holds**" if claim.holds else "**does not hold**"
        assert f"| {claim.key} | {claim.statement} | {verdict} |" in report
    for figure in ("fig4_set1.png", "fig5_set2_kp1.png", "fig6_set2_kp2.png"):
        assert f"]({figure})" in report
    # Set 2's soft and hard runs side by side, one frame every 0.1 s of the 10 s.
    with Image.open(out / ANIMATION_FILE) as animation:
        assert sum(1 for _ in ImageSequence.Iterator(animation)) == 101
        assert animation.size == (720, 360)


def test_reproduce_writes_the_floor(reproduction: tuple[Reproduction, Path]) -> None:
    result, out = reproduction
    assert result.tradeoff is not None  # on by default
    assert (out / "tradeoff.png").stat().st_size > 30_000
    payload = json.loads((out / "metrics.json").read_text())
    section = payload["tradeoff_floor"]
    assert section["seed_run"] == TRADEOFF_SEED
    assert len(section["curve"]) == WEIGHT_RATIOS.size
    assert section["exact_position_angle_error_rad"] == result.tradeoff.angle_error_max[-1]
    labels = [m["label"] for m in section["methods"]]
    assert labels == [label for label, _ in result.tradeoff_methods]
    assert labels[: len(TRADEOFF_RUNS)] == list(TRADEOFF_RUNS.values())
    tuned = result.tuning is not None and result.tuning.best is not None
    assert ("soft: tuned (pyclik tune)" in labels) == tuned
    report = (out / "report.md").read_text()
    assert "## Trade-off floor: what the joint limits allow" in report
    assert "](tradeoff.png)" in report
    for method in section["methods"]:
        assert f"| {method['label']} | {method['position_error_max_m']:.3e} |" in report


def test_metrics_json_agrees_with_the_runs(reproduction: tuple[Reproduction, Path]) -> None:
    result, out = reproduction
    payload = json.loads((out / "metrics.json").read_text())
    for key, run in result.runs.items():
        error = np.sqrt(np.mean((run.desired_positions - run.actual_positions) ** 2, axis=1))
        assert payload["runs"][key]["position_error_max"] == pytest.approx(error.max(), rel=1e-12)


def test_claim_3_verdict_follows_the_joint_trajectories(
    reproduction: tuple[Reproduction, Path],
) -> None:
    result, _ = reproduction
    runs = result.runs
    low, high = paper.THETA1_LIMITS

    def outside(run: SimulationResult) -> bool:
        theta = run.joint_positions[:, 0]
        return bool(np.any((theta < low - 1e-9) | (theta > high + 1e-9)))

    expected = all(
        not outside(runs[f"set2_{g}_with"]) and outside(runs[f"set2_{g}_without"])
        for g in ("kp1", "kp2")
    )
    claim = next(c for c in result.claims if c.key == "3")
    assert claim.holds is expected


def test_hard_runs_keep_both_limits_and_the_report_says_so(
    reproduction: tuple[Reproduction, Path],
) -> None:
    result, out = reproduction
    pytest.importorskip("daqp")
    assert HARD_WEIGHTED in result.runs
    for key in HARD_KEYS:
        run = result.runs[key]
        theta = run.joint_positions[:, 0]
        assert theta.min() >= paper.THETA1_LIMITS[0] - 1e-9, key
        assert theta.max() <= paper.THETA1_LIMITS[1] + 1e-9, key
        assert np.abs(run.joint_velocities).max() <= HARD_VELOCITY_LIMIT + 1e-9, key
        # The limit binds: θ1 reaches its upper limit, where the soft K_p2 run leaves it.
        assert theta.max() == pytest.approx(paper.THETA1_LIMITS[1], abs=1e-9), key
    soft = result.runs["set2_kp2_with"].position_error.max()
    claim = next(c for c in result.claims if c.key == "3-hard")
    expected = bool(result.runs[HARD_POSITION_FIRST].position_error.max() < soft) and bool(
        result.runs[HARD_WEIGHTED].position_error.max() < soft
    )
    assert claim.holds is expected
    payload = json.loads((out / "metrics.json").read_text())["claim3_hard"]
    keys = [row["key"] for row in payload["rows"]]
    assert keys[:2] == ["set2_kp2_without", "set2_kp2_with"]
    assert keys[-len(HARD_KEYS) :] == list(HARD_KEYS)
    assert all(row["limit_violation_samples"] == 0 for row in payload["rows"][-3:])
    goals = payload["goals"]
    assert [g["run"] for g in goals] == [HARD_POSITION_FIRST, HARD_POSITION_FIRST, HARD_WEIGHTED]
    first = result.runs[HARD_POSITION_FIRST].position_error.max()
    assert goals[0]["measured"] == pytest.approx(first, rel=1e-12)
    assert goals[0]["met"] is bool(first <= POSITION_FIRST_GOAL)
    report = (out / "report.md").read_text()
    assert "## Claim 3 with hard limits" in report
    for row in payload["rows"]:
        assert f"| {row['label']} | {row['limit_violation_samples']} |" in report


def test_claim_2_verdict_follows_the_errors(reproduction: tuple[Reproduction, Path]) -> None:
    result, _ = reproduction
    runs = result.runs
    expected = all(
        runs[f"set2_kp2_{v}"].position_error.max() < runs[f"set2_kp1_{v}"].position_error.max()
        and np.sqrt(np.mean(runs[f"set2_kp2_{v}"].position_error ** 2))
        < np.sqrt(np.mean(runs[f"set2_kp1_{v}"].position_error ** 2))
        for v in ("without", "with")
    )
    assert next(c for c in result.claims if c.key == "2").holds is expected


def test_claims_flip_when_the_runs_are_swapped(reproduction: tuple[Reproduction, Path]) -> None:
    result, _ = reproduction
    swapped = dict(result.runs)
    swapped["set1_pinv"], swapped["set1_dls"] = result.runs["set1_dls"], result.runs["set1_pinv"]
    swapped["set2_kp1_with"], swapped["set2_kp2_with"] = (
        result.runs["set2_kp2_with"],
        result.runs["set2_kp1_with"],
    )
    original = {c.key: c.holds for c in result.claims}
    flipped = {c.key: c.holds for c in check_claims(swapped)}
    assert original["1a"]
    assert not flipped["1a"]
    assert original["2"]
    assert not flipped["2"]


def test_rule_beta_sets_the_initial_secondary_speed() -> None:
    arm = right_arm(HumanoidDimensions(), theta1_limited=True)
    q0 = np.zeros(7)
    for objective in (Manipulability(1.0), JointLimitAvoidance.from_chain(arm, 1.0)):
        beta = rule_beta(objective, arm, q0, 0.1)
        _, gradient = evaluate(objective, q0, jacobian(arm, q0))
        assert beta * np.linalg.norm(gradient) == pytest.approx(0.1)
    # θ1 starts at its lower limit: |∂W/∂θ1| = 1/(θmax − θmin) = 20, so β = 0.1/20.
    assert paper_betas(ExperimentSettings())["joint_limits"] == pytest.approx(0.005)


def test_limit_avoidance_pushes_theta1_inwards() -> None:
    """The sign reading of docs/paper.md: −β∂W/∂θ keeps θ1 lower than no avoidance at all."""
    rows = claim3_sweep(ExperimentSettings(sweep_l3=(0.236,), sweep_beta_factors=(100.0,)), 0.005)
    by_key = {(row.gains, row.beta_factor): row for row in rows}
    for gains in ("K_p1", "K_p2"):
        assert by_key[(gains, 100.0)].theta1_max < by_key[(gains, 0.0)].theta1_max - 0.01
        assert by_key[(gains, 100.0)].violation_samples < by_key[(gains, 0.0)].violation_samples


def test_diverging_sweep_runs_are_reported_not_raised() -> None:
    settings = ExperimentSettings(
        sweep_l3=(0.236,), sweep_beta_factors=(1e4,), tune_samples=10, tune_rounds=1
    )
    rows = claim3_sweep(settings, 0.005)
    diverged = [row for row in rows if row.beta_factor == 1e4]
    assert diverged
    assert all(row.diverged and np.isnan(row.theta1_max) for row in diverged)
    assert not any(row.diverged for row in rows if row.beta_factor == 0.0)


def test_diverged_rows_are_written_as_valid_json(tmp_path: Path) -> None:
    settings = ExperimentSettings(
        sweep_l3=(0.236,), sweep_beta_factors=(1e4,), tune_samples=10, tune_rounds=1
    )
    reproduce(tmp_path, settings)
    text = (tmp_path / "metrics.json").read_text()
    assert "NaN" not in text
    rows = json.loads(text)["claim3_sweep"]
    diverged = [row for row in rows if row["beta_factor"] == 1e4]
    assert diverged
    assert all(row["theta1_max"] is None and row["violation_samples"] == -1 for row in diverged)
    assert "| diverged |" in (tmp_path / "report.md").read_text()


def test_theta1_has_no_null_space_share_at_q0(reproduction: tuple[Reproduction, Path]) -> None:
    """The reproduction guide's explanation of claim 3: at q0 = 0 self-motion cannot move θ1."""
    for l3 in (0.186, 0.236, 0.286):
        arm = right_arm(HumanoidDimensions(l3=l3, l4=0.386 - l3), theta1_limited=False)
        projector = null_space_projector(thin_svd(jacobian(arm, np.zeros(7))))
        assert abs(projector[0, 0]) < 1e-12
        assert np.linalg.norm(projector[0]) < 1e-12
    _, out = reproduction
    assert "zero to rounding: the self-motion cannot move θ1" in (out / "report.md").read_text()


def test_report_puts_the_tuned_gains_beside_the_paper_gains(
    reproduction: tuple[Reproduction, Path],
) -> None:
    result, out = reproduction
    assert result.tuning is not None
    assert len(result.tuning.candidates) == 80
    report = (out / "report.md").read_text()
    assert "## Set 2 tuned by `pyclik tune`" in report
    for label in ("| K_p1 |", "| K_p2 |"):
        assert label in report
    assert ("| tuned |" in report) == (result.tuning.best is not None)
    assert (out / "tune.png").stat().st_size > 10_000
    tuning = json.loads((out / "metrics.json").read_text())["set2_tuning"]
    assert tuning["candidates"] == 80
    assert [row["label"] for row in tuning["rows"]][:2] == ["K_p1", "K_p2"]
    assert [p["time_s"] for p in tuning["theta1_floor"]] == list(FLOOR_TIMES)
    assert [p["theta1_min_rad"] for p in tuning["theta1_floor"]] == [
        value for _, value in result.theta1_floor
    ]


def test_theta1_floor_shows_the_pose_needs_theta1_past_its_limit_in_mid_path(
    reproduction: tuple[Reproduction, Path],
) -> None:
    result, _ = reproduction
    floor = dict(theta1_floor(FAST, result.runs["set2_kp2_with"], (4.0, 6.0)))
    run_theta = result.runs["set2_kp2_with"].joint_positions[600, 0]
    # Early on the pose leaves room below the limit; at t = 6 s it does not.
    assert floor[4.0] < paper.THETA1_LIMITS[1]
    assert paper.THETA1_LIMITS[1] < floor[6.0] < run_theta


def test_the_dual_arm_compile_starts_once_the_shared_kernel_is_compiled() -> None:
    import numba
    from numba.core import event

    from pyclik.paper.reproduce import _CompileBeside

    # Fresh kernels, never cached: their compiling fires numba's event here.
    shared = numba.njit(lambda x: x + 1.0)
    other = numba.njit(lambda x: x * 2.0)
    beside = _CompileBeside(shared)
    with event.install_listener("numba:compile", beside):
        other(1.0)
        assert beside.process is None  # another kernel starts nothing
        shared(1.0)
        started = beside.process
        assert started is not None
        shared(1)  # a second compile of it starts no second process
        assert beside.process is started
    beside.wait()
    assert started.returncode == 0  # it compiled (or loaded) the dual-arm run's kernels
