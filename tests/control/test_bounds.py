"""The velocity box: numpy reference and kernel agree, never empty, never outward, braking."""

from __future__ import annotations

import numpy as np
import pytest

from pyclik.control.bounds import compiled_velocity_box, velocity_box
from pyclik.errors import InvalidInputError

N = 7
DT = 0.01


def random_state(rng: np.random.Generator) -> dict[str, np.ndarray]:
    q_min = -rng.uniform(0.0, 2.0, N)
    q_max = q_min + rng.uniform(0.0, 3.0, N)
    span = q_max - q_min
    return {
        # A third of the joints start outside their limits.
        "q": q_min + span * rng.uniform(-0.3, 1.3, N),
        "q_min": q_min,
        "q_max": q_max,
        "v_max": rng.uniform(0.1, 3.0, N),
        "a_max": rng.uniform(0.5, 50.0, N),
        "previous_velocity": rng.uniform(-4.0, 4.0, N),
    }


@pytest.mark.parametrize("seed", range(300))
def test_box_is_never_empty_and_kernel_equals_reference(seed: int) -> None:
    state = random_state(np.random.default_rng(seed))
    q = state.pop("q")
    lower, upper = velocity_box(
        q,
        state["q_min"],
        state["q_max"],
        state["v_max"],
        DT,
        previous_velocity=state["previous_velocity"],
        a_max=state["a_max"],
    )
    compiled = compiled_velocity_box(
        q,
        state["q_min"],
        state["q_max"],
        state["v_max"],
        DT,
        previous_velocity=state["previous_velocity"],
        a_max=state["a_max"],
    )
    assert np.all(lower <= upper)
    np.testing.assert_allclose(compiled[0], lower, atol=1e-15)
    np.testing.assert_allclose(compiled[1], upper, atol=1e-15)
    assert np.all(np.abs(lower) <= state["v_max"] + 1e-15)
    assert np.all(np.abs(upper) <= state["v_max"] + 1e-15)
    below, above = q < state["q_min"], q > state["q_max"]
    # Outside a limit: only back inside, never outward.
    assert np.all(lower[below] > 0.0)
    assert np.all(upper[above] < 0.0)
    inside = ~below & ~above
    # Inside: the next sample stays inside.
    assert np.all(q[inside] + upper[inside] * DT <= state["q_max"][inside] + 1e-12)
    assert np.all(q[inside] + lower[inside] * DT >= state["q_min"][inside] - 1e-12)


def test_from_rest_inside_the_box_respects_acceleration() -> None:
    lower, upper = velocity_box([0.0], [-1.0], [1.0], 2.0, DT, previous_velocity=[0.3], a_max=10.0)
    np.testing.assert_allclose([lower[0], upper[0]], [0.3 - 0.1, 0.3 + 0.1])


def test_braking_stops_before_the_limit_at_a_max() -> None:
    """Riding the upper bound at full speed towards q_max: it never passes the limit and the
    acceleration never has to yield, so the arm can always stop at a_max."""
    q, velocity, a_max = 0.0, 0.0, 5.0
    history = []
    for _ in range(1000):
        _, upper = velocity_box(
            [q], [-10.0], [1.0], 3.0, DT, previous_velocity=[velocity], a_max=a_max
        )
        velocity = float(upper[0])
        history.append(velocity)
        q += velocity * DT
        assert q <= 1.0 + 1e-12
    assert np.max(np.abs(np.diff(history))) <= a_max * DT + 1e-12
    assert q > 1.0 - 1e-6
    assert abs(velocity) < 1e-6


def test_conflict_acceleration_yields_to_position() -> None:
    """Racing towards a limit too fast to stop: the box stops at the limit anyway."""
    lower, upper = velocity_box(
        [0.999], [-1.0], [1.0], 10.0, DT, previous_velocity=[5.0], a_max=1.0
    )
    assert upper[0] <= (1.0 - 0.999) / DT + 1e-12
    assert lower[0] <= upper[0]


def test_start_outside_ramps_back_at_v_max() -> None:
    lower, upper = velocity_box([-2.0, 3.0], [0.0, 0.0], [1.0, 1.0], 1.0, DT)
    np.testing.assert_allclose(lower, [1.0, -1.0])
    np.testing.assert_allclose(upper, [1.0, -1.0])


def test_infinite_limits_are_no_limits() -> None:
    lower, upper = velocity_box([0.3], [-np.inf], [np.inf], np.inf, DT)
    assert lower[0] == -np.inf
    assert upper[0] == np.inf
    lower, upper = compiled_velocity_box(
        [0.3], [-np.inf], [np.inf], 2.0, DT, previous_velocity=[0.0], a_max=np.inf
    )
    np.testing.assert_allclose([lower[0], upper[0]], [-2.0, 2.0])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"q": [np.nan]}, "q \\[rad\\]: expected finite"),
        ({"q": [[0.0]]}, "q \\[rad\\]: expected shape"),
        ({"q_min": [2.0]}, "expected q_min \\[rad\\] <= q_max"),
        ({"q_min": [np.nan]}, "q_min \\[rad\\]: expected numbers or ±inf, got NaN"),
        ({"v_max": [0.0]}, "v_max \\[rad/s\\]: expected positive"),
        ({"v_max": [1.0, 2.0]}, "v_max \\[rad/s\\]: expected shape \\(1,\\)"),
        ({"dt": 0.0}, "dt \\[s\\]: expected a positive number"),
        ({"a_max": 1.0, "previous_velocity": None}, "previous_velocity"),
    ],
)
def test_invalid_input_names_the_argument(kwargs: dict[str, object], message: str) -> None:
    args: dict[str, object] = {
        "q": [0.0],
        "q_min": [-1.0],
        "q_max": [1.0],
        "v_max": [1.0],
        "dt": DT,
    }
    args.update(kwargs)
    with pytest.raises(InvalidInputError, match=message):
        velocity_box(**args)  # type: ignore[arg-type]
