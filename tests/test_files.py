"""Tests of pyclik.files: hostile and broken files end as one ConfigError naming the file."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from pyclik.config import load_model, load_simulation
from pyclik.errors import ConfigError
from pyclik.files import MAX_FILE_BYTES, Section, brief, read_yaml
from pyclik.trajectory.motion import load_motion


def billion_laughs(key: str) -> str:
    """Nine levels of nine aliases each: 9⁹ strings if a loader expands them."""
    lines = [f'l0: &l0 ["{"lol" * 3}"]']
    lines += [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, 10)]
    return "\n".join(lines) + f"\n{key}: *l9\n"


HOSTILE: list[tuple[str, bytes, str]] = [
    (
        "alias bomb",
        billion_laughs("description").encode(),
        r"line \d+, column \d+: .*may not use aliases",
    ),
    ("latin-1", "description: café\n".encode("latin-1"), r"expected UTF-8 text, got byte 0xe9"),
    ("binary", b"\x7fELF\x00\x01\x02\x00", r"expected a YAML text file, got binary data"),
    ("5,000 digits", b"gains: " + b"9" * 5000 + b"\n", r"a value could not be read .*digits"),
    ("10,000 deep", b"gains: " + b"[" * 10_000 + b"]" * 10_000 + b"\n", r"nesting depth"),
    ("too large", b"description: " + b"x" * MAX_FILE_BYTES + b"\n", r"more than the 1,048,576"),
    (
        "duplicate key",
        b"solver: dls\nsolver: pinv\n",
        r"line 2, column 1: .*duplicate key 'solver'",
    ),
]


@pytest.mark.parametrize(("case", "content", "message"), HOSTILE, ids=[c[0] for c in HOSTILE])
def test_hostile_files_are_refused_with_the_file_name(
    tmp_path: Path, case: str, content: bytes, message: str
) -> None:
    path = tmp_path / "hostile.yaml"
    path.write_bytes(content)
    with pytest.raises(ConfigError, match=rf"^{path}: .*{message}"):
        read_yaml(path)


@pytest.mark.parametrize("load", [load_model, load_simulation, load_motion])
@pytest.mark.parametrize(
    ("case", "content", "message"), HOSTILE[:3], ids=[c[0] for c in HOSTILE[:3]]
)
def test_every_kind_of_file_reads_through_the_same_guard(
    tmp_path: Path, load: object, case: str, content: bytes, message: str
) -> None:
    path = tmp_path / "hostile.yaml"
    path.write_bytes(content)
    with pytest.raises(ConfigError, match=message):
        load(path)  # type: ignore[operator]


def test_duplicate_keys_in_config_and_model_files(tmp_path: Path) -> None:
    config = tmp_path / "config.yaml"
    config.write_text("controller:\n  solver: dls\n  gains: kp2\n  solver: pinv\n")
    with pytest.raises(ConfigError, match=r"line 4, column 3: .*duplicate key 'solver'"):
        load_simulation(config)
    model = tmp_path / "model.yaml"
    model.write_text("chains:\n  arm:\n    joints: []\n  arm:\n    joints: []\n")
    with pytest.raises(ConfigError, match=r"line 4, column 3: .*duplicate key 'arm'"):
        load_model(model)


def test_a_huge_number_is_refused_where_it_stands() -> None:
    section = Section({"gains": 10**400}, "settings.yaml", "controller")
    with pytest.raises(ConfigError, match=r"controller.gains: expected a number within"):
        section.number("gains")


def test_values_in_messages_are_cut_short() -> None:
    nested: list[object] = []
    for _ in range(500):
        nested = [nested]
    assert len(brief(nested)) < 40
    assert len(brief("x" * 10_000)) < 80
    section = Section({"gains": nested}, "settings.yaml", "")
    with pytest.raises(ConfigError) as raised:
        section.vector("gains", 6)
    assert len(str(raised.value)) < 120


def test_anchors_without_aliases_and_plain_files_still_read(tmp_path: Path) -> None:
    path = tmp_path / "ok.yaml"
    path.write_text("a: &anchor 1\nb: [2, 3]\nc: café\n")
    assert read_yaml(path) == {"a": 1, "b": [2, 3], "c": "café"}


@pytest.mark.parametrize("device", ["/dev/null", "/dev/zero"])
def test_a_device_is_refused_unread(device: str) -> None:
    # /dev/zero never ends: a reader that trusts its size (0) reads until memory runs out.
    with pytest.raises(ConfigError, match=rf"^{device}: expected a regular file, got a character"):
        read_yaml(Path(device))


def test_a_pipe_is_refused_unread() -> None:
    read_end, write_end = os.pipe()
    os.write(write_end, b"a: 1\n")
    os.close(write_end)
    try:
        with pytest.raises(ConfigError, match=r"expected a regular file, got a pipe"):
            read_yaml(Path(f"/dev/fd/{read_end}"))
        assert os.read(read_end, 100) == b"a: 1\n"
    finally:
        os.close(read_end)


def test_a_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=rf"^{tmp_path}: expected a regular file, got a folder"):
        read_yaml(tmp_path)


MINUSES = "-" * 1000 + "1"
TERMS = "+".join(["1"] * 100_000)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (MINUSES, r"at most 100 characters, got 1,001"),
        (TERMS, r"at most 100 characters, got 199,999"),
        ("-" * 40 + "1", r"nested at most 20 deep"),
        ("1+" * 30 + "1", r"nested at most 20 deep"),
    ],
    ids=["1,000 minus signs", "100k terms", "40 minus signs", "31 terms"],
)
def test_long_or_deep_expressions_are_refused_naming_the_key(text: str, message: str) -> None:
    section = Section({"gains": text}, "settings.yaml", "controller")
    with pytest.raises(ConfigError, match=rf"^settings.yaml: controller.gains: .*{message}"):
        section.number("gains")


def test_expressions_within_the_bounds_still_evaluate() -> None:
    # Twenty operators deep: nineteen signs and a division, or nineteen additions.
    section = Section({"a": "-" * 18 + "+pi/2", "b": "+".join(["0.1"] * 20)}, "s.yaml", "")
    assert section.number("a") == pytest.approx(math.pi / 2)
    assert section.number("b") == pytest.approx(2.0)


def test_long_expressions_in_files_name_the_file_and_key(tmp_path: Path) -> None:
    config = tmp_path / "config.yaml"
    config.write_text(f"trajectory:\n  duration: '{TERMS}'\n")
    with pytest.raises(ConfigError, match=rf"^{config}: trajectory.duration: .*199,999"):
        load_simulation(config)
    motion = tmp_path / "motion.yaml"
    segment = f"{{path: line, goal: {{position: [0.3, '{MINUSES}', 0]}}, duration: 1}}"
    motion.write_text(f"right:\n  start: current\n  segments:\n    - {segment}\n")
    with pytest.raises(
        ConfigError, match=rf"^{motion}: line 4: right.segments\[0\].goal.position\[1\]: .*1,001"
    ):
        load_motion(motion)
