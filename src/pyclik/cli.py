"""The ``pyclik`` command line: ``reproduce`` the paper, ``simulate`` one configuration, ``ik``."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any, NoReturn

from pyclik.errors import PyclikError
from pyclik.output import (
    ProgressBar,
    check_file,
    check_folder,
    describe,
    replace_file,
    replace_folder,
)

if TYPE_CHECKING:
    from pyclik.cluster import Executor
    from pyclik.config import SimulationSetup, TreeSimulationSetup
    from pyclik.robot.chain import SerialChain
    from pyclik.sim.stream import StreamedRun
    from pyclik.tuning import StudyOptions, TuneResult
    from pyclik.view.browser import LiveRun
    from pyclik.view.scene import Track, TreeModel

# The handlers import what they use, so that ``pyclik --help`` loads neither numpy's
# kernels nor numba nor matplotlib.


def _progress(line: str) -> None:
    print(f"  {line}", file=sys.stderr, flush=True)


def _reproduce(args: argparse.Namespace) -> int:
    from pyclik.paper.humanoid import HumanoidDimensions
    from pyclik.paper.reproduce import reproduce
    from pyclik.paper.runs import ExperimentSettings

    out = Path(args.out)
    check_folder(out)
    defaults = ExperimentSettings()
    dims = defaults.dimensions
    if args.l3 is not None:
        total = dims.l3 + dims.l4
        dims = HumanoidDimensions(dims.l1, dims.l2, args.l3, total - args.l3)
    settings = replace(
        defaults,
        dimensions=dims,
        duration=args.duration if args.duration is not None else defaults.duration,
        timing=args.timing,
    )
    print(f"Reproducing the paper's simulation sets into {out}/ …", file=sys.stderr)
    with replace_folder(out) as staging:
        result = reproduce(
            staging,
            settings,
            _progress,
            sweep=not args.no_sweep,
            floor=not args.no_floor,
            animation=not args.no_animation,
        )
    print(f"\nClaims (details in {out / 'report.md'}):")
    for claim in result.claims:
        verdict = "holds" if claim.holds else "DOES NOT HOLD"
        print(f"  {claim.key:>2}  {verdict:<13} {claim.statement}")
    figures = ("fig4_set1.png", "fig5_set2_kp1.png", "fig6_set2_kp2.png")
    print(f"\nFigures: {', '.join(str(out / name) for name in figures)}")
    if not args.no_animation:
        print(f"Animation: {out / 'set2_soft_vs_hard.gif'}")
    print(f"Metrics: {out / 'metrics.json'}   wall time {result.wall_time:.1f} s")
    return 0


def _twin(args: argparse.Namespace) -> int:
    from pyclik.paper.runs import ExperimentSettings
    from pyclik.paper.twin import twin_report, write_twin

    if args.config is not None:
        return _twin_tree(args)
    for flag, given in (("--start", args.start is not None), ("--keep-going", args.keep_going)):
        if given:
            raise PyclikError(f"{flag}: has no effect without --config")
    out = Path(args.out)
    check_folder(out)
    defaults = ExperimentSettings()
    settings = replace(defaults, duration=args.duration or defaults.duration)
    print(f"Set 2 on the physics twin into {out}/ …", file=sys.stderr)
    report = twin_report(settings, _progress, limit_margin=_twin_margin(args))
    if args.urdf is not None:
        from pyclik.config import build_simulation
        from pyclik.paper.twin import URDF_FIRST_JOINT_LIMITS, urdf_twin

        urdf = Path(args.urdf).resolve()
        links = {key: value for key, value in (("base", args.base), ("tip", args.tip)) if value}

        def urdf_setup(limits: dict[str, Any]) -> SimulationSetup:
            model = {"urdf": str(urdf), **links, "velocity_limits": 1.0, "limits": limits}
            return build_simulation(
                {
                    "model": model,
                    "trajectory": {"path": "ellipse", "duration": settings.duration},
                    "controller": {
                        "solver": "sns",
                        "gains": "kp2",
                        "tasks": ["position", "orientation"],
                    },
                },
                "pyclik twin --urdf",
            )

        # Set 2's θ1 ∈ [0, 0.05] rad on the robot's first joint, so that a limit binds.
        first = urdf_setup({}).controller.chain.joint_names[0]
        setup = urdf_setup({first: list(URDF_FIRST_JOINT_LIMITS)})
        _progress(f"twin: {setup.controller.chain.name} from {urdf.name}, its real inertias")
        robot = urdf_twin(
            setup.controller, setup.trajectory, setup.q0, urdf, rate_hz=settings.rate_hz
        )
        report = replace(report, urdf=robot)
    with replace_folder(out) as staging:
        write_twin(report, staging)
    for row in report.rows:
        distance = row.physics.result.metrics().position_distance_max
        print(
            f"  {row.label}: max ‖p_d − p‖ {distance * 1e3:.3f} mm, θ1 in "
            f"[{row.physics.lowest[0] * 1e3:.3f}, {row.physics.highest[0] * 1e3:.3f}] mrad, "
            f"peak |τ| {max(row.physics.peak_efforts):.2f} N·m"
        )
    print(f"Real-time factor {report.real_time_factor:.0f}× (1 kHz physics, 100 Hz control)")
    print(f"Wrote {out / 'twin.md'}, {out / 'twin.json'}, {out / 'twin.png'}")
    return 0


def _wholebody(args: argparse.Namespace) -> int:
    """``pyclik wholebody``: the whole-body scenario with SNS and the QP, and the arm alone."""
    from pyclik.paper.wholebody import (
        SCENARIO,
        SOLVERS,
        TWIN_FIGURE,
        TWIN_SOLVER,
        wholebody_report,
        write_wholebody,
    )

    out = Path(args.out)
    check_folder(out)
    config = Path(args.config) if args.config else SCENARIO
    solvers = SOLVERS if args.solver == "both" else (args.solver,)
    if args.physics and TWIN_SOLVER not in solvers:
        raise PyclikError(
            f"--physics: the twin runs {TWIN_SOLVER} beside its ideal run, which --solver "
            f"{args.solver} leaves out; use --solver {TWIN_SOLVER} or both"
        )
    with replace_folder(out) as staging:
        report = wholebody_report(
            config,
            solvers,
            staging,
            lambda label: ProgressBar(f"wholebody {label}", "steps"),
            physics=args.physics,
        )
        record = write_wholebody(report, staging)
    for label, run in record["runs"].items():
        print(
            f"  {label:<10} {run['verdict']['verdict']:<9} hand max "
            f"{run['hand_position_error_max_m'] * 1e3:.3g} mm, "
            f"{run['hand_angle_error_max_rad']:.2g} rad; feet drift "
            f"{run['feet_drift_max_m']:.2g} m, {run['feet_turn_max_rad']:.2g} rad; "
            f"CoM clearance min {run['com_clearance_min_m'] * 1e3:.3g} mm; "
            f"{run['limit_violation_samples']} + {run['velocity_violation_samples']} samples "
            f"past a limit; step {run['step_time_median_s'] * 1e6:.0f} µs"
        )
    if report.twin is not None:
        twin = record["twin"]
        print(
            f"  on the twin ({twin['solver']}) {twin['verdict']['verdict']}: hand max "
            f"{twin['hand_position_error_max_m'] * 1e3:.3g} mm; "
            f"Talos {report.twin.stance.summary()}"
        )
    print(f"The arm alone misses the ellipse by up to {record['arm_alone_miss_m'] * 1e3:.1f} mm")
    verdict = "holds" if record["holds"] else "DOES NOT HOLD"
    print(f"Verdict: the whole body {verdict}" + "".join(f"\n  {r}" for r in record["failures"]))
    figures = ["wholebody.png", *([TWIN_FIGURE] if report.twin is not None else [])]
    written = ", ".join(str(out / name) for name in ("report.md", "metrics.json", *figures))
    print(f"Wrote {written}")
    return 0 if record["holds"] else 1


def _add_wholebody(commands: Any) -> None:
    """The ``wholebody`` command's parser."""
    body = commands.add_parser(
        "wholebody",
        help="Talos standing, its right hand on the paper's ellipse: whole body vs the arm alone",
        description="Run the whole-body scenario (pyclik/data/talos_wholebody.yaml: Talos "
        "half-sitting on both soles, flat contacts and the support polygon hard, the right "
        "hand on the paper's ellipse out of the arm's reach) with SNS and the QP, and with "
        "the arm alone; write report.md, metrics.json, wholebody.png and each run's CSV. "
        "Exits 1 when the whole body misses the hand's goal or breaks a contact, the balance "
        "or a limit, or the arm alone reaches. Needs pyclik[wholebody].",
    )
    body.add_argument(
        "--out", default="wholebody", help="output folder, replaced whole (default: wholebody)"
    )
    body.add_argument(
        "--config", metavar="FILE", help="a whole-body file (default: the shipped scenario)"
    )
    body.add_argument(
        "--solver",
        choices=("sns", "qp", "both"),
        default="both",
        help="the whole-body runs' solver (default: both); the arm alone runs SNS",
    )
    body.add_argument(
        "--physics",
        action="store_true",
        help="also run SNS on the MuJoCo twin (base free, soles on a floor, servos on every "
        "joint; needs pyclik[physics]): whether Talos stands, its CoM margin and contact "
        "forces, in report.md, metrics.json and wholebody_twin.png; a fall exits 1",
    )
    body.set_defaults(handler=_wholebody)


def _crossing(args: argparse.Namespace) -> int:
    """``pyclik crossing``: the crossing hands with SNS and the QP, without and with the limit."""
    from pyclik.paper.crossing import SCENARIO, SOLVERS, crossing_report, write_crossing

    out = Path(args.out)
    check_folder(out)
    config = Path(args.config) if args.config else SCENARIO
    solvers = SOLVERS if args.solver == "both" else (args.solver,)
    with replace_folder(out) as staging:
        report = crossing_report(
            config, solvers, staging, lambda label: ProgressBar(f"crossing {label}", "steps")
        )
        record = write_crossing(report, staging, plot=not args.no_plot)
    margin = report.limit.margin
    for label, run in record["runs"].items():
        closest, pair = run["closest_distance_m"], " - ".join(run["closest_pair"])
        print(
            f"  {label:<17} {run['verdict']['verdict']:<9} closest {closest * 1e3:.4g} mm, "
            f"{closest - margin:+.2g} m from the margin ({pair} at {run['closest_time_s']:.2f} s); "
            f"hands max {run['right_hand_error_max_m'] * 1e3:.3g} / "
            f"{run['left_hand_error_max_m'] * 1e3:.3g} mm, final "
            f"{run['right_hand_error_final_m'] * 1e3:.3g} / "
            f"{run['left_hand_error_final_m'] * 1e3:.3g} mm; {run['limit_violation_samples']} + "
            f"{run['velocity_violation_samples']} samples past a limit"
        )
    for label, hands in record["degradation"].items():
        costs = ", ".join(f"{task} {cost['final_m'] * 1e3:.3g} mm" for task, cost in hands.items())
        print(f"The {margin * 1e3:g} mm margin costs the hands ({label}) at the end: {costs}")
    refusal = record["start_in_collision"]
    print(
        f"Start in collision ({refusal['start_from']}): "
        + (refusal["message"] if refusal["refused"] else "NOT refused")
    )
    verdict = "holds" if record["holds"] else "DOES NOT HOLD"
    print(f"Verdict: the crossing {verdict}" + "".join(f"\n  {r}" for r in record["failures"]))
    figures = () if args.no_plot else ("crossing.png",)
    written = ", ".join(str(out / name) for name in ("report.md", "metrics.json", *figures))
    print(f"Wrote {written}")
    return 0 if record["holds"] else 1


def _add_crossing(commands: Any) -> None:
    """The ``crossing`` command's parser."""
    crossing = commands.add_parser(
        "crossing",
        help="the humanoid's hands crossing in front of its torso: without and with the "
        "collision limit",
        description="Run the crossing scenario (pyclik/data/crossing.yaml: the paper's "
        "humanoid, each hand on a line past the body's mid-plane, the lines crossing) with "
        "SNS and the QP, each without and with the collision limit; write report.md, "
        "metrics.json, crossing.png and each run's CSV. Exits 1 when a pair comes closer "
        "than the margin with the limit, no pair penetrates without it, a joint passes a "
        "limit, or a start in collision is not refused.",
    )
    crossing.add_argument(
        "--out", default="crossing", help="output folder, replaced whole (default: crossing)"
    )
    crossing.add_argument(
        "--config", metavar="FILE", help="a crossing file (default: the shipped scenario)"
    )
    crossing.add_argument(
        "--solver",
        choices=("sns", "qp", "both"),
        default="both",
        help="the runs' solver (default: both)",
    )
    crossing.add_argument("--no-plot", action="store_true", help="write no crossing.png")
    crossing.set_defaults(handler=_crossing)


def _twin_tree(args: argparse.Namespace) -> int:
    """``pyclik twin --config``: a tree's simulation file on the ideal plant and its twin.

    Writes twin.md and twin.json (:func:`~pyclik.paper.twin.tree_twin_rows`); exits 1 when
    the run inside the margin did not pass.
    """
    from pyclik.config import is_tree_simulation
    from pyclik.files import read_yaml
    from pyclik.paper.twin import tree_twin_markdown, tree_twin_rows
    from pyclik.sim.verdict import PASSING

    source = args.config
    for flag, given in (
        ("--duration", args.duration),
        ("--urdf", args.urdf),
        ("--base", args.base),
        ("--tip", args.tip),
    ):
        if given is not None:
            raise PyclikError(f"{flag}: has no effect with --config; set it in {source}")
    data: Any = read_yaml(Path(source))
    if not is_tree_simulation(data):
        raise PyclikError(
            f"{source}: expected a file of tasks on a kinematic tree (with tasks:); a single "
            "arm's twin is pyclik twin without --config, or pyclik simulate --plant mujoco"
        )
    _tree_overrides(args, data, source, ["start"])
    out = Path(args.out)
    check_folder(out)
    rows = tree_twin_rows(data, source, _twin_margin(args))
    title = str((data.get("simulation") or {}).get("label", Path(source).stem))
    record = {
        "pyclik_version": _version(),
        "written_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "configuration": {"source": source, "settings": data},
        "runs": [row.record() for row in rows],
    }
    with replace_folder(out) as staging:
        (staging / "twin.md").write_text(tree_twin_markdown(rows, title))
        (staging / "twin.json").write_text(
            json.dumps(_json_numbers(record), indent=2, allow_nan=False) + "\n"
        )
    for row in rows:
        errors = ", ".join(
            f"{channel.name} {value:.3g} {channel.unit}".rstrip()
            for channel, value in zip(
                row.run.layout.channels, row.run.summary.error_max, strict=True
            )
        )
        extra = (
            ""
            if row.physics is None
            else (
                f"; closest to a limit {row.physics.limit_margin:.3g}, peak |τ| "
                f"{max(row.physics.peak_efforts):.3g} N·m"
            )
        )
        print(
            f"  {row.label} (margin {row.limit_margin * 1e3:.4g} mrad): max {errors}{extra}: "
            f"{row.verdict.verdict}"
        )
        if row.stance is not None:
            print(f"    stance: {row.stance.summary()}")
    print(f"Wrote {out / 'twin.md'}, {out / 'twin.json'}")
    return 0 if rows[-1].verdict.verdict in PASSING or args.keep_going else 1


def _urdf_arguments(parser: argparse.ArgumentParser, urdf_help: str) -> None:
    """``--urdf FILE --base LINK --tip LINK`` on ``parser``."""
    parser.add_argument("--urdf", metavar="FILE", help=urdf_help)
    parser.add_argument("--base", metavar="LINK", help="--urdf: the chain's base link")
    parser.add_argument("--tip", metavar="LINK", help="--urdf: the chain's tip link (the tool)")


def _overrides(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """Flags given on the command line, as config sections (flags beat the file)."""
    sections: dict[str, dict[str, Any]] = {
        "model": {},
        "trajectory": {},
        "controller": {},
        "simulation": {},
    }
    flags = {
        ("model", "arm"): args.arm,
        ("model", "velocity_limits"): args.velocity_limit,
        ("model", "urdf"): None if args.urdf is None else str(Path(args.urdf).resolve()),
        ("model", "base"): args.base,
        ("model", "tip"): args.tip,
        ("model", "limit_margin"): args.limit_margin,
        ("trajectory", "path"): args.path,
        ("trajectory", "duration"): args.duration,
        ("simulation", "time"): args.time,
        ("simulation", "start"): args.start,
        ("trajectory", "timing"): args.timing,
        ("controller", "solver"): args.solver,
        ("controller", "damping_sq"): args.damping_sq,
        ("controller", "acceleration_limit"): args.acceleration_limit,
        ("controller", "orientation_feedback"): args.orientation_feedback,
        ("simulation", "rate_hz"): args.rate,
        ("simulation", "plant"): args.plant,
        ("simulation", "bandwidth"): args.bandwidth,
    }
    for (section, key), value in flags.items():
        if value is not None:
            sections[section][key] = value
    sections["trajectory"].update(_points_file(args))
    if args.gains is not None:
        sections["controller"]["gains"] = _gains(args.gains)
    if args.priority is not None:
        sections["controller"]["tasks"] = [name.strip() for name in args.priority.split(",")]
    if args.objective is not None:
        sections["controller"]["objectives"] = (
            [] if args.objective == "none" else [{"type": args.objective, "beta": args.beta}]
        )
    if args.limit:
        limits = {}
        for item in args.limit:
            name, equals, bounds = item.partition("=")
            low, colon, high = bounds.partition(":")
            if not (name and equals and colon and low and high):
                raise PyclikError(
                    f"--limit: expected JOINT=LOWER:UPPER in rad (e.g. joint1=0:pi/2), got {item!r}"
                )
            limits[name] = [low, high]
        sections["model"]["limits"] = limits
    return sections


def _points_file(args: argparse.Namespace) -> dict[str, list[Any]]:
    """``--points FILE``: the waypoints' ``points`` (and ``times``) of the trajectory section."""
    if args.points is None:
        return {}
    from pyclik.trajectory.waypoints import read_points_csv

    points, times = read_points_csv(Path(args.points))
    return {"points": points.tolist()} | ({} if times is None else {"times": times.tolist()})


def _add_waypoint_flags(parser: argparse.ArgumentParser) -> None:
    """``--path`` (with waypoints) and ``--points FILE`` of ``simulate``."""
    parser.add_argument(
        "--path",
        choices=("ellipse", "circle", "line", "waypoints"),
        help="the task's path (default ellipse); waypoints: through the --points file's",
    )
    parser.add_argument(
        "--points",
        metavar="FILE",
        help="--path waypoints: CSV file, the header x,y,z or t,x,y,z, then one point per "
        "line [m] (t: when the tool reaches it [s]; without t the path takes --duration), "
        "from the path's start (the tool at q0 for --urdf)",
    )


def _gains(given: list[str]) -> str | float | list[float]:
    """``--gains``: kp1, kp2, one number or six [1/s]."""
    if len(given) == 1 and given[0] in ("kp1", "kp2"):
        return given[0]
    try:
        numbers = [float(g) for g in given]
    except ValueError:
        numbers = []
    if len(numbers) not in (1, 6):
        raise PyclikError(
            f"--gains: expected kp1, kp2, one number or six numbers [1/s], got {' '.join(given)!r}"
        )
    return numbers[0] if len(numbers) == 1 else numbers


def _reject_ineffective(args: argparse.Namespace, data: dict[str, Any]) -> None:
    """Refuse flags that the resolved settings would ignore."""
    controller = data.get("controller") or {}
    solver = controller.get("solver", "dls")
    plant = (data.get("simulation") or {}).get("plant", "ideal")
    hard = solver in ("sns", "qp")
    ignored = [
        ("--beta", args.beta is not None and args.objective in (None, "none"), "--objective"),
        (
            "--bandwidth",
            args.bandwidth is not None and plant not in ("servo", "mujoco"),
            "--plant servo or mujoco",
        ),
        ("--damping-sq", args.damping_sq is not None and solver == "pinv", "a solver but pinv"),
        ("--priority", args.priority is not None and not hard, "--solver sns or qp"),
        ("--pace", args.pace is not None and not args.view, "--view"),
        ("--engine", args.engine is not None, "a file of tasks (tasks:)"),
        (
            "--points",
            args.points is not None and (data.get("trajectory") or {}).get("path") != "waypoints",
            "--path waypoints",
        ),
        (
            "--acceleration-limit",
            args.acceleration_limit is not None and not hard,
            "--solver sns or qp",
        ),
    ]
    for flag, unused, needs in ignored:
        if unused:
            raise PyclikError(f"{flag}: has no effect without {needs}")


def _simulate(args: argparse.Namespace) -> int:
    from pyclik.config import build_simulation, is_tree_simulation
    from pyclik.files import read_yaml
    from pyclik.plotting import plot_run
    from pyclik.sim.verdict import PASSING

    data: Any = read_yaml(Path(args.config)) if args.config else {}
    source = args.config or "<command line>"
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise PyclikError(
            f"{source}: expected a mapping at the top level, got {type(data).__name__}"
        )
    if is_tree_simulation(data):
        return _simulate_tree(args, data, source)
    for section, values in _overrides(args).items():
        if values:
            merged = data.get(section) or {}
            if not isinstance(merged, dict):
                raise PyclikError(f"{source}: {section}: expected a mapping, got {merged!r}")
            data[section] = {**merged, **values}
    _reject_ineffective(args, data)
    out = Path(args.out)
    check_folder(out)
    if args.view:
        _check_view_address(args)
    setup = build_simulation(data, source)
    _say_margin(setup.limit_margin, setup.calibrated, "arm")
    # The run's own checks (pyclik.sim.checks) warn before it starts, as from Python.
    with _simulation_view(setup.label, setup.controller.chain, args) as live:
        started = time.perf_counter()
        with replace_folder(out) as staging:
            run = _run(setup, staging / "timeseries.csv", live)
            elapsed = time.perf_counter() - started
            metrics = run.metrics
            verdict = run.verdict
            record = {
                "pyclik_version": _version(),
                "written_at": datetime.now(UTC).isoformat(timespec="seconds"),
                "configuration": {"source": source, "settings": data, "resolved": _resolved(setup)},
                "verdict": verdict.to_dict(),
                **metrics.to_dict(),
                **_physics_record(setup),
                **_margin_record(setup),
            }
            title = f"{setup.label}: {setup.controller.chain.name}"
            if run.stride > 1:
                title += f" (1 sample in {run.stride} of {run.samples:,} drawn)"
            plot_run(run.preview, staging / "run.png", title=title)
            (staging / "metrics.json").write_text(
                json.dumps(_json_numbers(record), indent=2, allow_nan=False) + "\n"
            )
        simulated = (run.samples - 1) / setup.rate_hz
        print(f"Simulated {simulated:g} s at {setup.rate_hz:g} Hz in {elapsed:.2f} s")
        m = metrics
        print(
            f"  position error   max {m.position_error_max:.3e} m    "
            f"RMS {m.position_error_rms:.3e} m"
            f"  (normalised ‖e‖/√3; distance max {m.position_distance_max:.3e} m)"
        )
        print(
            f"  geodesic error   max {m.angle_error_max:.3e} rad  RMS {m.angle_error_rms:.3e} rad"
        )
        print(f"  manipulability   min {m.manipulability_min:.4g}")
        print(f"  max |θ̇|          {m.max_joint_speed:.3g} rad/s")
        print(
            f"  limit violations {m.limit_violation_samples} samples, "
            f"worst {m.worst_limit_excess:.3g} rad"
        )
        print(f"Verdict: {verdict.verdict}" + "".join(f"\n  {r}" for r in verdict.reasons))
        print(f"Wrote {out / 'run.png'}, {out / 'timeseries.csv'}, {out / 'metrics.json'}")
        if live is not None:
            _replay_finished(live, setup, run)
    failed = verdict.verdict not in PASSING
    return 1 if failed and not args.keep_going else 0


TREE_FLAGS = {
    "rate": ("simulation", "rate_hz"),
    "time": ("simulation", "time"),
    "plant": ("simulation", "plant"),
    "bandwidth": ("simulation", "bandwidth"),
    "start": ("simulation", "start"),
    "solver": ("solver", "kind"),
    "limit_margin": ("robot", "limit_margin"),
    "engine": ("simulation", "engine"),
}
"""The flags of ``pyclik simulate`` that a file of tasks takes, and the key each sets."""

SINGLE_ARM_FLAGS = (
    "arm",
    "urdf",
    "base",
    "tip",
    "path",
    "priority",
    "velocity_limit",
    "acceleration_limit",
    "gains",
    "damping_sq",
    "objective",
    "beta",
    "limit",
    "duration",
    "timing",
    "orientation_feedback",
)
"""The flags of ``pyclik simulate`` that only a single arm's file takes."""


def _tree_overrides(
    args: argparse.Namespace, data: dict[str, Any], source: str, flags: Sequence[str]
) -> None:
    """Put the tree flags among ``flags`` that were given into ``data`` (flags beat the file)."""
    for name in flags:
        section, key = TREE_FLAGS[name]
        value = getattr(args, name)
        if value is not None:
            merged = data.get(section) or {}
            if not isinstance(merged, dict):
                raise PyclikError(f"{source}: {section}: expected a mapping, got {merged!r}")
            data[section] = {**merged, key: value}


def _simulate_tree(args: argparse.Namespace, data: dict[str, Any], source: str) -> int:
    """``pyclik simulate`` of a file of tasks (:func:`~pyclik.config.build_tree_simulation`).

    Writes ``timeseries.csv`` (streamed), ``run.png`` (each task's error, the joints, the
    levels) and ``metrics.json``; on the physics twin also each joint's extremes and peak
    torque over every physics step (judged by the verdict too). Exits 1 for a run that
    neither tracked nor stayed limited, as a single arm's run (``--keep-going``: 0).
    """
    from pyclik.config import build_tree_simulation

    for name in SINGLE_ARM_FLAGS:
        if getattr(args, name) not in (None, False):
            raise PyclikError(
                f"--{name.replace('_', '-')}: has no effect on a file of tasks ({source} has "
                "tasks:); set it in the file"
            )
    _tree_overrides(args, data, source, list(TREE_FLAGS))
    if args.pace is not None and not args.view:
        raise PyclikError("--pace: has no effect without --view")
    out = Path(args.out)
    check_folder(out)
    if args.view:
        _check_view_address(args)
    setup = build_tree_simulation(data, source)
    _say_margin(setup.limit_margin, setup.calibrated, "robot")
    model = None
    if args.view:
        from pyclik.view.tree_run import tree_model, urdf_of

        model = tree_model(setup.stack, urdf_of(data, source), setup.collision, setup.scene)
    with _simulation_view(setup.label, model, args) as live:
        return _run_tree(args, data, source, setup, out, (live, model))


def _run_tree(
    args: argparse.Namespace,
    data: dict[str, Any],
    source: str,
    setup: TreeSimulationSetup,
    out: Path,
    view: tuple[LiveRun | None, TreeModel | None],
) -> int:
    """The run of :func:`_simulate_tree`, its files and its report.

    ``view`` is the live view the run streams to and replays in, and the tree it draws.
    """
    from pyclik.plotting import plot_stack_run
    from pyclik.sim.stack_run import CHUNK_STEPS
    from pyclik.sim.twin import StanceReport, TreePhysics, judged_on_twin, tree_twin_of
    from pyclik.sim.verdict import PASSING

    live, model = view
    started = time.perf_counter()
    with replace_folder(out) as staging:
        run = setup.run_to_csv(
            staging / "timeseries.csv",
            chunk_steps=CHUNK_STEPS if live is None else live.chunk_steps(setup.rate_hz),
            progress=None if live is not None else ProgressBar("simulate", "steps"),
            on_chunk=live,
        )
        elapsed = time.perf_counter() - started
        twin = tree_twin_of(setup.plant)
        physics = None if twin is None else TreePhysics.of(twin, setup.judged_tree)
        stance = None if twin is None else StanceReport.of_twin(twin)
        verdict = run.verdict if physics is None else judged_on_twin(run.verdict, physics, stance)
        record = {
            "pyclik_version": _version(),
            "written_at": datetime.now(UTC).isoformat(timespec="seconds"),
            # The file's absolute path: pyclik view rebuilds the tree from the settings,
            # its URDF relative to the file, from wherever it runs.
            "configuration": {
                "source": source,
                "path": str(Path(source).resolve()),
                "settings": data,
            },
            **run.metrics(),
            "verdict": verdict.to_dict(),
            **({} if physics is None else {"physics": physics.record()}),
            **({} if stance is None else {"stance": stance.record()}),
            "limit_margin": {"rad": setup.limit_margin, "calibrated": setup.calibrated},
        }
        title = f"{setup.label}: {setup.stack.tree.name}"
        if run.stride > 1:
            title += f" (1 sample in {run.stride} of {run.samples:,} drawn)"
        plot_stack_run(run, staging / "run.png", title)
        (staging / "metrics.json").write_text(
            json.dumps(_json_numbers(record), indent=2, allow_nan=False) + "\n"
        )
    summary = run.summary
    print(
        f"Simulated {(run.samples - 1) / setup.rate_hz:g} s at {setup.rate_hz:g} Hz in "
        f"{elapsed:.2f} s ({setup.stack.tree.name}, levels: {len(setup.stack.levels)}, "
        f"solver {setup.solver})"
    )
    for c, channel in enumerate(run.layout.channels):
        unit = f" {channel.unit}" if channel.unit else ""
        print(f"  {channel.name:<32} max {summary.error_max[c]:.3e}{unit}")
    print(
        f"  limit violations {summary.limit_violation_samples} samples, "
        f"worst {summary.worst_limit_excess:.3g}; max |v| {summary.max_joint_speed:.3g}"
    )
    if physics is not None:
        # Inside a margin the overshoot counts only where it passes the margin: what such a
        # run suggests is not a margin to plan inside, so only a run without one says it.
        suggested = (
            f": suggested limit_margin {physics.suggested_limit_margin:.3g} rad"
            if setup.limit_margin == 0.0
            else ""
        )
        print(
            f"  physics          peak |τ| {max(physics.peak_efforts):.3g} N·m; closest to "
            f"a limit {physics.limit_margin:.3g} (< 0: past it); past the references near a "
            f"limit {physics.limited_overshoot:.3g} rad{suggested}"
        )
    if stance is not None:
        print(f"  stance           {stance.summary()}")
    print(f"Verdict: {verdict.verdict}" + "".join(f"\n  {r}" for r in verdict.reasons))
    print(f"Wrote {out / 'run.png'}, {out / 'timeseries.csv'}, {out / 'metrics.json'}")
    if live is not None and model is not None:
        from pyclik.view.tree_run import stack_run_track

        _replay(live, stack_run_track(model, run))
    failed = verdict.verdict not in PASSING
    return 1 if failed and not args.keep_going else 0


@contextmanager
def _simulation_view(
    label: str, model: SerialChain | TreeModel | None, args: argparse.Namespace
) -> Iterator[LiveRun | None]:
    """With ``--view``, a live view of the run of ``model`` (its own process), closed at the end."""
    if not args.view or model is None:
        yield None
        return
    from pyclik.view.browser import LiveRun, LiveView

    view = LiveView(
        {label: model},
        host=args.host,
        port=args.port,
        title=f"pyclik simulate: {label}",
        render_scale=args.render_scale,
    )
    try:
        # Inside: on a closed pipe this print raises, and the view must still be closed.
        print(f"View at {view.url}, live as the run is computed", flush=True)
        yield LiveRun(view, label, real_time=args.pace != "computed")
    finally:
        summary = view.close()
        if view.failure is None:
            print(f"pyclik simulate: {summary}", file=sys.stderr)
    # Reached when the run and its replay ended without an error of their own.
    if view.failure is not None:
        raise PyclikError(view.failure)


def _replay_finished(live: LiveRun, setup: SimulationSetup, run: StreamedRun) -> None:
    """Hand the whole run to the view for the slider; serve it until Ctrl-C or its end."""
    from pyclik.view.scene import ArmTrack

    _replay(live, ArmTrack.from_run(setup.controller.chain, run.preview))


def _replay(live: LiveRun, track: Track) -> None:
    """Hand a finished run to the view for the slider; serve it until Ctrl-C or its end."""
    live.view.show([track])
    print(f"Replay of the run at {live.view.url} (Ctrl-C to stop)", flush=True)
    while live.view.alive:
        time.sleep(0.5)


def _run(setup: SimulationSetup, csv_path: Path, live: LiveRun | None = None) -> StreamedRun:
    """Run ``setup`` and write its series to ``csv_path``, streaming it to ``live``.

    Streamed on the compiled step where it applies, else (``qp``) by the reference loop;
    on the physics twin by :func:`~pyclik.sim.twin.simulate_physics` (``qp``: the loop).
    The compiled step hands ``live`` each few steps as it computes them (a frame's worth
    at the view's rate); the others the whole run once it is computed.
    """
    from pyclik.sim.mujoco_plant import MujocoPlant
    from pyclik.sim.stream import CHUNK_STEPS, StreamedRun, simulate_to_csv
    from pyclik.sim.twin import simulate_physics

    controller = setup.controller
    if isinstance(setup.plant, MujocoPlant):
        run = simulate_physics(
            controller,
            setup.trajectory,
            setup.plant,
            setup.q0,
            rate_hz=setup.rate_hz,
            duration=setup.simulated_time,
            label=setup.label,
        )
        arm = setup.judged_chain
        result = replace(run.result, lower=arm.lower, upper=arm.upper)
        result.write_csv(csv_path)
        if live is not None:
            live(result)
        return StreamedRun(result.summary(), result, 1, result.time.shape[0])
    return simulate_to_csv(
        controller,
        setup.trajectory,
        csv_path,
        setup.q0,
        plant=setup.plant,
        rate_hz=setup.rate_hz,
        duration=setup.simulated_time,
        label=setup.label,
        progress=ProgressBar("simulate", "steps"),
        # A frame's worth for the view, but never more than a chunk: at 1 GHz a frame is
        # 25 million steps, which would not fit in memory.
        chunk_steps=CHUNK_STEPS
        if live is None
        else min(CHUNK_STEPS, live.chunk_steps(setup.rate_hz)),
        on_chunk=live,
        judge_by=setup.judged_chain,
    )


def _physics_record(setup: SimulationSetup) -> dict[str, Any]:
    """What the physics twin measured over every physics step, for metrics.json."""
    from pyclik.sim.mujoco_plant import MujocoPlant

    plant = setup.plant
    if not isinstance(plant, MujocoPlant):
        return {}
    lowest, highest = plant.position_extremes
    return {
        "physics": {
            "peak_efforts_nm": plant.peak_efforts.tolist(),
            "torque_limits_nm": plant.torque_limits.tolist(),
            "lowest_positions_rad": lowest.tolist(),
            "highest_positions_rad": highest.tolist(),
            "past_references_rad": plant.overshoot.tolist(),
        }
    }


def _limit_margin(text: str) -> float | str:
    """``--limit-margin``: ``auto`` or a margin [rad] ≥ 0."""
    if text == "auto":
        return text
    try:
        margin = float(text)
    except ValueError:
        margin = math.nan
    if not margin >= 0.0 or math.isinf(margin):
        raise argparse.ArgumentTypeError(f"expected auto or a margin >= 0 [rad], got {text!r}")
    return margin


def _add_limit_margin(parser: argparse.ArgumentParser, help_text: str) -> None:
    """``--limit-margin RAD|auto`` on ``parser``."""
    parser.add_argument("--limit-margin", type=_limit_margin, metavar="RAD|auto", help=help_text)


def _twin_margin(args: argparse.Namespace) -> float | None:
    """``pyclik twin --limit-margin``: the margin [rad], or None for the twin's calibration."""
    margin = args.limit_margin
    return None if margin in (None, "auto") else float(margin)


def _say_margin(margin: float, calibrated: bool, robot: str) -> None:
    """Say how far inside the ``robot``'s limits the controller plans [rad], and why."""
    if margin > 0.0 or calibrated:
        origin = "calibrated on the physics twin" if calibrated else "given"
        print(
            f"Limit margin {margin * 1e3:.4g} mrad ({origin}): the controller plans that "
            f"far inside the {robot}'s limits; the verdict judges the {robot}'s own"
        )


def _margin_record(setup: SimulationSetup) -> dict[str, Any]:
    """The limit margin and the arm's own limits, for metrics.json."""
    arm = setup.judged_chain
    return {
        "limit_margin": {
            "rad": setup.limit_margin,
            "calibrated": setup.calibrated,
            "arm_lower_limits": _finite(arm.lower),
            "arm_upper_limits": _finite(arm.upper),
        }
    }


def _version() -> str:
    from pyclik import __version__

    return __version__


def _json_numbers(value: Any) -> Any:
    """``value`` with each infinite float as the text ``"inf"``/``"-inf"``, which JSON lacks.

    A simulation file reads that text back as the number (:data:`pyclik.files` names
    ``inf``), so the settings in metrics.json rebuild the run; NaN never gets this far.
    """
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if isinstance(value, dict):
        return {key: _json_numbers(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_json_numbers(item) for item in value]
    return value


def _finite(values: Any) -> list[float | None]:
    return [float(v) if abs(v) != float("inf") else None for v in values]


def _resolved(setup: SimulationSetup) -> dict[str, Any]:
    """The settings a run used, defaults included, for metrics.json."""
    controller = setup.controller
    chain = controller.chain
    return {
        "chain": chain.name,
        "joints": list(chain.joint_names),
        "joint_kinds": list(chain.joint_kinds),
        # JSON has no infinity: an absent limit is null.
        "lower_limits": _finite(chain.lower),
        "upper_limits": _finite(chain.upper),
        "velocity_limits": _finite(chain.velocity_limits),
        "solver": str(controller.solver.value),
        "gains": controller.gains.tolist(),
        "damping_sq": controller.damping_sq,
        "objectives": [{"type": o.name, "beta": o.gain} for o in controller.objectives],
        "priorities": list(controller.priorities),
        "rate_hz": setup.rate_hz,
        "plant": repr(setup.plant),
        "q0": setup.q0.tolist(),
        "trajectory_duration_s": setup.trajectory.duration,
        "simulated_time_s": setup.simulated_time,
    }


_STUDY_ONLY = ("trials", "batch", "objectives", "storage", "study", "resume")
"""``pyclik tune`` options of an Optuna study, refused by the random search."""


def _tune(args: argparse.Namespace) -> int:
    from pyclik.cluster import executor_for
    from pyclik.config import load_simulation
    from pyclik.tuning import load_study

    out = Path(args.out)
    check_folder(out)
    if args.report is not None:
        for option in ("config", "resume"):
            if getattr(args, option):
                raise PyclikError(f"--report reads a stored study: --{option} does not apply")
        if args.storage is None:
            raise PyclikError("--report: expected --storage URL, the database of the study")
        stored = load_study(args.storage, args.report)
        print(f"Study {args.report!r} in {args.storage}: {stored.trials} trials")
        _write_tuning(stored.result, stored.task, out, args.top)
        return 0
    setup = load_simulation(Path(args.config)) if args.config else None
    title = "Set 2 tuning" if setup is None else f"{setup.label} tuning"
    study = _study_options(args, title)
    started = time.perf_counter()
    with executor_for(args.cluster) as executor:
        result = _search(args, setup, study, executor)
    elapsed = time.perf_counter() - started
    search = "random search" if study is None else f"{study.sampler} study"
    print(f"{len(result.candidates)} candidates in {elapsed:.1f} s ({search}); {title}")
    if study is not None and study.storage is not None:
        print(
            f"Study {study.name!r} in {study.storage}; browse it: optuna-dashboard {study.storage}"
        )
    _write_tuning(result, title, out, args.top)
    return 0


def _search(
    args: argparse.Namespace,
    setup: SimulationSetup | None,
    study: StudyOptions | None,
    executor: Executor,
) -> TuneResult:
    """The search ``args`` ask for: the file's controller tuned, or Set 2 without a file."""
    from pyclik.paper.runs import ExperimentSettings, paper_betas
    from pyclik.paper.set2_tuning import set2_tuning
    from pyclik.tuning import factory_from, tune

    if setup is not None:
        return tune(
            factory_from(setup.controller),
            setup.trajectory,
            setup.q0,
            plant=setup.plant,
            rate_hz=setup.rate_hz,
            samples=args.samples,
            rounds=args.rounds,
            criterion=args.criterion,
            max_joint_speed=args.max_joint_speed,
            baselines={
                "given": (setup.controller.gains, setup.controller.damping_sq, _beta(setup))
            },
            seed=args.seed,
            chunk=args.chunk_runs,
            progress=ProgressBar("tune", "runs"),
            study=study,
            executor=executor,
        )
    settings = replace(
        ExperimentSettings(),
        tune_samples=args.samples,
        tune_rounds=args.rounds,
        tune_max_joint_speed=args.max_joint_speed,
    )
    beta = paper_betas(settings)["joint_limits"]
    return set2_tuning(
        settings,
        beta,
        ProgressBar("tune", "runs"),
        criterion=args.criterion,
        seed=args.seed,
        study=study,
        executor=executor,
        chunk=args.chunk_runs,
    )


def _study_options(args: argparse.Namespace, task: str) -> StudyOptions | None:
    """The Optuna study ``args`` ask for, None for the random search (the one without Optuna)."""
    from pyclik.tuning import OPTUNA_EXTRA, StudyOptions, optuna_available

    given = [name for name in _STUDY_ONLY if getattr(args, name) not in (None, False)]
    sampler = args.sampler
    if sampler is None:
        if not optuna_available():
            if given:
                raise PyclikError(
                    f"--{given[0]} needs Optuna, which is not installed: {OPTUNA_EXTRA}"
                )
            return None
        sampler = "tpe"
    if sampler == "random":
        if given:
            raise PyclikError(
                f"--{given[0]}: an option of Optuna's samplers (--sampler tpe, cmaes or "
                "nsga2), not of the random search"
            )
        return None
    if not optuna_available():
        raise PyclikError(
            f"--sampler {sampler} needs Optuna, which is not installed: {OPTUNA_EXTRA}"
        )
    if args.storage is not None and args.study is None:
        raise PyclikError(f"--storage {args.storage}: expected --study NAME, the study to keep")
    if args.study is not None and args.storage is None:
        raise PyclikError(f"--study {args.study}: expected --storage URL (e.g. sqlite:///tune.db)")
    if args.resume and args.storage is None:
        raise PyclikError("--resume: expected --storage URL and --study NAME")
    goals = tuple((args.objectives or "position").split(","))
    return StudyOptions(
        sampler=sampler,
        trials=args.trials or args.samples * args.rounds,
        batch=args.batch or 100,
        goals=goals,
        storage=args.storage,
        name=args.study,
        resume=args.resume,
        task=task,
    )


def _write_tuning(result: TuneResult, title: str, out: Path, top: int) -> None:
    """The figures and tables of a search into ``out``, and its best rows on stdout."""
    from pyclik.plotting import plot_pareto, plot_tuning

    several = len(result.goals) > 1
    with replace_folder(out) as staging:
        plot_tuning(result, staging / "tune.png", title)
        result.write_csv(staging / "tune.csv")
        if several:
            plot_pareto(result, staging / "pareto.png", title)
            result.write_pareto_csv(staging / "pareto.csv")
    header = f"  {'':<8}{'K_p pos':>9}{'K_p rot':>9}{'λ²':>10}{'β':>10}{'max [m]':>11}"
    print(header + f"{'RMS [m]':>11}{'max [rad]':>11}{'outside':>9}{'max|θ̇|':>9}")
    rows = result.pareto() if several else result.ranked()
    for row in [*result.baselines, *rows[:top]]:
        print(
            f"  {row.label:<8}{row.gains[0]:>9.3g}{row.gains[3]:>9.3g}{row.damping_sq:>10.3g}"
            f"{row.beta:>10.3g}{row.position_error_max:>11.3e}{row.position_error_rms:>11.3e}"
            f"{row.angle_error_max:>11.3e}{row.limit_violation_samples:>9}"
            f"{row.max_joint_speed:>9.3f}"
        )
    if result.best is None:
        print("No feasible candidate: widen the search or relax --max-joint-speed.")
    elif several:
        print(f"Pareto front: {len(rows)} candidates over {', '.join(result.goals)}")
    files = ["tune.png", "tune.csv", *(["pareto.png", "pareto.csv"] if several else [])]
    print(f"Wrote {', '.join(str(out / name) for name in files)}")


def _beta(setup: SimulationSetup) -> float:
    """β of the given controller's objectives (tuning gives them all one β)."""
    gains = {objective.gain for objective in setup.controller.objectives}
    if len(gains) != 1:
        raise PyclikError(
            f"{setup.label}: expected exactly one secondary objective to tune β for, got "
            f"{len(setup.controller.objectives)} with gains {sorted(gains)}"
        )
    return gains.pop()


PLOT_FORMATS = (".png", ".pdf", ".svg")
"""File types ``pyclik plot --out`` writes (a name without a suffix gets ``.png``)."""


def _plot(args: argparse.Namespace) -> int:
    from pyclik.plotting import plot_run, plot_solver_comparison
    from pyclik.sim.runlog import read_run_csv

    if len(args.runs) > 2:
        raise PyclikError(f"plot: expected one or two CSV files, got {len(args.runs)}")
    first = Path(args.runs[0])
    if args.out is None:
        second = f"_vs_{Path(args.runs[1]).stem}" if len(args.runs) == 2 else ""
        out = first.with_name(f"{first.stem}{second}.png")
    else:
        out = Path(args.out)
        if not out.suffix:
            out = out.with_suffix(".png")
        if out.suffix.lower() not in PLOT_FORMATS:
            raise PyclikError(
                f"--out {out}: expected a file ending in {', '.join(PLOT_FORMATS)}, got "
                f"{out.suffix!r}"
            )
    check_file(out)
    runs = [read_run_csv(Path(path)) for path in args.runs]
    with replace_file(out) as staging:
        if len(runs) == 1:
            plot_run(runs[0], staging)
        else:
            plot_solver_comparison(runs[0], runs[1], staging, f"{runs[0].label} vs {runs[1].label}")
    print(f"Wrote {out}")
    return 0


def _ros_args(args: argparse.Namespace) -> list[str]:
    """The ``--ros-args`` part of a node's command line from ``-p`` and ``--params-file``."""
    result = []
    for item in args.param or []:
        if ":=" not in item:
            raise PyclikError(f"-p: expected NAME:=VALUE (e.g. rate_hz:=200), got {item!r}")
        result += ["-p", item]
    if args.params_file:
        result += ["--params-file", args.params_file]
    return result


def _ros_controller(args: argparse.Namespace) -> int:
    from pyclik.ros.controller import run_controller

    overrides = {
        "arms_file": args.arms,
        "stack_file": args.stack,
        "motion": args.motion,
        "log_dir": args.log_dir,
    }
    if args.view:
        _check_view_address(args)
    view = (
        {"host": args.host, "port": args.port, "render_scale": args.render_scale}
        if args.view
        else None
    )
    return run_controller(
        {k: v for k, v in overrides.items() if v},
        _ros_args(args),
        view,
        exit_after=args.exit_after,
    )


def _ros_sim_hw(args: argparse.Namespace) -> int:
    from pyclik.ros.sim_hw import run_sim_hw

    overrides = {"arms_file": args.arms, "stack_file": args.stack, "physics": args.physics}
    return run_sim_hw({k: v for k, v in overrides.items() if v}, _ros_args(args))


def _add_plot_and_ros(commands: Any) -> None:
    """The ``plot`` and ``ros`` subcommands."""
    plot = commands.add_parser(
        "plot",
        help="draw the figures of a run CSV (simulation or ROS controller); two side by side",
        description="Read timeseries CSVs written by 'pyclik simulate' or by the ROS controller "
        "node (--log-dir) and draw the figure 'pyclik simulate' draws; with two files, one "
        "figure comparing them (path, errors, manipulability, the joints of each).",
    )
    plot.add_argument("runs", nargs="+", metavar="RUN.csv", help="one or two run CSV files")
    plot.add_argument("--out", help="PNG file (default: RUN.png, or A_vs_B.png)")
    plot.set_defaults(handler=_plot)

    ros = commands.add_parser(
        "ros",
        help="ROS 2 nodes: the CLIK controller and simulated hardware (needs pyclik[ros])",
        description="ROS 2 nodes (rclpy from the ros-jazzy-* wheels: pip install 'pyclik[ros]').",
    )
    nodes = ros.add_subparsers(dest="node", required=True, metavar="NODE")
    controller = nodes.add_parser(
        "controller",
        help="the CLIK outer loop: /joint_states in, joint references out",
        description="Run the CLIK controller node (parameters and topics: pyclik.ros.controller).",
        epilog="examples:\n  pyclik ros controller --motion examples/motions/paper_ellipse.yaml "
        "--log-dir runs -p rate_hz:=100\n"
        "  pyclik ros controller --motion examples/motions/paper_ellipse.yaml --exit-after\n"
        "the paper's dual-arm box, both arms in one solve (run sim-hw with the same --stack):\n"
        "  pyclik ros sim-hw --stack examples/dual_arm_box_stack.yaml\n"
        "  pyclik ros controller --stack examples/dual_arm_box_stack.yaml "
        "--motion examples/motions/dual_arm_box.yaml",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    controller.add_argument("--motion", help="motion file to run once joint states arrive")
    controller.add_argument(
        "--exit-after",
        action="store_true",
        help="exit once the motion has ended and its log is written: 0 if it finished, 1 if "
        "it was aborted or refused",
    )
    controller.add_argument("--log-dir", help="folder for one CSV per arm and motion")
    _add_view_flags(
        controller,
        "show the arms, or the stack file's tree with its tasks' targets, live in the browser "
        "(needs pyclik[view])",
    )
    sim = nodes.add_parser(
        "sim-hw",
        help="simulated inner position loops (first-order servo) publishing /joint_states",
        description="Run the simulated hardware node (parameters: pyclik.ros.sim_hw).",
        epilog="examples:\n  pyclik ros sim-hw -p bandwidth:=30 -p rate_hz:=500\n"
        "  pyclik ros sim-hw --physics mujoco -p torque_limit:=20",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    for node, handler in ((controller, _ros_controller), (sim, _ros_sim_hw)):
        node.add_argument("--arms", help="arms file: models and controllers (pyclik.ros.arms)")
        node.add_argument(
            "--stack",
            help="stack file: one tree, its tasks, limits and solver, every joint in one solve "
            "(pyclik.ros.stack_file), in place of --arms",
        )
        node.add_argument(
            "-p", "--param", action="append", metavar="NAME:=VALUE", help="ROS parameter"
        )
        node.add_argument("--params-file", help="ROS parameter YAML file")
        node.set_defaults(handler=handler)
    sim.add_argument(
        "--physics",
        choices=("servo", "mujoco"),
        help="first-order servo lags (default) or the MuJoCo twin (pyclik[physics])",
    )


def _port(text: str) -> int:
    port = _integer(text, 0)
    if port > 65535:
        raise argparse.ArgumentTypeError(f"expected a TCP port in 0-65535, got {port}")
    return port


def _check_view_address(args: argparse.Namespace) -> None:
    """``--host`` and ``--port`` of a command that serves the view, before it starts anything."""
    from pyclik.view.address import check_address

    check_address(args.host, args.port)


def _add_view_flags(parser: Any, help_text: str | None) -> None:
    """``--host``, ``--port`` and (with ``help_text``) ``--view`` of a command with the view."""
    from pyclik.view import DEFAULT_PORT

    if help_text is not None:
        parser.add_argument("--view", action="store_true", help=help_text)
    parser.add_argument(
        "--host", default="127.0.0.1", help="view: address to serve on (default 127.0.0.1)"
    )
    parser.add_argument(
        "--port", type=_port, default=DEFAULT_PORT, help="view: TCP port (0: any free)"
    )
    parser.add_argument(
        "--render-scale",
        type=_positive_number,
        metavar="S",
        help="view: the page draws the scene at S pixels per page pixel (in the URL; "
        "default: the page's own; 0.5 for a browser without a GPU, started with WebGL "
        "antialiasing off: chromium --webgl-antialiasing-mode=none)",
    )


TREE_CONFIG_HELP = (
    "a tree run's simulation file of tasks (default: the one its folder's metrics.json records)"
)


def _add_view_and_animate(commands: Any) -> None:
    """The ``view`` and ``animate`` subcommands."""
    view = commands.add_parser(
        "view",
        help="replay runs in a 3-D view in the browser, with a time slider (needs pyclik[view])",
        description="Serve a 3-D view of run CSVs (from 'pyclik simulate' folders, ROS log "
        "folders or files) on a local port: the arms or kinematic trees, their joints coloured "
        "near a limit, the desired and actual tool (a tree's frame tasks') frames and paths, a "
        "time slider. Every asset is served from the installed package: no internet needed.",
        epilog="examples:\n  pyclik view results/simulate\n"
        "  pyclik view runs/paper_ellipse_right.csv runs/paper_ellipse_left.csv\n"
        "  pyclik view results/box --config src/pyclik/data/dual_arm_box.yaml\n"
        "  pyclik view results/simulate --screenshot view.png --time 5",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    view.add_argument("runs", nargs="+", metavar="RUN", help="run CSVs or folders of them")
    view.add_argument("--model", help="model file with the arms (default: found by joint names)")
    view.add_argument("--config", help=TREE_CONFIG_HELP)
    view.add_argument(
        "--screenshot",
        metavar="PNG",
        help="save the page as drawn by headless Chromium and exit (needs pyclik[screenshot] "
        "and the system's chromium)",
    )
    view.add_argument("--time", type=_non_negative_number, default=0.0, help="time shown first [s]")
    _add_collision_flag(view)
    _add_view_flags(view, None)
    view.set_defaults(handler=_view)

    anim = commands.add_parser(
        "animate",
        help="write an animation of runs (GIF, or MP4 with ffmpeg) without a browser",
        description="Draw run CSVs in matplotlib 3-D, frame by frame, into a GIF or an MP4: "
        "the elements of 'pyclik view' (an arm or a tree, a URDF's with its meshes, simplified), "
        "or one still "
        "into a PNG. Several runs share one panel (both arms of a ROS run); --side-by-side "
        "gives each its own.",
        epilog="example:\n  pyclik animate results/simulate/timeseries.csv --out run.gif",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    anim.add_argument("runs", nargs="+", metavar="RUN", help="run CSVs or folders of them")
    anim.add_argument(
        "--out", required=True, help="output file: .gif, .mp4, or .png (one still, see --time)"
    )
    anim.add_argument("--model", help="model file with the arms (default: found by joint names)")
    anim.add_argument("--config", help=TREE_CONFIG_HELP)
    anim.add_argument(
        "--fps", type=_positive_number, default=20.0, help="frames per second (default 20)"
    )
    anim.add_argument("--side-by-side", action="store_true", help="one panel per run")
    anim.add_argument(
        "--time",
        type=_non_negative_number,
        help="the still's time for a .png [s] (default: middle)",
    )
    _add_collision_flag(anim)
    anim.set_defaults(handler=_animate)


def _add_collision_flag(parser: argparse.ArgumentParser) -> None:
    """``--collision/--no-collision``: whether a tree's collision shapes are drawn."""
    parser.add_argument(
        "--collision",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="draw a tree's collision shapes, where its file has a collision: section "
        "(default on; a scene's obstacles are drawn either way)",
    )


def _load_tracks(args: argparse.Namespace) -> list[Track]:
    """The runs ``pyclik view`` or ``pyclik animate`` draws, with their models."""
    from pyclik.view.scene import load_tracks, without_collision

    tracks = load_tracks(
        [Path(r) for r in args.runs],
        Path(args.model) if args.model else None,
        Path(args.config) if args.config else None,
    )
    return tracks if args.collision else without_collision(tracks)


def _view(args: argparse.Namespace) -> int:
    from pyclik.view.browser import BrowserView

    out = None if args.screenshot is None else Path(args.screenshot)
    if out is not None:
        check_file(out)
    _check_view_address(args)
    tracks = _load_tracks(args)
    view = BrowserView(
        {t.name: t.model for t in tracks},
        host=args.host,
        port=args.port,
        render_scale=args.render_scale,
    )
    try:
        view.show(tracks)
        if out is None:  # serve until Ctrl-C
            print(f"View of {len(tracks)} run(s) at {view.url} (Ctrl-C to stop)", flush=True)
            view.serve()
        else:
            from pyclik.view.screenshot import screenshot

            view.time_slider.value = args.time
            with replace_file(out) as staging:
                screenshot(view.url, staging)
    finally:
        view.close()
    print(f"Wrote {out}")
    return 0


def _animate(args: argparse.Namespace) -> int:
    from pyclik.view.animate import FORMATS, animate

    out = Path(args.out)
    if out.suffix.lower() not in FORMATS:
        raise PyclikError(
            f"--out {out}: expected a file ending in {', '.join(FORMATS)}, got {out.suffix!r}"
        )
    check_file(out)
    tracks = _load_tracks(args)
    panels = [(t.name, [t]) for t in tracks] if args.side_by_side else [("", tracks)]
    started = time.perf_counter()
    with replace_file(out) as staging:
        frames = animate(panels, staging, args.fps, at=args.time)
    elapsed = time.perf_counter() - started
    print(f"Wrote {out}: {frames} frame{'s' if frames != 1 else ''} in {elapsed:.1f} s")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with its errors as one line on stderr, exit status 2, as pyclik's own."""

    def error(self, message: str) -> NoReturn:
        print(f"pyclik: error: {self.prog}: {message}", file=sys.stderr)
        raise SystemExit(2)


def _number(text: str, low: float, low_allowed: bool) -> float:
    """``text`` as a finite float above ``low`` (or at it, when ``low_allowed``).

    argparse's own ``type=float`` takes ``nan`` and ``inf``, which no flag means.
    """
    bound = f"{'≥' if low_allowed else '>'} {low:g}"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number {bound}, got {text!r}") from None
    if not math.isfinite(value) or value < low or (value == low and not low_allowed):
        raise argparse.ArgumentTypeError(f"expected a finite number {bound}, got {text!r}")
    return value


def _positive_number(text: str) -> float:
    return _number(text, 0.0, low_allowed=False)


def _non_negative_number(text: str) -> float:
    return _number(text, 0.0, low_allowed=True)


def _integer(text: str, low: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ {low}, got {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ {low}, got {value}")
    return value


def _ik(args: argparse.Namespace) -> int:
    import numpy as np

    from pyclik.config import BUILTIN_MODEL, load_model
    from pyclik.control.ik import DEFAULT_RESTARTS, IkSolver
    from pyclik.geometry.rotations import quaternion_matrix, rpy_matrix
    from pyclik.robot.chain import SerialChain

    if args.urdf is not None:
        if args.model or args.chain or not (args.base and args.tip):
            raise PyclikError(
                "--urdf: expected --base LINK and --tip LINK, without --model/--chain"
            )
        chain = SerialChain.from_urdf(args.urdf, base=args.base, tip=args.tip)
    else:
        if args.base or args.tip:
            raise PyclikError("--base/--tip: expected with --urdf FILE")
        chains = load_model(Path(args.model) if args.model else BUILTIN_MODEL)
        name = args.chain or next(iter(chains))
        if name not in chains:
            raise PyclikError(f"--chain: expected one of {', '.join(chains)}, got {name!r}")
        chain = chains[name]
    restarts = DEFAULT_RESTARTS if args.restarts is None else args.restarts
    if args.targets is not None:
        return _ik_targets(args, chain, restarts)
    if args.position is None or (args.rpy is None and args.quaternion is None):
        raise PyclikError("ik: expected --position and --rpy or --quaternion, or --targets FILE")
    for flag, given in (("--out", args.out), ("--cluster", args.cluster)):
        if given is not None:
            raise PyclikError(f"{flag}: expected with --targets FILE")
    target = np.eye(4)
    target[:3, 3] = args.position
    if args.quaternion is not None:
        target[:3, :3] = quaternion_matrix(*args.quaternion)
    elif args.rpy is not None:
        target[:3, :3] = rpy_matrix(*args.rpy)
    solver = IkSolver(
        chain,
        position_tolerance=args.position_tolerance,
        angle_tolerance=args.angle_tolerance,
        restarts=restarts,
    )
    result = solver.solve(target, args.seed, random_seed=args.random_seed)
    summary = (
        f"position error {result.position_error:.3g} m, angle error {result.angle_error:.3g} "
        f"rad after {result.iterations} steps and {result.restarts} restarts"
    )
    if not result.success:
        raise IkFailedError(
            f"ik: no solution for {chain.name} within {args.position_tolerance:g} m and "
            f"{args.angle_tolerance:g} rad (best: {summary})"
        )
    width = max(len(joint) for joint in chain.joint_names)
    print(f"{chain.name}: solved, {summary}")
    for joint, value, prismatic in zip(chain.joint_names, result.q, chain.prismatic, strict=True):
        print(f"  {joint:<{width}}  {value: .9f} {'m' if prismatic else 'rad'}")
    return 0


IK_TARGET_COLUMNS = ("x", "y", "z", "qw", "qx", "qy", "qz")
"""The header of ``pyclik ik --targets``'s CSV: a position [m] and a quaternion per row."""


def _read_ik_targets(path: Path) -> Any:
    """The (m, 4, 4) tool poses of a ``--targets`` CSV (:data:`IK_TARGET_COLUMNS`).

    Raises:
        PyclikError: Naming the file and line of a wrong header, a row of the wrong
            length, a value that is not a finite number, or a zero quaternion.
    """
    import numpy as np

    from pyclik.files import read_text
    from pyclik.geometry.rotations import quaternion_matrix

    lines = read_text(path, "CSV").splitlines()
    expected = ",".join(IK_TARGET_COLUMNS)
    if not lines or lines[0].replace(" ", "") != expected:
        found = lines[0] if lines else "an empty file"
        raise PyclikError(f"{path}: line 1: expected the header {expected}, got {found!r}")
    rows = [(number, line) for number, line in enumerate(lines[1:], start=2) if line.strip()]
    if not rows:
        raise PyclikError(f"{path}: expected at least one target after the header")
    poses = np.zeros((len(rows), 4, 4))
    for index, (number, line) in enumerate(rows):
        cells = line.split(",")
        try:
            values = [float(cell) for cell in cells]
        except ValueError:
            values = []
        if len(values) != len(IK_TARGET_COLUMNS) or not all(map(math.isfinite, values)):
            raise PyclikError(
                f"{path}: line {number}: expected {len(IK_TARGET_COLUMNS)} finite numbers "
                f"({expected}), got {line!r}"
            )
        try:
            poses[index, :3, :3] = quaternion_matrix(*values[3:])
        except PyclikError as exc:
            raise PyclikError(f"{path}: line {number}: {exc}") from None
        poses[index, :3, 3] = values[:3]
        poses[index, 3, 3] = 1.0
    return poses


def _ik_targets(args: argparse.Namespace, chain: Any, restarts: int) -> int:
    """``pyclik ik --targets FILE --out FILE``: every row solved, in chunks, to a CSV."""
    from pyclik.cluster import executor_for
    from pyclik.control.ik import solve_ik_batch

    if args.out is None:
        raise PyclikError("--targets: expected --out FILE.csv for the answers")
    for flag, given in (("--position", args.position), ("--seed", args.seed)):
        if given is not None:
            raise PyclikError(f"{flag}: has no effect with --targets")
    if args.rpy is not None or args.quaternion is not None:
        raise PyclikError("--rpy/--quaternion: have no effect with --targets")
    out = Path(args.out)
    check_file(out)
    poses = _read_ik_targets(Path(args.targets))
    with executor_for(args.cluster) as executor:
        answers = solve_ik_batch(
            chain,
            poses,
            position_tolerance=args.position_tolerance,
            angle_tolerance=args.angle_tolerance,
            restarts=restarts,
            random_seed=args.random_seed,
            executor=executor,
            chunk_targets=args.chunk_targets,
            progress=ProgressBar("ik", "chunks"),
        )
    header = [*chain.joint_names, "success", "position_error_m", "angle_error_rad"]
    lines = [",".join(header)]
    for q, success, position_error, angle_error in zip(
        answers.q, answers.success, answers.position_error, answers.angle_error, strict=True
    ):
        cells = [repr(float(value)) for value in q]
        cells += [str(int(success)), repr(float(position_error)), repr(float(angle_error))]
        lines.append(",".join(cells))
    with replace_file(out) as staging:
        staging.write_text("\n".join(lines) + "\n", encoding="utf-8")
    solved = int(answers.success.sum())
    print(f"{chain.name}: {solved:,} of {len(answers):,} targets solved; answers in {out}")
    if solved < len(answers):
        raise IkFailedError(
            f"ik: {len(answers) - solved:,} of {len(answers):,} targets without a solution "
            f"within {args.position_tolerance:g} m and {args.angle_tolerance:g} rad "
            f"(success 0 in {out})"
        )
    return 0


class IkFailedError(PyclikError):
    """``pyclik ik`` found no solution; the exit status is 1, not 2."""


def _non_negative(text: str) -> int:
    return _integer(text, 0)


def _positive(text: str) -> int:
    return _integer(text, 1)


def _add_ik(commands: Any) -> None:
    """The ``ik`` subcommand."""
    ik = commands.add_parser(
        "ik",
        help="joint positions for a tool pose, inside the joint limits (positional IK)",
        description="Solve positional inverse kinematics: iterate a damped Newton step "
        "projected into the joint limits from a seed (random by default) until the tool is "
        "within the tolerances of the target, with random restarts inside the limits "
        "(pyclik.control.ik). Prints the joint positions (rad, or m for a prismatic joint) "
        "and the residuals; exits 1 with one line on stderr when no solution is found.",
        epilog="examples:\n"
        "  pyclik ik --position 0.3 -0.4 -0.1 --rpy 0 1.57 0\n"
        "  pyclik ik --model arm.yaml --chain left_arm --position 0.3 0.4 -0.1 "
        "--quaternion 1 0 0 0\n"
        "  pyclik ik --urdf panda.urdf --base panda_link0 --tip panda_hand "
        "--position 0.4 0 0.4 --rpy 3.14159 0 0\n"
        "  pyclik ik --targets targets.csv --out answers.csv --cluster local",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ik.add_argument(
        "--model", help="model YAML file (pyclik.config.load_model; default: the humanoid)"
    )
    ik.add_argument("--chain", help="chain of the model (default: its first, right_arm)")
    ik.add_argument("--urdf", metavar="FILE", help="a URDF robot instead of a model file")
    ik.add_argument("--base", metavar="LINK", help="--urdf: the chain's base link")
    ik.add_argument("--tip", metavar="LINK", help="--urdf: the chain's tip link (the tool)")
    ik.add_argument(
        "--position",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="target tool position in the base frame [m]",
    )
    turn = ik.add_mutually_exclusive_group()
    turn.add_argument(
        "--rpy",
        type=float,
        nargs=3,
        metavar=("R", "P", "Y"),
        help="target orientation as URDF roll, pitch, yaw (fixed axes X, Y, Z) [rad]",
    )
    turn.add_argument(
        "--quaternion",
        type=float,
        nargs=4,
        metavar=("W", "X", "Y", "Z"),
        help="target orientation as a quaternion (normalised here)",
    )
    ik.add_argument("--seed", type=float, nargs="+", metavar="Q", help="start [rad], one per joint")
    ik.add_argument("--position-tolerance", type=float, default=1e-6, help="[m] (default 1e-6)")
    ik.add_argument("--angle-tolerance", type=float, default=1e-5, help="[rad] (default 1e-5)")
    ik.add_argument(
        "--restarts", type=_non_negative, help="random restarts (default: solve_ik's, 300)"
    )
    ik.add_argument("--random-seed", type=_non_negative, default=0, help="seed of the restarts")
    ik.add_argument(
        "--targets",
        metavar="FILE",
        help="a CSV of targets instead of one, header "
        + ",".join(IK_TARGET_COLUMNS)
        + " (position [m], quaternion); the answers go to --out",
    )
    ik.add_argument("--out", metavar="FILE", help="--targets: the CSV of answers, one row each")
    ik.add_argument(
        "--chunk-targets",
        type=_positive,
        default=10_000,
        help="--targets: targets per chunk of work (default 10000)",
    )
    ik.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="--targets: solve the chunks on Ray: 'local' starts it here, HOST:PORT joins a "
        "running cluster (pip install 'pyclik[cluster]')",
    )
    ik.set_defaults(handler=_ik)


def _examples(args: argparse.Namespace) -> int:
    """Copy the shipped examples (scripts and their files) into ``args.folder``."""
    import shutil
    from importlib import resources

    out = Path(args.folder)
    check_folder(out, "examples")
    if out.is_dir() and any(out.iterdir()):
        raise PyclikError(f"examples: {out} is not empty; give a new or empty folder")
    shipped = resources.files("pyclik") / "data" / "examples"
    with resources.as_file(shipped) as source, replace_folder(out) as staging:
        shutil.copytree(
            source,
            staging,
            dirs_exist_ok=True,
            symlinks=False,
            ignore=shutil.ignore_patterns("__pycache__"),
        )
    scripts = sorted(path.name for path in out.glob("*.py"))
    print(f"Copied {len(scripts)} examples and their files into {out}/:")
    print("  " + " ".join(scripts))
    print(f"Run one:  python {out / 'quickstart.py'}")
    print(f"Or:       pyclik simulate --config {out / 'paper_set2_kp2.yaml'}")
    return 0


def _warmup(args: argparse.Namespace) -> int:
    """Compile every kernel the cache lacks; print each task's count and time."""
    from pyclik.warmup import warmup

    where = os.environ.get("NUMBA_CACHE_DIR") or "beside pyclik's sources"
    print(f"Compiling pyclik's kernels once for this machine (numba cache: {where}) …")
    started = time.perf_counter()
    results = warmup(ProgressBar("warmup", "tasks"))
    width = max(len(result.task) for result in results)
    for result in results:
        done = (
            f"skipped: {result.skipped}"
            if result.skipped
            else f"{result.compiled:3} compiled, {result.loaded:3} from the cache, "
            f"{result.seconds:6.1f} s"
        )
        print(f"  {result.task:<{width}}  {done}")
    compiled = sum(result.compiled for result in results)
    loaded = sum(result.loaded for result in results)
    elapsed = time.perf_counter() - started
    print(f"Done in {elapsed:.1f} s: {compiled} kernels compiled, {loaded} loaded from the cache")
    return 0


def _add_examples(commands: Any) -> None:
    """The ``examples`` subcommand."""
    examples = commands.add_parser(
        "examples",
        help="copy the example scripts and their files (models, motions, a URDF) into a folder",
        description="Copy pyclik's runnable examples, one script per task (quick start, hard "
        "limits, a URDF arm on waypoints, IK in batch, batch simulation, tuning, the physics "
        "twin, ROS 2, the view, a motion file), with the files they and the README's "
        "commands use, into FOLDER. Each script saves its figure into the folder it is "
        "given, or the current one.",
    )
    examples.add_argument(
        "folder",
        nargs="?",
        default="pyclik-examples",
        metavar="FOLDER",
        help="a new or empty folder (default: pyclik-examples)",
    )
    examples.set_defaults(handler=_examples)
    warm = commands.add_parser(
        "warmup",
        help="compile every numba kernel once, so that later runs start at once",
        description="Compile pyclik's numba kernels (the CLIK steps, the batch and "
        "streamed loops, the SNS solver, IK, the trade-off floor, the kinematic tree, the "
        "physics twin's servos) for the argument types pyclik calls them with, into numba's "
        "cache (beside the installed sources, or NUMBA_CACHE_DIR). Without it the first IK "
        "call or the first 'pyclik reproduce' compiles them, about a minute of CPU. Prints "
        "what each task compiled and how long it took.",
    )
    warm.set_defaults(handler=_warmup)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``pyclik`` command."""
    parser = _Parser(
        prog="pyclik",
        description="Constraint-aware closed-loop inverse kinematics for redundant arms.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    rep = commands.add_parser(
        "reproduce",
        help="run the paper's two simulation sets; write figures, metrics.json, report.md",
        description="Run Set 1 (pinv vs DLS with manipulability) and Set 2 (DLS with and "
        "without joint-limit avoidance, K_p1 and K_p2) on the paper's ellipse, check the "
        "paper's claims and write Fig. 4-6, metrics.json and report.md.",
    )
    rep.add_argument("--out", default="results", help="output folder (default: results)")
    rep.add_argument("--l3", type=float, help="forearm length l3 [m] (l3 + l4 stays 0.386)")
    rep.add_argument("--duration", type=float, help="trajectory duration T [s] (default 10)")
    rep.add_argument(
        "--timing",
        choices=("linear", "quintic"),
        default="linear",
        help="time scaling: the paper's s = t/T (default) or quintic",
    )
    rep.add_argument(
        "--no-sweep", action="store_true", help="skip the β × l3/l4 sensitivity sweep of claim 3"
    )
    rep.add_argument(
        "--no-floor",
        action="store_true",
        help="skip Set 2's trade-off floor (best poses inside the limits) and tradeoff.png",
    )
    rep.add_argument(
        "--no-animation",
        action="store_true",
        help="skip set2_soft_vs_hard.gif, Set 2's soft and hard-limit runs animated",
    )
    rep.set_defaults(handler=_reproduce)

    twin = commands.add_parser(
        "twin",
        help="Set 2 on the MuJoCo physics twin beside the ideal plant (needs pyclik[physics])",
        description="Run Set 2 (K_p2, θ1 in [0, 0.05] rad) with the soft method (DLS with "
        "joint-limit avoidance) and the hard-limit one (SNS) on the physics twin and on the "
        "ideal plant, sweep the servo bandwidth, and rerun with the assumed masses halved "
        "and doubled; write twin.md, twin.json and twin.png.",
    )
    twin.add_argument("--out", default="twin", help="output folder, replaced whole (default: twin)")
    twin.add_argument("--duration", type=float, help="trajectory duration T [s] (default 10)")
    _urdf_arguments(
        twin,
        "also run a URDF robot with its real inertias (the hard method on the ellipse at its "
        "tool, on the twin and the ideal plant), with --base and --tip",
    )
    _add_limit_margin(
        twin,
        "the margin the last row's hard run plans inside θ1's limits [rad]; auto (default): "
        "the servos' overshoot near a limit × 1.5, measured by the twin",
    )
    twin.add_argument(
        "--config",
        metavar="FILE",
        help="a file of tasks on a kinematic tree (e.g. dual_arm_box.yaml) instead of Set 2: "
        "on the ideal plant, the twin, and the twin inside the margin it measures; twin.md "
        "and twin.json",
    )
    twin.add_argument(
        "--start",
        choices=("trajectory", "current"),
        help="--config: current moves each trajectory to start at its frame's pose at q0",
    )
    twin.add_argument(
        "--keep-going",
        action="store_true",
        help="--config: exit 0 even when the run inside the margin did not pass",
    )
    twin.set_defaults(handler=_twin)

    sim = commands.add_parser(
        "simulate",
        help="simulate one configuration (YAML file and/or flags)",
        description="Simulate one CLIK run and write run.png, timeseries.csv and metrics.json. "
        "Defaults: right arm, the paper's ellipse, DLS, λ² = 1e-3, K_p2, no secondary "
        "objective, ideal plant, 100 Hz. Flags override the --config file.",
        epilog="examples:\n"
        "  pyclik simulate --config examples/paper_set2_kp2.yaml --out results/set2\n"
        "  pyclik simulate --solver pinv --gains kp1 --objective manipulability --beta 10\n"
        "  pyclik simulate --limit joint1=0:0.05 --objective joint_limits --beta 0.5\n"
        "  pyclik simulate --limit joint1=0:0.05 --velocity-limit 1 --solver sns "
        "--priority position,orientation\n"
        "  pyclik simulate --arm left --plant servo --bandwidth 30\n"
        "  pyclik simulate --urdf arm.urdf --base base --tip tool --path waypoints "
        "--points points.csv",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sim.add_argument("--config", help="YAML simulation file (see pyclik.config.build_simulation)")
    sim.add_argument("--out", default="results/simulate", help="output folder")
    sim.add_argument("--arm", choices=("right", "left"), help="which humanoid arm")
    _urdf_arguments(
        sim,
        "a URDF robot instead of the humanoid, with --base and --tip; the task then starts at "
        "the tool's pose at q0 (default mid-limits)",
    )
    _add_waypoint_flags(sim)
    sim.add_argument(
        "--solver",
        choices=("pinv", "dls", "sns", "qp"),
        help="generalised inverse (default dls), or a hard-limit solver: sns (priorities), "
        "qp (weighted)",
    )
    sim.add_argument(
        "--priority",
        metavar="TASKS",
        help="sns/qp tasks in decreasing priority, e.g. position,orientation (default pose)",
    )
    sim.add_argument(
        "--velocity-limit", type=float, help="speed limit of every joint [rad/s] (default none)"
    )
    sim.add_argument(
        "--acceleration-limit", type=float, help="sns/qp: a_max of every joint [rad/s²]"
    )
    sim.add_argument(
        "--gains",
        nargs="+",
        metavar="K",
        help="K_p [1/s]: kp1, kp2, one number, or six (position first)",
    )
    sim.add_argument("--damping-sq", type=float, help="λ² of DLS (λ²_max of sns)")
    sim.add_argument(
        "--objective",
        choices=("none", "manipulability", "joint_limits"),
        help="secondary objective in the null space",
    )
    sim.add_argument("--beta", type=float, default=None, help="gain β of the objective")
    sim.add_argument(
        "--limit",
        action="append",
        metavar="JOINT=LO:HI",
        help="position limit [rad], e.g. joint1=0:0.05 (repeatable)",
    )
    _add_limit_margin(
        sim,
        "plan this far inside every position limit [rad], for the servos' overshoot; auto: "
        "the margin the physics twin measures on this run (--plant mujoco); judged by the "
        "arm's own limits",
    )
    sim.add_argument(
        "--duration",
        type=float,
        help="trajectory duration T [s]: the time the path takes (default 10); see --time",
    )
    sim.add_argument(
        "--time",
        type=float,
        help="simulated time [s] (default T; past T the target holds its end pose)",
    )
    sim.add_argument(
        "--start",
        choices=("trajectory", "current"),
        help="current: move the trajectory to start at the tool's pose at q0",
    )
    sim.add_argument(
        "--keep-going",
        action="store_true",
        help="exit 0 even when the run was degraded, diverged or stalled at a singularity",
    )
    sim.add_argument(
        "--engine",
        choices=("auto", "compiled", "numpy"),
        help="a file of tasks' step: compiled, numpy (Stack.solve: every limit and row) or "
        "auto (compiled where it applies; default)",
    )
    sim.add_argument("--timing", choices=("linear", "quintic"), help="time scaling")
    sim.add_argument("--rate", type=float, help="control rate [Hz]")
    sim.add_argument(
        "--plant",
        choices=("ideal", "servo", "mujoco"),
        help="joint-level plant (mujoco: the physics twin, pyclik[physics])",
    )
    sim.add_argument(
        "--bandwidth", type=float, help="servo or mujoco position-loop bandwidth [rad/s]"
    )
    sim.add_argument(
        "--orientation-feedback",
        choices=("log", "euler"),
        help="orientation error fed back: log map (default) or Euler angles",
    )
    _add_view_flags(
        sim, "show the run live in the browser as it is computed, then replay it (pyclik[view])"
    )
    sim.add_argument(
        "--pace",
        choices=("real", "computed"),
        help="view: stream the run at real time (default) or as fast as it is computed",
    )
    sim.set_defaults(handler=_simulate)

    tun = commands.add_parser(
        "tune",
        help="search K_p, λ² and β (default: the paper's Set 2)",
        description="Search K_p (one position and one orientation gain), λ² and β, "
        "minimising the max or RMS position error with no divergence, no joint-limit "
        "violation and |θ̇| under a bound, candidates run as compiled batches. With Optuna "
        "(pip install 'pyclik[tune]') an Optuna study, TPE by default, feasibility as its "
        "constraints, kept in a database with --storage; without it, or with --sampler "
        "random, a random search in log space refined around the best. Writes tune.png and "
        "tune.csv (and pareto.png, pareto.csv for several --objectives). Default task: Set 2 "
        "(DLS, joint-limit avoidance, θ1 in [0, 0.05] rad) with the paper's K_p1 and K_p2 as "
        "baselines; --config tunes a simulation file with one secondary objective instead.",
    )
    tun.add_argument("--config", help="YAML simulation file (default: the paper's Set 2)")
    tun.add_argument("--out", default="results/tune", help="output folder")
    tun.add_argument(
        "--sampler",
        choices=("tpe", "cmaes", "nsga2", "random"),
        help="Optuna's TPE (the default with Optuna), CMA-ES or NSGA-II, or the random search "
        "(the default without Optuna)",
    )
    tun.add_argument(
        "--samples", type=_positive, default=1000, help="random search: candidates per round"
    )
    tun.add_argument("--rounds", type=_positive, default=3, help="random search: rounds")
    tun.add_argument(
        "--trials",
        type=_positive,
        help="Optuna: trials the study reaches, a resumed run's included (default "
        "--samples × --rounds)",
    )
    tun.add_argument(
        "--chunk-runs",
        type=_positive,
        default=500,
        help="runs per compiled batch, the unit of work --cluster spreads: a round of the "
        "random search or a study's --batch is cut into chunks of this many (default 500)",
    )
    tun.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="run the chunks on Ray: 'local' starts it here, HOST:PORT joins a running "
        "cluster (pip install 'pyclik[cluster]'); the candidates are the same as here",
    )
    tun.add_argument(
        "--batch",
        type=_positive,
        help="Optuna: trials run as one compiled batch and told together; CMA-ES's and "
        "NSGA-II's population; TPE's while it draws its first third of --trials at random, "
        "then at most 20 (default 100)",
    )
    tun.add_argument(
        "--objectives",
        help="Optuna: comma-separated goals of a multi-objective study among position, angle "
        "and joint_speed (default position)",
    )
    tun.add_argument("--storage", help="Optuna: database URL of the study, e.g. sqlite:///tune.db")
    tun.add_argument("--study", help="Optuna: name of the study in --storage")
    tun.add_argument(
        "--resume",
        action="store_true",
        help="Optuna: go on with the stored --study up to --trials",
    )
    tun.add_argument(
        "--report",
        metavar="STUDY",
        help="write the table and figures of STUDY in --storage, running nothing",
    )
    tun.add_argument("--criterion", choices=("max", "rms"), default="max", help="error minimised")
    tun.add_argument(
        "--max-joint-speed", type=float, default=1.0, help="bound on |θ̇| [rad/s] (default 1)"
    )
    tun.add_argument("--seed", type=_non_negative, default=0, help="random seed (≥ 0)")
    tun.add_argument("--top", type=_non_negative, default=10, help="rows of the results table")
    tun.set_defaults(handler=_tune)
    _add_ik(commands)
    _add_examples(commands)
    _add_wholebody(commands)
    _add_crossing(commands)
    _add_plot_and_ros(commands)
    _add_view_and_animate(commands)
    return parser


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: object = None,
    line: str | None = None,
) -> None:
    """Show a warning as the CLI shows its own: one line, ``pyclik: warning: …``."""
    print(f"pyclik: warning: {message}", file=sys.stderr)


@contextmanager
def _one_line_warnings() -> Iterator[None]:
    """While a command runs, the warnings of pyclik and its libraries shown as one line each."""
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        yield


class _Terminated(BaseException):
    """SIGTERM or SIGHUP, raised in the running command as Ctrl-C raises KeyboardInterrupt."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


_ENDING_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _send_again(signum: int) -> None:
    """Send ``signum`` to this process again in a moment (from a thread of its own)."""
    resend = threading.Timer(0.05, os.kill, (os.getpid(), signum))
    resend.daemon = True
    resend.start()


def _in_numba(frame: FrameType | None) -> bool:
    """Whether ``frame`` runs numba's or llvmlite's code, or is called by it."""
    while frame is not None:
        if frame.f_globals.get("__name__", "").startswith(("numba.", "llvmlite.")):
            return True
        frame = frame.f_back
    return False


def _end_by_exception(signum: int, frame: FrameType | None) -> None:
    """Raise the exception of ``signum`` in the command, unless numba is at work.

    An exception raised as numba compiles or loads a kernel can leave llvmlite broken (a
    crash at exit) or vanish (in llvmlite's callbacks from C, which swallow it): the
    signal is then sent again, to be raised once numba is done.
    """
    if _in_numba(frame):
        _send_again(signum)
    elif signum == signal.SIGINT:
        raise KeyboardInterrupt
    else:
        raise _Terminated(signum)


@contextmanager
def _signals_as_exceptions() -> Iterator[None]:
    """While a command runs, Ctrl-C, SIGTERM and SIGHUP end it by an exception.

    So the command removes its temporary folder and closes its view, which the default
    action of SIGTERM and SIGHUP (the process killed at once) left behind. A signal the
    caller ignores (``nohup``) stays ignored; off the main thread, where Python takes no
    signals, nothing changes. An exception that Python could not raise (in a ``__del__``
    or a callback from C) is sent again as its signal.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    replaced = {
        signum: signal.signal(signum, _end_by_exception)
        for signum in _ENDING_SIGNALS
        if signal.getsignal(signum) in (signal.SIG_DFL, signal.default_int_handler)
    }
    unraisable_hook = sys.unraisablehook

    def signal_again(unraisable: sys.UnraisableHookArgs) -> None:
        swallowed = unraisable.exc_value
        if isinstance(swallowed, _Terminated):
            _send_again(swallowed.signum)
        elif isinstance(swallowed, KeyboardInterrupt):
            _send_again(signal.SIGINT)
        else:
            unraisable_hook(unraisable)

    sys.unraisablehook = signal_again
    try:
        yield
    finally:
        sys.unraisablehook = unraisable_hook
        for signum, previous in replaced.items():
            signal.signal(signum, previous)


def _let_go_of_stdout() -> None:
    """Write what stdout holds; if it cannot be written (closed pipe, full disk), drop it.

    Python would try again at exit, and print a traceback there.
    """
    try:
        sys.stdout.flush()
    except OSError:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), sys.stdout.fileno())


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pyclik`` console script; returns the exit status.

    0 on success; 1 for a simulated run whose verdict is degraded, diverged or stalled
    (unless ``--keep-going``; tracked and limited pass) or an ``ik`` target with no
    solution found;
    2 for every error, as one line on stderr, a full disk (or stdout on one) included;
    130 on Ctrl-C, 143 on SIGTERM, 129 on SIGHUP (128 + the signal), each after removing the
    command's temporary files; 141 when stdout was closed (``pyclik … | head``). None of
    these prints a traceback.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if getattr(args, "objective", None) not in (None, "none") and args.beta is None:
            parser.error("--objective needs --beta")
        with _signals_as_exceptions(), _one_line_warnings():
            status: int = args.handler(args)
        sys.stdout.flush()
    except IkFailedError as exc:
        print(f"pyclik: {exc}", file=sys.stderr)
        return 1
    except PyclikError as exc:
        print(f"pyclik: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(file=sys.stderr)
        return 130
    except _Terminated as exc:
        return 128 + exc.signum
    except BrokenPipeError:
        _let_go_of_stdout()
        return 141
    except OSError as exc:  # stdout on a full disk; --out names itself (replace_folder)
        _let_go_of_stdout()
        print(f"pyclik: error: cannot write the output ({describe(exc)})", file=sys.stderr)
        return 2
    return status


if __name__ == "__main__":
    sys.exit(main())
