"""Tests of pyclik.sim.stream: a run in chunks equals the compiled simulate, file and metrics."""

from __future__ import annotations

import shutil
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from pyclik.control.controller import ClikController
from pyclik.control.objectives import JointLimitAvoidance, Manipulability
from pyclik.errors import InvalidInputError
from pyclik.paper import ellipse_trajectory
from pyclik.paper.humanoid import humanoid_arm
from pyclik.sim import stream
from pyclik.sim.batch import simulate_batch
from pyclik.sim.plants import FirstOrderServoPlant, IdealPlant, Plant
from pyclik.sim.runlog import read_run_csv
from pyclik.sim.simulation import simulate
from pyclik.sim.stream import simulate_to_csv
from pyclik.trajectory.sampling import CSV_BYTES_PER_VALUE, memory_budget, series_bytes

ARM = humanoid_arm("right")
ELLIPSE = ellipse_trajectory(duration=2.0)
CASES: dict[str, tuple[ClikController, Plant]] = {
    "dls_manipulability": (ClikController(ARM, objectives=[Manipulability(10.0)]), IdealPlant()),
    "pinv_servo": (ClikController(ARM, solver="pinv"), FirstOrderServoPlant(30.0)),
    "dls_joint_limits": (
        ClikController(ARM, objectives=[JointLimitAvoidance(np.zeros(7), np.full(7, 0.5), 0.5)]),
        IdealPlant(),
    ),
    "sns_slow": (
        ClikController(ARM.with_limits(velocity_limits=[0.3] * 7), solver="sns"),
        IdealPlant(),
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_run_in_chunks_equals_the_compiled_simulate(case: str, tmp_path: Path) -> None:
    controller, plant = CASES[case]
    expected = simulate_batch([controller], ELLIPSE, plants=plant, record=True).run(0)
    expected.write_csv(tmp_path / "expected.csv")
    done: list[int] = []
    # 57 steps a chunk: chunks end mid-tenth and the last one is short.
    run = simulate_to_csv(
        controller,
        ELLIPSE,
        tmp_path / "streamed.csv",
        plant=plant,
        chunk_steps=57,
        progress=lambda steps, total: done.append(steps),
    )
    assert done[-1] == run.samples == expected.time.shape[0]
    streamed_file = (tmp_path / "streamed.csv").read_text().splitlines()
    expected_file = (tmp_path / "expected.csv").read_text().splitlines()
    assert streamed_file[0] == expected_file[0]
    np.testing.assert_allclose(
        np.loadtxt(streamed_file[1:], delimiter=","),
        np.loadtxt(expected_file[1:], delimiter=","),
        rtol=0,
        atol=1e-12,
    )
    for name, value in expected.metrics().to_dict().items():
        assert getattr(run.metrics, name) == pytest.approx(value, rel=1e-12, abs=1e-12), name
    assert run.verdict == expected.verdict()
    assert run.stride == 1
    np.testing.assert_array_equal(run.preview.joint_positions, expected.joint_positions)


def test_a_long_run_keeps_one_sample_in_stride_for_the_figure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(stream, "FIGURE_SAMPLES", 40)
    controller, plant = CASES["dls_manipulability"]
    expected = simulate_batch([controller], ELLIPSE, plants=plant, record=True).run(0)
    run = simulate_to_csv(controller, ELLIPSE, tmp_path / "run.csv", chunk_steps=33)
    assert run.stride == 6  # 201 samples, at most 40 kept
    np.testing.assert_array_equal(run.preview.time, expected.time[::6])
    np.testing.assert_allclose(
        run.preview.joint_positions, expected.joint_positions[::6], atol=1e-12
    )


def test_memory_does_not_grow_with_the_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(stream, "FIGURE_SAMPLES", 20)
    controller = ClikController(ARM)
    hold = ellipse_trajectory(duration=1.0)  # past T the target holds its end pose

    def peak(duration: float) -> int:
        tracemalloc.start()
        simulate_to_csv(controller, hold, tmp_path / "run.csv", duration=duration, chunk_steps=100)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return peak

    peak(1.0)  # the first call loads the compiled kernels
    short, long = peak(5.0), peak(40.0)
    # 8x the samples: a run that kept its chunks would need about 8x the memory.
    assert long < 1.5 * short, (short, long)


class _StoppedError(Exception):
    """Ends a run from its progress callback, as Ctrl-C would."""


def test_a_run_too_long_for_memory_whole_still_runs_streamed(tmp_path: Path) -> None:
    # Twice the samples the memory could hold whole, one chunk at a time.
    held = 4 * series_bytes(ARM.dof, 0)
    samples = 2 * memory_budget() // held
    csv_bytes = samples * (18 + 3 * ARM.dof) * CSV_BYTES_PER_VALUE
    if csv_bytes > shutil.disk_usage(tmp_path).free:
        pytest.skip(f"the run's CSV ({csv_bytes / 1e9:.0f} GB) would not fit this disk")
    done: list[tuple[int, int]] = []

    def stop_after_the_first_chunk(steps: int, total: int) -> None:
        done.append((steps, total))
        raise _StoppedError

    path = tmp_path / "run.csv"
    with pytest.raises(_StoppedError):
        simulate_to_csv(
            ClikController(ARM),
            ELLIPSE,
            path,
            duration=samples / 100.0,
            chunk_steps=100,
            progress=stop_after_the_first_chunk,
        )
    assert done == [(100, samples + 1)]
    rows = path.read_text().splitlines()
    assert len(rows) == 101
    assert float(rows[-1].split(",")[0]) == pytest.approx(0.99)


def test_a_run_whose_csv_the_disk_cannot_hold_is_refused_before_a_step(tmp_path: Path) -> None:
    # 10^14 samples: about 80 PB of CSV.
    with pytest.raises(
        InvalidInputError, match=r"run: would write 78 PB of CSV, on a disk with .* free"
    ):
        simulate_to_csv(ClikController(ARM), ELLIPSE, tmp_path / "run.csv", duration=1e12)
    assert not (tmp_path / "run.csv").exists()


def test_a_chunk_beyond_memory_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match=r"run: a chunk of the run: 1,000,000,000,001 "):
        simulate_to_csv(
            ClikController(ARM), ELLIPSE, tmp_path / "x.csv", duration=1e10, chunk_steps=10**15
        )


def test_the_streamed_qp_is_the_reference_qp(tmp_path: Path) -> None:
    # The compiled QP kernel against daqp, through ClikController.step, over a run.
    controller = ClikController(ARM, solver="qp", priorities=("position", "orientation"))
    simulate_to_csv(controller, ELLIPSE, tmp_path / "x.csv", chunk_steps=300)
    expected = simulate(controller, ELLIPSE)
    streamed = read_run_csv(tmp_path / "x.csv")
    np.testing.assert_allclose(
        streamed.joint_velocities, expected.joint_velocities, rtol=0.0, atol=1e-9
    )
