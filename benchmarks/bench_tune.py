"""Optuna's TPE and CMA-ES against pyclik's random search at equal budget: best feasible error.

Two tuning problems, each searched by every sampler with every seed, the same number of
candidates each (``--trials``, 3,000 by default):

- ``Set 2``: the paper's right arm on the ellipse, DLS with joint-limit avoidance, θ1 kept
  in [0, 0.05] rad, |θ̇| ≤ 1 rad/s (:func:`pyclik.paper.set2_tuning.set2_tuning`);
- ``Panda circle``: the Franka Panda (example-robot-data's URDF, base to hand, every URDF
  position limit) tracking a 0.15 m circle in 5 s from mid-range, DLS with joint-limit
  avoidance, |θ̇| ≤ 2 rad/s, below the Panda's slowest URDF velocity limit (2.175 rad/s);
  the simulation file ``pyclik tune --config`` would take.

The samplers: ``tpe`` and ``cmaes`` (Optuna studies in memory, batches of ``--batch``
trials) and ``random`` (the random search of ``--rounds`` rounds, refining around the best,
what ``pyclik tune`` runs without Optuna). The table gives each run's best feasible max
position error, its feasible share and its wall time; the goal of issue 25 is TPE's error ≤
random search's on both problems for every seed.

Run ``python benchmarks/bench_tune.py`` (``make bench-tune``; ``--trials 300 --seeds 1
--no-write`` for a smoke test); the table is written into ``docs/benchmarks.md``, section
``bench_tune``. Wall times on a shared machine are indicative only.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik.config import load_simulation
from pyclik.paper.runs import ExperimentSettings, paper_betas
from pyclik.paper.set2_tuning import set2_tuning
from pyclik.stress_stack import example_robot
from pyclik.tuning import StudyOptions, TuneResult, factory_from, tune

SAMPLERS = ("tpe", "cmaes", "random")
"""The searches compared, Optuna's first."""

PANDA_SPEED_BOUND = 2.0
"""|θ̇| bound of the Panda problem [rad/s]: under its slowest URDF velocity limit."""

PANDA_CIRCLE = """\
model: {{urdf: {urdf}, base: panda_link0, tip: panda_hand}}
trajectory: {{path: circle, radius: 0.15, duration: 5}}
controller: {{solver: dls, objectives: [{{type: joint_limits, beta: 0.05}}]}}
simulation: {{rate_hz: 100, label: Panda circle, start: current}}
"""
"""The Panda problem as a simulation file: q0 mid-range, the circle starting at the tool."""

Search = Callable[[str, int, int, int, int], TuneResult]
"""``(sampler, seed, trials, batch, rounds) -> result``: one problem searched once."""


@dataclass(frozen=True)
class Outcome:
    """One search of one problem.

    Attributes:
        problem: Its name.
        sampler: ``tpe``, ``cmaes`` or ``random``.
        seed: The search's seed.
        best: Best feasible max position error [m], None if no candidate was feasible.
        feasible: Feasible candidates over all [fraction].
        seconds: Wall time of the search [s].
    """

    problem: str
    sampler: str
    seed: int
    best: float | None
    feasible: float
    seconds: float


def _study(sampler: str, trials: int, batch: int) -> StudyOptions | None:
    return None if sampler == "random" else StudyOptions(sampler, trials=trials, batch=batch)


def set2_search(sampler: str, seed: int, trials: int, batch: int, rounds: int) -> TuneResult:
    """Set 2 searched once (the random search: ``trials / rounds`` candidates a round)."""
    settings = replace(ExperimentSettings(), tune_samples=trials // rounds, tune_rounds=rounds)
    beta = paper_betas(settings)["joint_limits"]
    return set2_tuning(settings, beta, seed=seed, study=_study(sampler, trials, batch))


def panda_search(folder: Path) -> Search | None:
    """The Panda problem's search, None without example-robot-data's wheel."""
    urdf = example_robot("panda_description/urdf/panda.urdf")
    if urdf is None:
        return None
    config = folder / "panda_circle.yaml"
    config.write_text(PANDA_CIRCLE.format(urdf=urdf))
    setup = load_simulation(config)

    def search(sampler: str, seed: int, trials: int, batch: int, rounds: int) -> TuneResult:
        return tune(
            factory_from(setup.controller),
            setup.trajectory,
            setup.q0,
            plant=setup.plant,
            rate_hz=setup.rate_hz,
            samples=trials // rounds,
            rounds=rounds,
            max_joint_speed=PANDA_SPEED_BOUND,
            seed=seed,
            study=_study(sampler, trials, batch),
        )

    return search


def measure(
    problem: str, search: Search, sampler: str, seed: int, sizes: argparse.Namespace
) -> Outcome:
    """Run one search and keep its best feasible error, feasible share and wall time."""
    started = time.perf_counter()
    result = search(sampler, seed, sizes.trials, sizes.batch, sizes.rounds)
    seconds = time.perf_counter() - started
    best = None if result.best is None else result.best.position_error_max
    share = sum(c.feasible for c in result.candidates) / len(result.candidates)
    return Outcome(problem, sampler, seed, best, share, seconds)


def _error(value: float | None) -> str:
    return "none feasible" if value is None else f"{value * 1e3:.3f} mm"


def markdown(outcomes: list[Outcome], problems: list[str], missing: list[str]) -> str:
    """The table of best errors per problem and seed, the goal's verdict and the times."""
    seeds = sorted({o.seed for o in outcomes})
    found = {(o.problem, o.sampler, o.seed): o for o in outcomes}
    lines = [
        "| problem | seed | TPE | CMA-ES | random search | TPE ≤ random |",
        "| --- | ---: | ---: | ---: | ---: | :---: |",
    ]
    verdicts = []
    for problem in problems:
        for seed in seeds:
            runs = [found[problem, sampler, seed] for sampler in SAMPLERS]
            tpe, random = runs[0].best, runs[2].best
            kept = tpe is not None and (random is None or tpe <= random)
            verdicts.append(kept)
            cells = " | ".join(f"{_error(r.best)} ({r.feasible:.0%} feasible)" for r in runs)
            lines.append(f"| {problem} | {seed} | {cells} | {'yes' if kept else 'no'} |")
    lines += [
        "",
        "| sampler | median wall time per search | ratio to the random search |",
        "| --- | ---: | ---: |",
    ]
    medians = {
        sampler: statistics.median(o.seconds for o in outcomes if o.sampler == sampler)
        for sampler in SAMPLERS
    }
    for sampler in SAMPLERS:
        ratio = medians[sampler] / medians["random"]
        lines.append(f"| {sampler} | {medians[sampler]:.1f} s | {ratio:.1f}× |")
    met = sum(verdicts)
    lines += [
        "",
        f"Goal (TPE's best feasible error ≤ the random search's, every problem and seed): "
        f"{'met' if all(verdicts) else 'not met'}, {met} of {len(verdicts)}.",
    ]
    if missing:
        lines.append(f"Not run: {', '.join(missing)} (example-robot-data not installed).")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Search every problem with every sampler and seed, print and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=3000, help="candidates per search")
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0, 1, … per sampler")
    parser.add_argument("--batch", type=int, default=100, help="Optuna: trials per batch")
    parser.add_argument("--rounds", type=int, default=3, help="random search: rounds")
    add_page_arguments(parser)
    arguments = parser.parse_args(argv)
    section = open_section(
        arguments,
        "bench_tune",
        "python benchmarks/bench_tune.py",
        argv,
        packages=("optuna", "cmaes"),
    )
    with tempfile.TemporaryDirectory() as folder:
        problems: dict[str, Search] = {"Set 2": set2_search}
        panda = panda_search(Path(folder))
        missing = [] if panda is not None else ["Panda circle"]
        if panda is not None:
            problems["Panda circle"] = panda
        outcomes = []
        runs = len(problems) * arguments.seeds * len(SAMPLERS)
        for problem, search in problems.items():
            for seed in range(arguments.seeds):
                for sampler in SAMPLERS:
                    outcome = measure(problem, search, sampler, seed, arguments)
                    outcomes.append(outcome)
                    print(
                        f"  [{len(outcomes)}/{runs}] {problem}, {sampler}, seed {seed}: "
                        f"{_error(outcome.best)} in {outcome.seconds:.1f} s",
                        file=sys.stderr,
                        flush=True,
                    )
    section.publish(
        markdown(outcomes, list(problems), missing),
        f"{arguments.trials:,} candidates per search, {arguments.seeds} seeds, Optuna's in "
        f"batches of {arguments.batch}, the random search in {arguments.rounds} rounds; best "
        "feasible max position error (share of the candidates feasible).",
    )


if __name__ == "__main__":
    main()
