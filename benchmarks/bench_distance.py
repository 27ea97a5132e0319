"""The shapes' signed distances and Jacobian rows, beside coal's distances, in one run.

Per pair type (capsule–capsule, capsule–sphere, capsule–box, sphere–sphere, sphere–box),
on one set of seeded random poses (segments, centres and box rotations drawn around the
origin, radii such that about a third of the pairs penetrate):

- ``pyclik, compiled loop``: the pair's kernel of :mod:`pyclik.geometry.distance_kernels`
  then :func:`~pyclik.geometry.distance_kernels.distance_jacobian_row` (two frame Jacobians
  of ``--columns`` columns, Talos's n_v with its floating base by default), per pose, in a
  compiled loop over the poses: what a compiled collision limit pays per pair;
- ``pyclik kernel from Python``: the pair's kernel alone called from Python (numba's
  dispatch included), one call per pose;
- ``pyclik checked, from Python``: the checked function of :mod:`pyclik.geometry.distance`;
- ``coal, its own timer``: ``coal.ComputeDistance`` with ``enable_timings``, the CPU time
  coal measures inside the call (its default tolerances, signed distance on);
- ``coal from Python``: the same call timed from Python, with the ``DistanceResult.clear``
  it needs (a result keeps the least distance of the calls it was given).

The timings from Python are medians over every pose, ``--repeats`` times; the compiled loop's
the median over ``--rounds`` passes over the poses, per pose. ``differ by`` is the largest
gap between pyclik's and coal's distances over the poses.

Run ``python benchmarks/bench_distance.py`` (``--poses 50 --rounds 5 --no-write`` for a
smoke test); it needs coal (the ``bench`` extra). The table is written into
``docs/benchmarks.md``, section ``bench_distance``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import coal
import numpy as np

from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik._jit import jit
from pyclik.geometry import distance
from pyclik.geometry import distance_kernels as kernels
from pyclik.typing import FloatArray

TALOS_COLUMNS = 38
"""Talos's n_v: 32 joints and a floating base's 6."""


@dataclass(frozen=True)
class Poses:
    """``count`` seeded pairs of every shape: two segments, two radii, a box."""

    starts_a: FloatArray
    ends_a: FloatArray
    radii_a: FloatArray
    starts_b: FloatArray
    ends_b: FloatArray
    radii_b: FloatArray
    box_centres: FloatArray
    box_rotations: FloatArray
    box_half_extents: FloatArray

    @classmethod
    def draw(cls, count: int, seed: int) -> Poses:
        """``count`` poses from ``seed``: normal points, uniform radii, QR rotations."""
        rng = np.random.default_rng(seed)
        rotations = np.linalg.qr(rng.normal(size=(count, 3, 3)))[0]
        rotations[np.linalg.det(rotations) < 0, :, 0] *= -1.0
        points = rng.normal(size=(4, count, 3)) * 0.3
        radii = rng.uniform(0.02, 0.15, (2, count))
        return cls(
            points[0],
            points[1],
            radii[0],
            points[2],
            points[3],
            radii[1],
            rng.normal(size=(count, 3)) * 0.2,
            np.ascontiguousarray(rotations),
            rng.uniform(0.05, 0.25, (count, 3)),
        )


@jit
def _loop(
    pair: int,
    poses: Any,
    pose_a: FloatArray,
    jacobian_a: FloatArray,
    pose_b: FloatArray,
    jacobian_b: FloatArray,
    result: FloatArray,
    row: FloatArray,
) -> float:
    """Every pose's distance of ``pair`` (an index of :data:`PAIRS`) and its row; their sum."""
    (starts_a, ends_a, radii_a, starts_b, ends_b, radii_b, centres, rotations, half) = poses
    total = 0.0
    for k in range(starts_a.shape[0]):
        if pair == 0:
            kernels.capsule_capsule(
                starts_a[k], ends_a[k], radii_a[k], starts_b[k], ends_b[k], radii_b[k], result
            )
        elif pair == 1:
            kernels.capsule_sphere(
                starts_a[k], ends_a[k], radii_a[k], starts_b[k], radii_b[k], result
            )
        elif pair == 2:
            kernels.capsule_box(
                starts_a[k], ends_a[k], radii_a[k], centres[k], rotations[k], half[k], result
            )
        elif pair == 3:
            kernels.sphere_sphere(starts_a[k], radii_a[k], starts_b[k], radii_b[k], result)
        else:
            kernels.sphere_box(starts_a[k], radii_a[k], centres[k], rotations[k], half[k], result)
        kernels.distance_jacobian_row(result, pose_a, jacobian_a, pose_b, jacobian_b, row)
        total += result[kernels.DISTANCE] + row[0]
    return total


PAIRS = ("capsule–capsule", "capsule–sphere", "capsule–box", "sphere–sphere", "sphere–box")
"""The pair types, in the order of :func:`_loop`'s index."""


def pyclik_calls(poses: Poses, pair: int) -> tuple[Callable[[int], object], Callable[[int], float]]:
    """The pair's kernel and its checked function, each a call on pose ``k``."""
    p = poses
    result = np.empty(kernels.RESULT_SIZE)
    box = (p.box_centres, p.box_rotations, p.box_half_extents)

    def kernel(k: int) -> object:
        start, end, radius = p.starts_a[k], p.ends_a[k], p.radii_a[k]
        other, other_end, other_radius = p.starts_b[k], p.ends_b[k], p.radii_b[k]
        centre, rotation, half = p.box_centres[k], p.box_rotations[k], p.box_half_extents[k]
        if pair == 0:
            kernels.capsule_capsule(start, end, radius, other, other_end, other_radius, result)
        elif pair == 1:
            kernels.capsule_sphere(start, end, radius, other, other_radius, result)
        elif pair == 2:
            kernels.capsule_box(start, end, radius, centre, rotation, half, result)
        elif pair == 3:
            kernels.sphere_sphere(start, radius, other, other_radius, result)
        else:
            kernels.sphere_box(start, radius, centre, rotation, half, result)
        return result

    def checked(k: int) -> float:
        if pair == 0:
            found = distance.capsule_capsule_distance(
                p.starts_a[k], p.ends_a[k], p.radii_a[k], p.starts_b[k], p.ends_b[k], p.radii_b[k]
            )
        elif pair == 1:
            found = distance.capsule_sphere_distance(
                p.starts_a[k], p.ends_a[k], p.radii_a[k], p.starts_b[k], p.radii_b[k]
            )
        elif pair == 2:
            found = distance.capsule_box_distance(
                p.starts_a[k], p.ends_a[k], p.radii_a[k], *(b[k] for b in box)
            )
        elif pair == 3:
            found = distance.sphere_sphere_distance(
                p.starts_a[k], p.radii_a[k], p.starts_b[k], p.radii_b[k]
            )
        else:
            found = distance.sphere_box_distance(p.starts_a[k], p.radii_a[k], *(b[k] for b in box))
        return found.distance

    return kernel, checked


def frame_along(direction: FloatArray) -> FloatArray:
    """A rotation whose z axis is ``direction`` (coal's capsule lies along its frame's z)."""
    z = direction / np.linalg.norm(direction)
    x = np.cross(np.eye(3)[int(np.argmin(np.abs(z)))], z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def coal_shapes(poses: Poses, pair: int, k: int) -> tuple[Any, Any, Any, Any]:
    """Pose ``k`` of ``pair`` as coal's two geometries and placements."""
    p = poses

    def capsule(start: FloatArray, end: FloatArray, radius: float) -> tuple[Any, Any]:
        # coal.Capsule takes the radius and the full length of the segment.
        shape = coal.Capsule(radius, float(np.linalg.norm(end - start)))
        return shape, coal.Transform3s(frame_along(end - start), (start + end) / 2)

    def sphere(centre: FloatArray, radius: float) -> tuple[Any, Any]:
        return coal.Sphere(radius), coal.Transform3s(np.eye(3), centre)

    def box() -> tuple[Any, Any]:
        # coal.Box takes full sizes.
        shape = coal.Box(*(2.0 * p.box_half_extents[k]))
        return shape, coal.Transform3s(p.box_rotations[k], p.box_centres[k])

    if pair in (0, 1, 2):
        first = capsule(p.starts_a[k], p.ends_a[k], p.radii_a[k])
    else:
        first = sphere(p.starts_a[k], p.radii_a[k])
    if pair == 0:
        second = capsule(p.starts_b[k], p.ends_b[k], p.radii_b[k])
    elif pair in (1, 3):
        second = sphere(p.starts_b[k], p.radii_b[k])
    else:
        second = box()
    return first[0], first[1], second[0], second[1]


def per_call_us(call: Callable[[int], object], count: int, repeats: int) -> float:
    """The median time of one ``call(k)`` from Python over every pose, ``repeats`` times [µs]."""
    call(0)  # compilation, caches
    times = []
    for _ in range(repeats):
        for k in range(count):
            started = time.perf_counter_ns()
            call(k)
            times.append(time.perf_counter_ns() - started)
    return float(np.median(times)) / 1e3


def measure(poses: Poses, pair: int, columns: int, rounds: int, repeats: int) -> str:
    """One pair type's timings and agreement with coal, as a table row."""
    count = len(poses.radii_a)
    rng = np.random.default_rng(1)
    frames = (np.eye(4), rng.normal(size=(6, columns)), np.eye(4), rng.normal(size=(6, columns)))
    result, row = np.empty(kernels.RESULT_SIZE), np.empty(columns)
    arrays = tuple(vars(poses).values())
    _loop(pair, arrays, *frames, result, row)
    passes = []
    for _ in range(rounds):
        started = time.perf_counter_ns()
        _loop(pair, arrays, *frames, result, row)
        passes.append((time.perf_counter_ns() - started) / count)
    compiled_us = float(np.median(passes)) / 1e3

    kernel, checked = pyclik_calls(poses, pair)
    kernel_us = per_call_us(kernel, count, repeats)
    checked_us = per_call_us(checked, count, repeats)

    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    request.enable_timings = True
    found = coal.DistanceResult()
    shapes = [coal_shapes(poses, pair, k) for k in range(count)]
    functors = [coal.ComputeDistance(s[0], s[2]) for s in shapes]

    def coal_call(k: int) -> float:
        # A result keeps the least distance of every call it is given: cleared each time.
        found.clear()
        functors[k](shapes[k][1], shapes[k][3], request, found)
        return float(found.min_distance)

    coal_python_us = per_call_us(coal_call, count, repeats)
    inside = []
    gap = 0.0
    for k in range(count):
        coal_distance = coal_call(k)
        inside.append(found.timings.user)
        gap = max(gap, abs(coal_distance - checked(k)))
    return (
        f"| {PAIRS[pair]} | {compiled_us:.3f} µs | {kernel_us:.2f} µs | {checked_us:.1f} µs "
        f"| {float(np.median(inside)):.3f} µs | {coal_python_us:.2f} µs | {gap:.1e} m |"
    )


HEADER = (
    "| pair | pyclik distance + row, compiled loop | pyclik kernel from Python "
    "| pyclik checked, from Python | coal, its own timer | coal from Python | differ by |\n"
    "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"
)


def main(argv: list[str] | None = None) -> None:
    """Measure every pair type; print the table and write it into the docs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=1000, help="seeded poses per pair type")
    parser.add_argument("--rounds", type=int, default=200, help="passes of the compiled loop")
    parser.add_argument("--repeats", type=int, default=5, help="passes of the Python calls")
    parser.add_argument(
        "--columns", type=int, default=TALOS_COLUMNS, help="n_v of the Jacobians (row length)"
    )
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    section = open_section(
        args, "bench_distance", "python benchmarks/bench_distance.py", argv, packages=("coal",)
    )
    poses = Poses.draw(args.poses, 2026)
    rows = [
        measure(poses, pair, args.columns, args.rounds, args.repeats) for pair in range(len(PAIRS))
    ]
    penetrating = sum(
        distance.capsule_capsule_distance(*pair).distance < 0
        for pair in zip(
            poses.starts_a,
            poses.ends_a,
            poses.radii_a,
            poses.starts_b,
            poses.ends_b,
            poses.radii_b,
            strict=True,
        )
    )
    section.publish(
        "\n".join([HEADER, *rows]),
        f"{args.poses:,} seeded poses per pair type ({penetrating:,} capsule pairs "
        f"penetrating), rows of {args.columns} columns; the compiled loop's median over "
        f"{args.rounds} passes, the calls' over {args.repeats} passes.",
    )


if __name__ == "__main__":
    main()
