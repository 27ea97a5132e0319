"""YAML files: safe reading, and sections that check their keys and name what is wrong.

The one place where pyclik reads YAML: robot models, simulation settings, motion files and
ROS arms files all go through :func:`read_yaml` and a :class:`Section` (or a
:class:`LineSection`, whose messages also give the line). Every problem raises
:class:`~pyclik.errors.ConfigError` naming the file, the key (as a dotted path) and what was
expected; unknown keys are errors, so a typo never silently falls back to a default. Numbers
may be written as expressions of ``pi`` (``pi/2``, ``-pi/2``, ``0.5*pi``) of at most
:data:`MAX_EXPRESSION_CHARACTERS` characters and :data:`MAX_EXPRESSION_DEPTH` nested
operators. Every file, YAML or not (URDF, MJCF), is read by :func:`read_text`.
"""

from __future__ import annotations

import ast
import importlib.metadata
import math
import operator
import os
import reprlib
import stat
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import yaml

from pyclik.errors import ConfigError, InvalidInputError
from pyclik.typing import FloatArray

T = TypeVar("T")

_OPERATORS: dict[type, Callable[..., float]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.USub: operator.neg,
    ast.UAdd: operator.pos,
}
_NAMES = {"pi": math.pi, "inf": math.inf}


_BRIEF = reprlib.Repr()
_BRIEF.maxlevel, _BRIEF.maxlist, _BRIEF.maxdict = 3, 8, 8
_BRIEF.maxstring = _BRIEF.maxother = 60


def brief(value: object) -> str:
    """``repr(value)``, cut to a line: a hostile file's value must not flood the message."""
    return _BRIEF.repr(value)


MAX_EXPRESSION_CHARACTERS = 100
"""Longest expression a number may be written as [characters]: ``-pi/2 + 0.25*pi`` needs a
handful, and a bound keeps Python's parser from a stack or memory overflow on the rest."""

MAX_EXPRESSION_DEPTH = 20
"""Deepest nesting of operators an expression may have, so that evaluating it never nears
Python's recursion limit, however the length bound is set."""


class _TooDeepError(ValueError):
    """An expression nested deeper than :data:`MAX_EXPRESSION_DEPTH`."""


def _evaluate(node: ast.AST, depth: int = 0) -> float:
    if depth > MAX_EXPRESSION_DEPTH:
        raise _TooDeepError
    if isinstance(node, ast.Constant) and isinstance(node.value, int | float):
        return float(node.value)
    if isinstance(node, ast.Name) and node.id in _NAMES:
        return _NAMES[node.id]
    if isinstance(node, ast.BinOp) and type(node.op) in _OPERATORS:
        left, right = _evaluate(node.left, depth + 1), _evaluate(node.right, depth + 1)
        return _OPERATORS[type(node.op)](left, right)
    if isinstance(node, ast.UnaryOp) and type(node.op) in _OPERATORS:
        return _OPERATORS[type(node.op)](_evaluate(node.operand, depth + 1))
    raise ValueError(ast.dump(node))


class Section:
    """A mapping read from a file, which remembers where it is for error messages.

    Each getter marks its key as read; :meth:`finish` then refuses the keys nothing read.

    Attributes:
        source: The file's name, first in every message.
        path: The dotted key of this mapping in the file ("" at the top level).
        data: The mapping as parsed.
    """

    def __init__(self, data: object, source: str, path: str) -> None:
        self.source = source
        self.path = path
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise self.error(f"expected a mapping, got {type(data).__name__} {brief(data)}")
        self.data = dict(data)
        self._used: set[str] = set()

    def where(self, key: str | None = None) -> str:
        """``file: dotted.key`` for messages; the section itself when ``key`` is ``None``."""
        dotted = ".".join(part for part in (self.path, key) if part)
        return f"{self.source}: {dotted or '(top level)'}"

    def error(self, message: str, key: str | None = None) -> ConfigError:
        """A :class:`ConfigError` whose message starts with :meth:`where` ``(key)``."""
        return ConfigError(f"{self.where(key)}: {message}")

    def has(self, key: str) -> bool:
        """Whether the file gives ``key`` (without marking it as read)."""
        return key in self.data

    def raw(self, key: str, default: object = None) -> Any:
        """The value of ``key`` as parsed (``default`` if absent), marking it as read."""
        self._used.add(key)
        return self.data.get(key, default)

    def section(self, key: str) -> Section:
        """The mapping under ``key`` (empty if absent) as a section of its own."""
        return Section(self.raw(key), self.source, ".".join(p for p in (self.path, key) if p))

    def number(self, key: str, default: float | None = None) -> float:
        """The number under ``key``; ``default`` if absent, an error if there is none."""
        value = self.raw(key, default)
        if value is None:
            raise self.error("expected a number, but the key is missing", key)
        return self.to_number(value, key)

    def to_number(self, value: object, key: str) -> float:
        """``value`` as a float: a number or an expression of ``pi``; never NaN or a bool."""
        if isinstance(value, bool):
            raise self.error(f"expected a number, got {brief(value)}", key)
        if isinstance(value, int | float):
            try:
                number = float(value)
            except OverflowError as exc:
                raise self.error(
                    f"expected a number within ±1.8e308, got {len(str(value))} digits", key
                ) from exc
        elif isinstance(value, str):
            number = self._expression(value.strip(), key)
        else:
            raise self.error(f"expected a number, got {type(value).__name__} {brief(value)}", key)
        if math.isnan(number):
            raise self.error(f"expected a number, got {brief(value)}", key)
        return number

    def _expression(self, text: str, key: str) -> float:
        """The value of ``text``, an expression of ``pi`` within the bounds of length and depth."""
        expected = "expected a number or an expression of pi (e.g. pi/2)"
        if len(text) > MAX_EXPRESSION_CHARACTERS:
            raise self.error(
                f"{expected} of at most {MAX_EXPRESSION_CHARACTERS} characters, got {len(text):,}",
                key,
            )
        try:
            return _evaluate(ast.parse(text, mode="eval").body)
        except _TooDeepError as exc:
            raise self.error(
                f"{expected} nested at most {MAX_EXPRESSION_DEPTH} deep, got {brief(text)}", key
            ) from exc
        except (SyntaxError, ValueError, ZeroDivisionError) as exc:
            raise self.error(f"{expected}, got {brief(text)}", key) from exc

    def vector(self, key: str, size: int | None, default: object = None) -> FloatArray:
        """The list of numbers under ``key``, of length ``size`` unless ``None``."""
        value = self.raw(key, default)
        if not isinstance(value, list | tuple | np.ndarray) or (
            size is not None and len(value) != size
        ):
            expected = f"a list of {size} numbers" if size else "a list of numbers"
            raise self.error(f"expected {expected}, got {brief(value)}", key)
        return np.array([self.to_number(item, f"{key}[{i}]") for i, item in enumerate(value)])

    def matrix(self, key: str, default: object) -> FloatArray:
        """The 3×3 matrix (a list of 3 rows of numbers) under ``key``."""
        value = self.raw(key, default)
        rows = np.asarray(value, dtype=object)
        if rows.shape != (3, 3):
            raise self.error(f"expected a 3×3 matrix (list of 3 rows), got {brief(value)}", key)
        return np.array([[self.to_number(x, key) for x in row] for row in rows])

    def choice(self, key: str, choices: tuple[str, ...], default: str) -> str:
        """The string under ``key``, one of ``choices``."""
        value = self.raw(key, default)
        if value not in choices:
            raise self.error(f"expected one of {', '.join(choices)}; got {brief(value)}", key)
        return str(value)

    def text(self, key: str, default: str | None = None) -> str:
        """The string under ``key``; ``default`` if absent, an error if there is none."""
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise self.error(f"expected a string, got {brief(value)}", key)
        return value

    def finish(self) -> None:
        """Refuse the keys that nothing read: a typo is an error, never a silent default."""
        unknown = sorted(set(self.data) - self._used)
        if unknown:
            raise self.error(
                f"unknown key(s) {', '.join(map(str, unknown))}; expected some of "
                f"{', '.join(sorted(self._used))}"
            )

    def build(self, key: str | None, make: Callable[[], T]) -> T:
        """Call a constructor and turn its InvalidInputError into a ConfigError here."""
        try:
            return make()
        except InvalidInputError as exc:
            raise self.error(str(exc), key) from exc


MAX_FILE_BYTES = 1 << 20
"""Largest file pyclik reads [bytes] (1 MiB): its models, settings and motions are a few kB,
and parsing a megabyte takes about a second, so a larger file is refused, not parsed."""

_PARSER: type[yaml.SafeLoader] = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class FileLoader(_PARSER):  # type: ignore[valid-type,misc]
    """The safe loader of every pyclik file: libyaml's parser where PyYAML has it.

    It refuses what a hostile or broken file could use against the reader: aliases
    (``*name``, which a "billion laughs" file multiplies into gigabytes) and duplicate keys
    (where the last one would silently win).
    """

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        """Construct ``node``; a node met a second time is an alias, refused."""
        if node in self.constructed_objects:
            raise yaml.constructor.ConstructorError(
                None,
                None,
                "found an alias (*name); pyclik's files may not use aliases",
                node.start_mark,
            )
        return super().construct_object(node, deep)

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        """Construct a mapping, refusing a key that stands twice."""
        _refuse_duplicate_keys(node)
        result: dict[Any, Any] = super().construct_mapping(node, deep)
        return result


def _refuse_duplicate_keys(node: yaml.MappingNode) -> None:
    # Keys are compared as written (tag and text): constructing them here would construct
    # them twice, which construct_object takes for an alias.
    seen: set[Any] = set()
    for key_node, _ in node.value:
        key = (
            (key_node.tag, key_node.value)
            if isinstance(key_node, yaml.ScalarNode)
            else id(key_node)
        )
        if key in seen:
            raise yaml.constructor.ConstructorError(
                "while reading a mapping",
                node.start_mark,
                f"duplicate key {key_node.value!r}",
                key_node.start_mark,
            )
        seen.add(key)


_OPEN_FLAGS = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
"""How :func:`read_text` opens: without blocking, as a FIFO's open waits for a writer that may
never come (on a regular file the flag has no effect), and never taking a terminal as the
process's own."""

_NOT_REGULAR = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a pipe"),
    (stat.S_ISSOCK, "a socket"),
)


def read_text(path: Path, kind: str = "YAML") -> str:
    """The file as UTF-8 text, refusing a missing, oversized, binary or non-UTF-8 file.

    Only a regular file is read: a device (``/dev/zero`` never ends), a pipe or a folder is
    refused before any byte is read, and at most :data:`MAX_FILE_BYTES` and one more are
    ever read, whatever size the file claims. The type is that of the opened file, so no
    other file can be put in its place between the check and the read.

    Args:
        path: The file.
        kind: What the file should be ("YAML", "URDF"), for the messages.

    Raises:
        ConfigError: Naming the file and what is wrong with it.
    """
    try:
        data = _read_regular_file(path, MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the file ({exc.strerror})") from exc
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(
            f"{path}: the file has more than the {MAX_FILE_BYTES:,} bytes a pyclik file may have"
        )
    if b"\0" in data:
        raise ConfigError(f"{path}: expected a {kind} text file, got binary data (a NUL byte)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{path}: expected UTF-8 text, got byte 0x{data[exc.start]:02x} at offset "
            f"{exc.start} (save the file as UTF-8)"
        ) from exc


def read_bytes(path: Path, most: int, kind: str) -> bytes:
    """The whole of a regular file of at most ``most`` bytes, as :func:`read_text` reads.

    For binary files larger than a settings file (a link's collision mesh).

    Args:
        path: The file.
        most: Largest accepted size [bytes].
        kind: What the file should be ("mesh"), for the messages.

    Raises:
        ConfigError: Naming the file: missing, unreadable, not a regular file, or larger
            than ``most``.
    """
    try:
        data = _read_regular_file(path, most + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the {kind} file ({exc.strerror})") from exc
    if len(data) > most:
        raise ConfigError(f"{path}: the {kind} file has more than the {most:,} bytes accepted")
    return data


def _read_regular_file(path: Path, most: int) -> bytes:
    """At most ``most`` bytes of ``path``, which must be a regular file (else ConfigError)."""
    descriptor = os.open(path, _OPEN_FLAGS)
    try:
        mode = os.fstat(descriptor).st_mode
        if not stat.S_ISREG(mode):
            got = next((name for test, name in _NOT_REGULAR if test(mode)), "another kind")
            raise ConfigError(f"{path}: expected a regular file, got {got}")
        chunks: list[bytes] = []
        while most > 0 and (chunk := os.read(descriptor, most)):
            chunks.append(chunk)
            most -= len(chunk)
        return b"".join(chunks)
    finally:
        os.close(descriptor)


ROBOT_DATA_PACKAGES = {
    "example-robot-data": ("cmeel.prefix/share/example-robot-data/robots", "wholebody")
}
"""The wheels of robot models a file may name as ``{package, path}``: each one's folder of
robots inside the installed wheel, and the pyclik extra that installs it."""


def package_file(package: str, relative: str) -> Path:
    """The file ``relative`` in the robots folder of the installed wheel ``package``.

    A model file names a robot of example-robot-data as ``{package: example-robot-data,
    path: talos_data/robots/talos_reduced.urdf}``, without a path of one machine.

    Raises:
        InvalidInputError: An unknown package, the wheel not installed (the message names
            the extra that installs it), or no such file in it.
    """
    if package not in ROBOT_DATA_PACKAGES:
        raise InvalidInputError(
            f"expected a package among {', '.join(ROBOT_DATA_PACKAGES)}, got {package!r}"
        )
    folder, extra = ROBOT_DATA_PACKAGES[package]
    try:
        wheel = importlib.metadata.distribution(package)
    except importlib.metadata.PackageNotFoundError:
        raise InvalidInputError(
            f"package {package!r} is not installed: pip install 'pyclik[{extra}]'"
        ) from None
    path = Path(str(wheel.locate_file(folder))) / relative
    if not path.is_file():
        raise InvalidInputError(f"package {package!r} has no file {relative!r}")
    return path


def read_yaml(path: Path, loader: type[FileLoader] = FileLoader) -> object:
    """Parse a YAML file safely; every problem is a :class:`ConfigError` naming the file.

    Refused: a missing or unreadable file, one over :data:`MAX_FILE_BYTES`, binary data,
    text that is not UTF-8, malformed YAML (with its line and column), aliases, duplicate
    keys, numbers of more digits than Python converts, nesting too deep to construct.

    Args:
        path: The file.
        loader: :class:`FileLoader` or a subclass (:class:`LineLoader` records lines).
    """
    path = Path(path)
    text = read_text(path)
    try:
        return yaml.load(text, Loader=loader)  # safe: FileLoader derives from a safe loader
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        place = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(f"{path}: {place}malformed YAML ({problem})") from exc
    except ValueError as exc:  # an integer of more than 4,300 digits
        raise ConfigError(f"{path}: a value could not be read ({exc})") from exc
    except RecursionError as exc:
        raise ConfigError(f"{path}: the file is nested too deeply to read") from exc


class LineDict(dict[Any, Any]):
    """A YAML mapping that remembers the line of itself and of each key (1-based)."""

    line = 0
    key_lines: dict[Any, int]


class LineLoader(FileLoader):
    """A :class:`FileLoader` whose mappings are :class:`LineDict` (each key's line)."""


def _construct_mapping(loader: LineLoader, node: yaml.MappingNode) -> LineDict:
    loader.flatten_mapping(node)
    _refuse_duplicate_keys(node)
    mapping = LineDict()
    mapping.line = node.start_mark.line + 1
    mapping.key_lines = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        mapping[key] = loader.construct_object(value_node, deep=True)
        mapping.key_lines[key] = key_node.start_mark.line + 1
    return mapping


LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


class LineSection(Section):
    """A :class:`Section` of a file read with :class:`LineLoader`: messages also name the line."""

    def __init__(self, data: object, source: str, path: str) -> None:
        # Set first: the base class reports a non-mapping through where().
        self.data_lines = data if isinstance(data, LineDict) else LineDict()
        super().__init__(data, source, path)

    def line_of(self, key: str | None) -> int:
        """Line of ``key`` (of the mapping itself if ``key`` is absent); 0 if unknown.

        An item of a list, ``key[i]``, is placed at its list's key (flow lists are one line).
        """
        lines: dict[Any, int] = getattr(self.data_lines, "key_lines", {})
        listed = key.partition("[")[0] if isinstance(key, str) else key
        return lines.get(key, lines.get(listed, self.data_lines.line))

    def where(self, key: str | None = None) -> str:
        """``file: line N: dotted.key`` for messages (no line where it is unknown)."""
        dotted = ".".join(part for part in (self.path, key) if part) or "(top level)"
        line = self.line_of(key)
        return f"{self.source}: line {line}: {dotted}" if line else f"{self.source}: {dotted}"

    def section(self, key: str) -> LineSection:
        """The mapping under ``key`` as a line-aware section, placed at ``key``'s line if empty."""
        child = ".".join(p for p in (self.path, key) if p)
        value = self.raw(key)
        if value is not None and not isinstance(value, dict):
            raise self.error(f"expected a mapping, got {type(value).__name__} {brief(value)}", key)
        return LineSection(value if value is not None else self._at(key), self.source, child)

    def _at(self, key: str) -> LineDict:
        """An empty mapping placed at ``key``'s line, for a missing or empty section."""
        empty = LineDict()
        empty.line = self.line_of(key)
        empty.key_lines = {}
        return empty

    def items(self, key: str) -> list[LineSection]:
        """The mappings of a non-empty list under ``key``."""
        entries = self.raw(key)
        if not isinstance(entries, list) or not entries:
            raise self.error(f"expected a non-empty list, got {brief(entries)}", key)
        path = ".".join(p for p in (self.path, key) if p)
        result = []
        for index, entry in enumerate(entries):
            if not isinstance(entry, dict):
                raise self.error(
                    f"expected a mapping, got {type(entry).__name__} {brief(entry)}",
                    f"{key}[{index}]",
                )
            result.append(LineSection(entry, self.source, f"{path}[{index}]"))
        return result
