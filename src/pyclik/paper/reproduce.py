"""``pyclik reproduce``: both sets, the claims, the sweep and the tuning, in one call."""

from __future__ import annotations

import contextlib
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from numba.core import event

from pyclik.control.compiled_sns import sns_kernel
from pyclik.paper import parameters
from pyclik.paper.claims import Claim, check_claims
from pyclik.paper.dual_arm import DualArmResult, carry_box, start_compiling
from pyclik.paper.floor import FLOOR_TIMES, theta1_floor
from pyclik.paper.report import write_outputs
from pyclik.paper.runs import (
    HARD_POSITION_FIRST,
    ExperimentSettings,
    Progress,
    hard_arm,
    hard_runs,
    paper_betas,
    paper_runs,
    right_arm,
    simulate_specs,
)
from pyclik.paper.set2_tuning import set2_tuning, tuned_run
from pyclik.paper.sweep import SweepRow, claim3_sweep
from pyclik.paper.tradeoff import (
    TRADEOFF_RUNS,
    TRADEOFF_SEED,
    TUNED_LABEL,
    WEIGHT_RATIOS,
    TradeoffFloor,
    tradeoff_floor,
)
from pyclik.sim.simulation import SimulationResult
from pyclik.tuning import TuneResult


@dataclass(frozen=True, eq=False)
class Reproduction:
    """All runs and conclusions of a reproduction.

    Attributes:
        settings: The settings used.
        betas: β of each objective, by objective name.
        runs: Each run by key (``set1_pinv``, ``set1_dls``, ``set2_kp1_without`` …, then
            the hard-limit runs of :func:`hard_runs`).
        claims: The paper's claims, checked.
        sweep: The claim-3 sensitivity sweep.
        tuning: K_p, λ² and β searched on Set 2, None if skipped.
        theta1_floor: :func:`theta1_floor` of the K_p2 run at :data:`FLOOR_TIMES`, which
            explains the tuning's verdict; empty if the tuning was skipped.
        wall_time: Time to compute everything [s].
        tradeoff: The trade-off floor of Set 2 (:func:`tradeoff_floor`, seeded from
            :data:`TRADEOFF_SEED`), None if skipped.
        tradeoff_methods: ``(label, run)`` of each method placed against the floor:
            :data:`TRADEOFF_RUNS` that ran (the QP needs daqp), then the tuned soft run;
            empty if the floor was skipped.
        dual_arm: The dual-arm task, both arms carrying a box
            (:func:`~pyclik.paper.dual_arm.carry_box`), None if skipped.
    """

    settings: ExperimentSettings
    betas: dict[str, float]
    runs: dict[str, SimulationResult]
    claims: list[Claim]
    sweep: list[SweepRow]
    tuning: TuneResult | None
    theta1_floor: list[tuple[float, float]]
    wall_time: float
    tradeoff: TradeoffFloor | None = None
    tradeoff_methods: list[tuple[str, SimulationResult]] = field(default_factory=list)
    dual_arm: DualArmResult | None = None


def reproduce(
    out_dir: Path,
    settings: ExperimentSettings | None = None,
    progress: Progress | None = None,
    *,
    sweep: bool = True,
    tuning: bool = True,
    floor: bool = True,
    animation: bool = True,
    dual_arm: bool = True,
) -> Reproduction:
    """Run both sets, check the claims, and write figures, ``metrics.json`` and ``report.md``.

    Files written to ``out_dir``: ``fig4_set1.png``, ``fig5_set2_kp1.png``,
    ``fig6_set2_kp2.png``, ``metrics.json``, ``report.md``, one CSV time series per run
    under ``runs/``, with ``floor`` ``tradeoff.png`` and, with ``animation``,
    :data:`ANIMATION_FILE`.

    Args:
        out_dir: Output folder, created if missing.
        settings: Default :class:`ExperimentSettings`.
        progress: Called with a line of text before each batch of runs.
        sweep: Also run the claim-3 sensitivity sweep.
        tuning: Also tune K_p, λ² and β on Set 2 (:func:`set2_tuning`); writes ``tune.png``
            and ``tune.csv``.
        floor: Also compute Set 2's trade-off floor (:func:`tradeoff_floor`, about a
            second) and place the soft runs against it.
        animation: Also write ``set2_soft_vs_hard.gif`` (:func:`write_set2_animation`).
        dual_arm: Also run the dual-arm task (:mod:`pyclik.paper.dual_arm`, about a
            second); writes ``dual_arm_box.png``.
    """
    settings = settings or ExperimentSettings()
    report = progress or (lambda _: None)
    started = time.perf_counter()
    trajectory = parameters.ellipse_trajectory(settings.duration, settings.timing)
    betas = paper_betas(settings)
    specs = [*paper_runs(settings, betas), *hard_runs(settings)]
    report(f"Set 1 and Set 2, soft and hard limits: {len(specs)} runs")
    dual_arm_kernels = _CompileBeside(sns_kernel)
    listening = event.install_listener("numba:compile", dual_arm_kernels)
    with listening if dual_arm else contextlib.nullcontext():
        runs = simulate_specs(specs, trajectory, settings.rate_hz)
    claims = check_claims(runs)
    rows = claim3_sweep(settings, betas["joint_limits"], progress) if sweep else []
    tuned = None
    theta1: list[tuple[float, float]] = []
    if tuning:
        report(f"tuning Set 2: {settings.tune_samples * settings.tune_rounds} candidates")
        tuned = set2_tuning(settings, betas["joint_limits"])
        theta1 = theta1_floor(settings, runs["set2_kp2_with"], FLOOR_TIMES)
    tradeoff = None
    methods: list[tuple[str, SimulationResult]] = []
    if floor:
        samples = runs[TRADEOFF_SEED].time.size
        report(f"trade-off floor: {WEIGHT_RATIOS.size} weights × {samples} samples")
        arm = right_arm(settings.dimensions, theta1_limited=True)
        tradeoff = tradeoff_floor(arm, runs[TRADEOFF_SEED])
        methods = [(label, runs[key]) for key, label in TRADEOFF_RUNS.items() if key in runs]
        if tuned is not None and tuned.best is not None:
            methods.append((TUNED_LABEL, tuned_run(settings, tuned.best)))
    carried = None
    if dual_arm:
        report("dual-arm: both arms carrying a box")
        dual_arm_kernels.wait()
        carried = carry_box(
            settings.dimensions, settings.duration, settings.timing, settings.rate_hz
        )
    wall_time = time.perf_counter() - started
    result = Reproduction(
        settings, betas, runs, claims, rows, tuned, theta1, wall_time, tradeoff, methods, carried
    )
    write_outputs(result, out_dir)
    if animation:
        report(f"animation: {ANIMATION_FILE}")
        write_set2_animation(result, out_dir / ANIMATION_FILE)
    return result


class _CompileBeside(event.Listener):
    """Starts :func:`~pyclik.paper.dual_arm.start_compiling` once ``shared`` is compiled.

    On a fresh install the sets compile their kernels (about 40 s of one core), then the
    dual-arm run its own (10 s more, one core again: numba compiles one kernel at a time per
    process). The two share SNS's kernels (``shared`` and its callees); once this process
    has compiled them into the cache, a second process compiles the dual-arm run's other
    kernels on the other core while this one goes on with the sets', and :meth:`wait`
    waits for it before the run, which then loads them. No kernel is compiled twice, and
    the numbers are this process's; where the sets' kernels come from the cache, nothing
    starts and the run loads or compiles its own.
    """

    def __init__(self, shared: Any) -> None:
        self.shared = shared
        self.process: subprocess.Popen[bytes] | None = None

    def on_start(self, ev: event.Event) -> None:
        """Nothing: a kernel is in the cache once its compiling ends."""

    def on_end(self, ev: event.Event) -> None:
        """Start the second process when ``shared`` is compiled (from a batch's thread)."""
        if ev.data["dispatcher"] is self.shared and self.process is None:
            # No second process (no interpreter to start): this one compiles them later.
            with contextlib.suppress(OSError):
                self.process = start_compiling()

    def wait(self) -> None:
        """Wait for the second process, if it started."""
        if self.process is not None:
            self.process.wait()


ANIMATION_FILE = "set2_soft_vs_hard.gif"
"""The animation :func:`reproduce` writes: Set 2 (K_p2), soft and hard limits side by side."""


def write_set2_animation(result: Reproduction, out: Path) -> None:
    """Animate Set 2 with K_p2: DLS with joint-limit avoidance beside SNS (hard limits).

    Each arm in its own panel, θ1 ∈ [0, 0.05] rad on both, so a joint at its limit shows
    red. At 10 frames per second and 720 × 360 px, to keep ``make demo`` fast (about 3 s).
    """
    from pyclik.view.animate import animate
    from pyclik.view.scene import ArmTrack

    dims = result.settings.dimensions
    soft = ArmTrack.from_run(right_arm(dims, theta1_limited=True), result.runs["set2_kp2_with"])
    hard = ArmTrack.from_run(hard_arm(dims), result.runs[HARD_POSITION_FIRST])
    panels = [
        ("soft: DLS, joint-limit avoidance", [soft]),
        ("hard: SNS, position before orientation", [hard]),
    ]
    animate(panels, out, fps=10.0, width=720, height=360)
