"""Figures of simulation runs: one run, the paper's Fig. 4, 5 and 6, tuning and trade-off."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import matplotlib

matplotlib.use("Agg")  # files only: no display on CI or on a robot's computer

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from pyclik.sim.simulation import SimulationResult
from pyclik.sim.stack_run import StackRun
from pyclik.tuning import Candidate, Criterion, Goal, TuneResult
from pyclik.typing import FloatArray

_STYLES = ("-", "--", "-.", ":")


class TradeoffCurve(Protocol):
    """A floor of (max position error, max angle error), one point per weight.

    :class:`pyclik.paper.tradeoff.TradeoffFloor` is one.
    """

    @property
    def position_error_max(self) -> FloatArray:
        """Max normalised position error of each point [m], (W,), falling."""
        ...

    @property
    def angle_error_max(self) -> FloatArray:
        """Max angle error of each point [rad], (W,), rising."""
        ...


class TradeoffPoint(Protocol):
    """One method against a :class:`TradeoffCurve`.

    :class:`pyclik.paper.tradeoff.MethodDistance` is one.
    """

    @property
    def label(self) -> str:
        """The method's name."""
        ...

    @property
    def position_error_max(self) -> float:
        """Max normalised position error [m]."""
        ...

    @property
    def angle_error_max(self) -> float:
        """Max angle error [rad]."""
        ...

    @property
    def factor(self) -> float:
        """Both errors over the floor's along the diagonal of the log axes (1: on it)."""
        ...

    @property
    def inside_limits(self) -> bool:
        """Whether the run kept every joint inside its position limits."""
        ...


def _grid(title: str) -> tuple[Figure, list[Axes]]:
    figure, axes = plt.subplots(2, 3, figsize=(15, 8.5), layout="constrained")
    figure.suptitle(title)
    flat = list(axes.ravel())
    for letter, axis in zip("abcdef", flat, strict=True):
        axis.set_title(f"({letter})", loc="left", fontweight="bold")
        axis.grid(visible=True, alpha=0.3)
    return figure, flat


def _path_panel(axis: Axes, runs: Sequence[SimulationResult]) -> None:
    desired = runs[0].desired_positions
    axis.plot(desired[:, 1], desired[:, 2], "k-", linewidth=3, alpha=0.25, label="desired")
    for run, style in zip(runs, _STYLES, strict=False):
        actual = run.actual_positions
        axis.plot(actual[:, 1], actual[:, 2], style, label=run.label)
    axis.set_xlabel("y [m]")
    axis.set_ylabel("z [m]")
    axis.set_aspect("equal", adjustable="datalim")
    axis.set_title("Y–Z path: desired vs actual", fontsize="medium")
    axis.legend(fontsize="small")


def _series_panel(
    axis: Axes,
    runs: Sequence[SimulationResult],
    values: Callable[[SimulationResult], FloatArray],
    ylabel: str,
    title: str,
) -> None:
    """One line per run of a scalar time series."""
    for run, style in zip(runs, _STYLES, strict=False):
        axis.plot(run.time, values(run), style, label=run.label)
    axis.set_xlabel("t [s]")
    axis.set_ylabel(ylabel)
    axis.set_title(title, fontsize="medium")
    axis.legend(fontsize="small")


def _per_joint_panel(
    axis: Axes, run: SimulationResult, values: FloatArray, ylabel: str, title: str
) -> None:
    """One line per joint of a (K, n) time series."""
    for j, name in enumerate(run.joint_names):
        axis.plot(run.time, values[:, j], label=name)
    axis.set_xlabel("t [s]")
    axis.set_ylabel(ylabel)
    axis.set_title(title, fontsize="medium")
    axis.legend(fontsize="x-small", ncol=2)


def _position_error_panel(axis: Axes, runs: Sequence[SimulationResult]) -> None:
    _series_panel(
        axis,
        runs,
        lambda run: run.position_error * 1e3,
        "normalised position error [mm]",
        "Position error",
    )


def _manipulability_panel(axis: Axes, runs: Sequence[SimulationResult]) -> None:
    _series_panel(
        axis, runs, lambda run: run.manipulability, "w = sqrt(det(J Jᵀ))", "Manipulability"
    )


def _joints_panel(axis: Axes, run: SimulationResult) -> None:
    _per_joint_panel(axis, run, run.joint_positions, "θ [rad]", f"Joint angles: {run.label}")


def _orientation_error_panel(axis: Axes, runs: Sequence[SimulationResult]) -> None:
    for run, style in zip(runs, _STYLES, strict=False):
        (line,) = axis.plot(run.time, run.euler_error, style, label=f"{run.label}: Euler (paper)")
        axis.plot(
            run.time,
            run.angle_error,
            style,
            color=line.get_color(),
            linewidth=2.5,
            alpha=0.5,
            label=f"{run.label}: geodesic",
        )
    axis.set_yscale("symlog", linthresh=1e-4)
    axis.set_xlabel("t [s]")
    axis.set_ylabel("error [rad]")
    axis.set_title("Orientation error (thin: Euler, thick: geodesic)", fontsize="medium")
    axis.legend(fontsize="x-small")


def _joint_limit_panel(axis: Axes, runs: Sequence[SimulationResult], joint: int) -> None:
    lower, upper = runs[0].lower[joint], runs[0].upper[joint]
    axis.axhspan(lower, upper, color="tab:green", alpha=0.12, label="allowed range")
    for bound in (lower, upper):
        axis.axhline(bound, color="tab:green", linewidth=1)
    for run, style in zip(runs, _STYLES, strict=False):
        axis.plot(run.time, run.joint_positions[:, joint], style, label=run.label)
    axis.set_xlabel("t [s]")
    axis.set_ylabel(f"{runs[0].joint_names[joint]} [rad]")
    axis.set_title(
        f"{runs[0].joint_names[joint]} without and with limit avoidance", fontsize="medium"
    )
    axis.legend(fontsize="small")


def _tracking_figure(title: str, runs: Sequence[SimulationResult]) -> tuple[Figure, list[Axes]]:
    """Create the 2×3 grid and draw the panels every figure shares.

    Those are (a) path, (b) position error and (c) orientation error; (d)–(f) are the
    caller's.
    """
    figure, axes = _grid(title)
    _path_panel(axes[0], runs)
    _position_error_panel(axes[1], runs)
    _orientation_error_panel(axes[2], runs)
    return figure, axes


def _save(figure: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def plot_run(run: SimulationResult, path: Path, title: str | None = None) -> Path:
    """Six panels for one run: path, position and orientation errors, w, joints, speeds.

    Returns:
        ``path``, written as PNG.
    """
    figure, axes = _tracking_figure(title or run.label, [run])
    _manipulability_panel(axes[3], [run])
    _joints_panel(axes[4], run)
    _per_joint_panel(axes[5], run, run.joint_velocities, "θ̇ [rad/s]", "Joint velocities")
    return _save(figure, path)


def plot_solver_comparison(
    first: SimulationResult, second: SimulationResult, path: Path, title: str
) -> Path:
    """Draw the paper's Fig. 4 for two runs (pinv and DLS).

    Panels: (a) path, (b) position error, (c) orientation error, (d) manipulability,
    (e) and (f) joint angles of each run.

    Returns:
        ``path``, written as PNG.
    """
    runs = [first, second]
    figure, axes = _tracking_figure(title, runs)
    _manipulability_panel(axes[3], runs)
    _joints_panel(axes[4], first)
    _joints_panel(axes[5], second)
    return _save(figure, path)


def plot_limit_comparison(
    without: SimulationResult, with_avoidance: SimulationResult, path: Path, title: str
) -> Path:
    """Draw the paper's Fig. 5 or 6 for a run without and one with joint-limit avoidance.

    Panels: (a) path, (b) position error, (c) orientation error, (d) joint angles without
    and (e) with avoidance, (f) the first limited joint in both, with its allowed range.

    Returns:
        ``path``, written as PNG.
    """
    runs = [without, with_avoidance]
    limited = [j for j in range(len(without.joint_names)) if without.upper[j] < float("inf")]
    figure, axes = _tracking_figure(title, runs)
    _joints_panel(axes[3], without)
    _joints_panel(axes[4], with_avoidance)
    _joint_limit_panel(axes[5], runs, limited[0] if limited else 0)
    return _save(figure, path)


def plot_tuning(result: TuneResult, path: Path, title: str = "pyclik tune") -> Path:
    """Error against each searched parameter: feasible, infeasible, best and baselines.

    Returns:
        ``path``, written as PNG.
    """
    figure, axes = plt.subplots(1, 4, figsize=(17, 4.6), layout="constrained", sharey=True)
    figure.suptitle(
        f"{title}: {result.criterion.value} position error, |θ̇| ≤ {result.max_joint_speed:g} "
        "rad/s, no limit violation"
    )
    criterion = result.criterion

    def error(candidate: Candidate) -> float:
        if criterion is Criterion.MAX:
            return candidate.position_error_max
        return candidate.position_error_rms

    parameters: list[tuple[str, Callable[[Candidate], float]]] = [
        ("position gain [1/s]", lambda c: c.gains[0]),
        ("orientation gain [1/s]", lambda c: c.gains[3]),
        ("λ²", lambda c: c.damping_sq),
        ("β", lambda c: c.beta),
    ]
    finite = [c for c in result.candidates if c.limit_violation_samples >= 0]
    for axis, (name, value) in zip(axes, parameters, strict=True):
        for feasible, color, label in (
            (False, "0.7", "infeasible"),
            (True, "tab:blue", "feasible"),
        ):
            subset = [c for c in finite if c.feasible == feasible]
            axis.scatter(
                [value(c) for c in subset],
                [error(c) for c in subset],
                s=6,
                color=color,
                label=label,
            )
        if result.best is not None:
            axis.scatter(
                [value(result.best)],
                [error(result.best)],
                s=120,
                marker="*",
                color="tab:red",
                label="best feasible",
                zorder=3,
            )
        for baseline, style in zip(result.baselines, _STYLES, strict=False):
            axis.axhline(error(baseline), color="k", linestyle=style, label=baseline.label)
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_xlabel(name)
        axis.grid(visible=True, alpha=0.3)
    axes[0].set_ylabel(f"{criterion.value} position error [m]")
    axes[0].legend(loc="best", fontsize=8)
    return _save(figure, path)


def _goal_label(goal: Goal, criterion: Criterion) -> str:
    if goal is Goal.JOINT_SPEED:
        return "max |θ̇| [rad/s]"
    unit = "m" if goal is Goal.POSITION else "rad"
    return f"{criterion.value} {goal.value} error [{unit}]"


def plot_pareto(result: TuneResult, path: Path, title: str = "pyclik tune") -> Path:
    """The Pareto front of a multi-objective study, one panel per pair of goals.

    Feasible candidates in blue, the front in red, the baselines (feasible or not) as black
    markers.

    Returns:
        ``path``, written as PNG.
    """
    pairs = list(itertools.combinations(result.goals, 2))
    figure, axes = plt.subplots(
        1, len(pairs), figsize=(6.5 * len(pairs), 5.0), layout="constrained", squeeze=False
    )
    front = result.pareto()
    feasible = [c for c in result.candidates if c.feasible]
    figure.suptitle(
        f"{title}: Pareto front, {len(front)} of {len(feasible)} feasible candidates "
        f"({result.criterion.value} errors, |θ̇| ≤ {result.max_joint_speed:g} rad/s)"
    )
    criterion = result.criterion
    for axis, (x_goal, y_goal) in zip(axes[0], pairs, strict=True):

        def values(candidates: Sequence[Candidate], goal: Goal) -> list[float]:
            return [c.objective(goal, criterion) for c in candidates]

        axis.scatter(
            values(feasible, x_goal),
            values(feasible, y_goal),
            s=6,
            color="tab:blue",
            label="feasible",
        )
        ordered = sorted(front, key=lambda c: c.objective(x_goal, criterion))
        axis.plot(
            values(ordered, x_goal),
            values(ordered, y_goal),
            "o-",
            color="tab:red",
            ms=4,
            label="Pareto front",
        )
        for baseline, marker in zip(result.baselines, ("s", "D", "^", "v"), strict=False):
            axis.scatter(
                values([baseline], x_goal),
                values([baseline], y_goal),
                s=60,
                marker=marker,
                color="k",
                label=f"{baseline.label}{'' if baseline.feasible else ' (infeasible)'}",
                zorder=3,
            )
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_xlabel(_goal_label(x_goal, criterion))
        axis.set_ylabel(_goal_label(y_goal, criterion))
        axis.grid(visible=True, alpha=0.3)
        axis.legend(loc="best", fontsize=8)
    return _save(figure, path)


def plot_tradeoff(
    floor: TradeoffCurve, methods: Sequence[TradeoffPoint], path: Path, title: str
) -> Path:
    """The floor curve, log axes, and each method as a point with its distance to it.

    The region below the curve (and its flat extensions past both ends) cannot be reached
    inside the limits. Each method's point is joined by a dotted line to where it meets
    the curve when both errors shrink by its factor (a diagonal on log axes); filled
    markers kept the limits, hollow ones left them.

    Returns:
        ``path``, written as PNG.
    """
    figure, axis = plt.subplots(figsize=(9, 6.5), layout="constrained")
    keep = (floor.position_error_max > 0.0) & (floor.angle_error_max > 0.0)
    position, angle = floor.position_error_max[keep], floor.angle_error_max[keep]
    xs = [*position, *(m.position_error_max for m in methods)]
    ys = [*angle, *(m.angle_error_max for m in methods)]
    left, right = min(xs) / 3.0, max(xs) * 3.0
    bottom, top = min(ys) / 3.0, max(ys) * 3.0
    if position.size:
        # Position rising, with the flat ends: the angle of exact position to the left, a
        # drop at the position of exact orientation to the right.
        edge_x = [left, *position[::-1], position[0]]
        edge_y = [angle[-1], *angle[::-1], bottom]
        axis.fill_between(edge_x, bottom, edge_y, color="0.85", label="not reachable inside limits")
        axis.plot(edge_x, edge_y, "k-", linewidth=2, label="trade-off floor")
        axis.plot(position, angle, "ko", markersize=3)
    markers = "osD^vP*Xh"
    for index, method in enumerate(methods):
        color = f"C{index % 10}"
        marker = markers[index % len(markers)]
        axis.plot(
            [method.position_error_max],
            [method.angle_error_max],
            marker,
            markersize=9,
            color=color,
            markerfacecolor=color if method.inside_limits else "none",
            markeredgewidth=2,
            linestyle="none",
            label=f"{method.label}: ×{method.factor:.3g}"
            + ("" if method.inside_limits else " (leaves the limits)"),
        )
        if np.isfinite(method.factor):
            axis.plot(
                [method.position_error_max, method.position_error_max / method.factor],
                [method.angle_error_max, method.angle_error_max / method.factor],
                ":",
                color=color,
            )
    axis.set_xscale("log")
    axis.set_yscale("log")
    axis.set_xlim(left, right)
    axis.set_ylim(bottom, top)
    axis.set_xlabel("max normalised position error [m]")
    axis.set_ylabel("max geodesic angle error [rad]")
    axis.set_title(title)
    axis.grid(visible=True, which="both", alpha=0.3)
    axis.legend(fontsize="small", loc="lower left")
    return _save(figure, path)


@dataclass(frozen=True, eq=False)
class Overlay:
    """Another run's series drawn on one error panel of :func:`plot_stack_run`.

    Attributes:
        channel: The panel's error channel (``ErrorChannel.name``, e.g. ``box position``).
        label: The series' legend label.
        time: t [s], (K,).
        values: The error [the channel's unit], (K,).
    """

    channel: str
    label: str
    time: FloatArray
    values: FloatArray


def plot_stack_run(
    run: StackRun, path: Path, title: str | None = None, overlays: Sequence[Overlay] = ()
) -> Path:
    """One panel per task error (position and angle apart), then the joints and levels.

    The error panels are on a log scale, with the tolerance of a judged task; the joints'
    panel draws, dotted, each finite limit that a joint comes within 10 % of its range of
    (a joint held at its bound shows against it); the last panel is each level's SNS scale
    (for the other solvers, its residual). ``overlays`` draw other runs' errors beside.

    Returns:
        ``path``, written as PNG.
    """
    layout, series = run.layout, run.series
    panels = len(layout.channels) + 2
    columns = min(3, panels)
    rows = math.ceil(panels / columns)
    figure, grid = plt.subplots(
        rows, columns, figsize=(5 * columns, 3.6 * rows), layout="constrained", squeeze=False
    )
    figure.suptitle(title or run.label)
    axes = list(grid.ravel())
    for axis in axes[panels:]:
        axis.set_visible(False)
    time = series.time
    for c, (axis, channel) in enumerate(zip(axes, layout.channels, strict=False)):
        axis.plot(time, series.errors[:, c], label=run.label)
        for overlay in overlays:
            if overlay.channel == channel.name:
                axis.plot(overlay.time, overlay.values, "--", label=overlay.label)
        if channel.tolerance is not None:
            axis.axhline(channel.tolerance, color="tab:red", linewidth=1, label="tracked bound")
        axis.set_yscale("log")
        axis.set_title(channel.label, fontsize="medium")
        axis.set_ylabel(f"‖e‖ [{channel.unit}]" if channel.unit else "‖e‖")
        axis.legend(fontsize="x-small")
    tree = layout.stack.tree
    joints_axis, levels_axis = axes[len(layout.channels)], axes[len(layout.channels) + 1]
    offset = tree.n_q - tree.joint_count
    for j, name in enumerate(tree.joint_names):
        (line,) = joints_axis.plot(time, series.positions[:, offset + j], label=name)
        values = series.positions[:, offset + j]
        for bound in (tree.lower[j], tree.upper[j]):
            span = max(float(np.ptp(values)), 1e-9)
            if np.isfinite(bound) and np.min(np.abs(values - bound)) <= 0.1 * span:
                joints_axis.axhline(bound, color=line.get_color(), linestyle=":", linewidth=1)
    joints_axis.set_title("Joints (dotted: a limit a joint reaches)", fontsize="medium")
    joints_axis.set_ylabel("q [rad or m]")
    joints_axis.legend(fontsize="xx-small", ncol=2)
    scales = layout.has_scales
    values = series.scales if scales else series.residuals
    for k in range(layout.levels):
        levels_axis.plot(time, values[:, k], label=layout.level_name(k))
    levels_axis.set_title(
        "Level scales (SNS; < 1: cut by the limits)" if scales else "Level residuals",
        fontsize="medium",
    )
    levels_axis.legend(fontsize="x-small")
    for axis in axes[:panels]:
        axis.set_xlabel("t [s]")
        axis.grid(visible=True, alpha=0.3)
    return _save(figure, path)
