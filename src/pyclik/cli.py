"""The ``pyclik`` command line: ``reproduce`` the paper, ``simulate`` one configuration."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from pyclik.config import SimulationSetup, build_simulation, load_simulation
from pyclik.errors import PyclikError
from pyclik.files import read_yaml
from pyclik.paper.humanoid import HumanoidDimensions
from pyclik.paper.reproduce import reproduce
from pyclik.paper.runs import ExperimentSettings, paper_betas
from pyclik.paper.set2_tuning import set2_tuning
from pyclik.plotting import plot_run, plot_solver_comparison, plot_tuning
from pyclik.sim.runlog import read_run_csv
from pyclik.sim.simulation import simulate
from pyclik.tuning import factory_from, tune


def _progress(line: str) -> None:
    print(f"  {line}", file=sys.stderr, flush=True)


def _reproduce(args: argparse.Namespace) -> int:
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
    out = Path(args.out)
    print(f"Reproducing the paper's simulation sets into {out}/ …", file=sys.stderr)
    result = reproduce(out, settings, _progress, sweep=not args.no_sweep, floor=not args.no_floor)
    print(f"\nClaims (details in {out / 'report.md'}):")
    for claim in result.claims:
        verdict = "holds" if claim.holds else "DOES NOT HOLD"
        print(f"  {claim.key:>2}  {verdict:<13} {claim.statement}")
    figures = ("fig4_set1.png", "fig5_set2_kp1.png", "fig6_set2_kp2.png")
    print(f"\nFigures: {', '.join(str(out / name) for name in figures)}")
    print(f"Metrics: {out / 'metrics.json'}   wall time {result.wall_time:.1f} s")
    return 0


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
        ("trajectory", "duration"): args.duration,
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
    if args.gains is not None:
        sections["controller"]["gains"] = (
            args.gains[0]
            if len(args.gains) == 1 and args.gains[0] in ("kp1", "kp2")
            else [float(g) for g in args.gains]
            if len(args.gains) > 1
            else float(args.gains[0])
        )
    if args.priority is not None:
        sections["controller"]["tasks"] = [name.strip() for name in args.priority.split(",")]
    if args.objective is not None:
        sections["controller"]["objectives"] = (
            [] if args.objective == "none" else [{"type": args.objective, "beta": args.beta}]
        )
    if args.limit:
        limits = {}
        for item in args.limit:
            name, _, bounds = item.partition("=")
            low, _, high = bounds.partition(":")
            try:
                limits[name] = [float(low), float(high)]
            except ValueError:
                raise PyclikError(
                    f"--limit: expected JOINT=LOWER:UPPER in rad (e.g. joint1=0:0.05), got {item!r}"
                ) from None
        sections["model"]["limits"] = limits
    return sections


def _simulate(args: argparse.Namespace) -> int:
    data: Any = read_yaml(Path(args.config)) if args.config else {}
    source = args.config or "<command line>"
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise PyclikError(
            f"{source}: expected a mapping at the top level, got {type(data).__name__}"
        )
    for section, values in _overrides(args).items():
        if values:
            merged = data.get(section) or {}
            if not isinstance(merged, dict):
                raise PyclikError(f"{source}: {section}: expected a mapping, got {merged!r}")
            data[section] = {**merged, **values}
    setup = build_simulation(data, source)
    started = time.perf_counter()
    result = simulate(
        setup.controller,
        setup.trajectory,
        setup.q0,
        plant=setup.plant,
        rate_hz=setup.rate_hz,
        label=setup.label,
    )
    elapsed = time.perf_counter() - started
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    metrics = result.metrics()
    plot_run(result, out / "run.png", title=f"{setup.label}: {setup.controller.chain.name}")
    result.write_csv(out / "timeseries.csv")
    (out / "metrics.json").write_text(json.dumps(metrics.to_dict(), indent=2) + "\n")
    print(f"Simulated {result.time[-1]:g} s at {setup.rate_hz:g} Hz in {elapsed:.2f} s")
    m = metrics
    print(
        f"  position error   max {m.position_error_max:.3e} m    RMS {m.position_error_rms:.3e} m"
    )
    print(f"  geodesic error   max {m.angle_error_max:.3e} rad  RMS {m.angle_error_rms:.3e} rad")
    print(f"  manipulability   min {m.manipulability_min:.4g}")
    print(
        f"  limit violations {m.limit_violation_samples} samples, "
        f"worst {m.worst_limit_excess:.3g} rad"
    )
    print(f"Wrote {out / 'run.png'}, {out / 'timeseries.csv'}, {out / 'metrics.json'}")
    return 0


def _progress_bar(done: int, total: int) -> None:
    width = 30
    filled = round(width * done / total)
    end = "\n" if done == total else ""
    bar = "#" * filled + "." * (width - filled)
    print(f"\r  tune [{bar}] {done}/{total} runs", end=end, file=sys.stderr, flush=True)


def _tune(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    if args.config:
        setup = load_simulation(Path(args.config))
        title = f"{setup.label} tuning"
        result = tune(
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
            progress=_progress_bar,
        )
    else:
        title = "Set 2 tuning"
        settings = replace(
            ExperimentSettings(),
            tune_samples=args.samples,
            tune_rounds=args.rounds,
            tune_max_joint_speed=args.max_joint_speed,
        )
        beta = paper_betas(settings)["joint_limits"]
        result = set2_tuning(
            settings, beta, _progress_bar, criterion=args.criterion, seed=args.seed
        )
    elapsed = time.perf_counter() - started
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plot_tuning(result, out / "tune.png", title)
    result.write_csv(out / "tune.csv")
    print(f"{len(result.candidates)} candidates in {elapsed:.1f} s; {title}")
    header = f"  {'':<8}{'K_p pos':>9}{'K_p rot':>9}{'λ²':>10}{'β':>10}{'max [m]':>11}"
    print(header + f"{'RMS [m]':>11}{'outside':>9}{'max|θ̇|':>9}")
    for row in [*result.baselines, *result.ranked()[: args.top]]:
        print(
            f"  {row.label:<8}{row.gains[0]:>9.3g}{row.gains[3]:>9.3g}{row.damping_sq:>10.3g}"
            f"{row.beta:>10.3g}{row.position_error_max:>11.3e}{row.position_error_rms:>11.3e}"
            f"{row.limit_violation_samples:>9}{row.max_joint_speed:>9.3f}"
        )
    if result.best is None:
        print("No feasible candidate: widen the search or relax --max-joint-speed.")
    print(f"Wrote {out / 'tune.png'}, {out / 'tune.csv'}")
    return 0


def _beta(setup: SimulationSetup) -> float:
    """β of the given controller's objectives (tuning gives them all one β)."""
    gains = {objective.gain for objective in setup.controller.objectives}
    if len(gains) != 1:
        raise PyclikError(
            f"{setup.label}: expected exactly one secondary objective to tune β for, got "
            f"{len(setup.controller.objectives)} with gains {sorted(gains)}"
        )
    return gains.pop()


def _plot(args: argparse.Namespace) -> int:
    runs = [read_run_csv(Path(path)) for path in args.runs]
    if len(runs) > 2:
        raise PyclikError(f"plot: expected one or two CSV files, got {len(runs)}")
    first = Path(args.runs[0])
    if len(runs) == 1:
        out = Path(args.out) if args.out else first.with_suffix(".png")
        plot_run(runs[0], out)
    else:
        out = Path(args.out or first.with_name(f"{first.stem}_vs_{Path(args.runs[1]).stem}.png"))
        plot_solver_comparison(runs[0], runs[1], out, f"{runs[0].label} vs {runs[1].label}")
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

    overrides = {"arms_file": args.arms, "motion": args.motion, "log_dir": args.log_dir}
    return run_controller({k: v for k, v in overrides.items() if v}, _ros_args(args))


def _ros_sim_hw(args: argparse.Namespace) -> int:
    from pyclik.ros.sim_hw import run_sim_hw

    return run_sim_hw({"arms_file": args.arms} if args.arms else {}, _ros_args(args))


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
        epilog="example:\n  pyclik ros controller --motion examples/motions/paper_ellipse.yaml "
        "--log-dir runs -p rate_hz:=100",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    controller.add_argument("--motion", help="motion file to run once joint states arrive")
    controller.add_argument("--log-dir", help="folder for one CSV per arm and motion")
    sim = nodes.add_parser(
        "sim-hw",
        help="simulated inner position loops (first-order servo) publishing /joint_states",
        description="Run the simulated hardware node (parameters: pyclik.ros.sim_hw).",
        epilog="example:\n  pyclik ros sim-hw -p bandwidth:=30 -p rate_hz:=500",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    for node, handler in ((controller, _ros_controller), (sim, _ros_sim_hw)):
        node.add_argument("--arms", help="arms file: models and controllers (pyclik.ros.arms)")
        node.add_argument(
            "-p", "--param", action="append", metavar="NAME:=VALUE", help="ROS parameter"
        )
        node.add_argument("--params-file", help="ROS parameter YAML file")
        node.set_defaults(handler=handler)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``pyclik`` command."""
    parser = argparse.ArgumentParser(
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
    rep.set_defaults(handler=_reproduce)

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
        "  pyclik simulate --arm left --plant servo --bandwidth 30",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sim.add_argument("--config", help="YAML simulation file (see pyclik.config.build_simulation)")
    sim.add_argument("--out", default="results/simulate", help="output folder")
    sim.add_argument("--arm", choices=("right", "left"), help="which humanoid arm")
    sim.add_argument(
        "--solver",
        choices=("pinv", "dls", "sns", "qp"),
        help="generalised inverse (default dls), or a hard-limit solver: sns (priorities), "
        "qp (weighted, daqp)",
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
    sim.add_argument("--duration", type=float, help="trajectory duration T [s]")
    sim.add_argument("--timing", choices=("linear", "quintic"), help="time scaling")
    sim.add_argument("--rate", type=float, help="control rate [Hz]")
    sim.add_argument("--plant", choices=("ideal", "servo"), help="joint-level plant")
    sim.add_argument("--bandwidth", type=float, help="servo plant bandwidth [rad/s]")
    sim.add_argument(
        "--orientation-feedback",
        choices=("log", "euler"),
        help="orientation error fed back: log map (default) or Euler angles",
    )
    sim.set_defaults(handler=_simulate)

    tun = commands.add_parser(
        "tune",
        help="search K_p, λ² and β (default: the paper's Set 2)",
        description="Random search in log space over K_p (one position and one orientation "
        "gain), λ² and β, refined around the best, minimising the max or RMS position error "
        "with no joint-limit violation and |θ̇| under a bound. Writes tune.png and tune.csv. "
        "Default task: Set 2 (DLS, joint-limit avoidance, θ1 in [0, 0.05] rad) with the "
        "paper's K_p1 and K_p2 as baselines; --config tunes a simulation file with one "
        "secondary objective instead.",
    )
    tun.add_argument("--config", help="YAML simulation file (default: the paper's Set 2)")
    tun.add_argument("--out", default="results/tune", help="output folder")
    tun.add_argument("--samples", type=int, default=1000, help="candidates per round")
    tun.add_argument("--rounds", type=int, default=3, help="search rounds")
    tun.add_argument("--criterion", choices=("max", "rms"), default="max", help="error minimised")
    tun.add_argument(
        "--max-joint-speed", type=float, default=1.0, help="bound on |θ̇| [rad/s] (default 1)"
    )
    tun.add_argument("--seed", type=int, default=0, help="random seed")
    tun.add_argument("--top", type=int, default=10, help="rows of the results table")
    tun.set_defaults(handler=_tune)
    _add_plot_and_ros(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pyclik`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "objective", None) not in (None, "none") and args.beta is None:
        parser.error("--objective needs --beta")
    try:
        status: int = args.handler(args)
    except PyclikError as exc:
        print(f"pyclik: error: {exc}", file=sys.stderr)
        return 2
    return status


if __name__ == "__main__":
    sys.exit(main())
