"""The documentation site: the format pages list the keys the parsers accept, the API
reference covers every public name, broken internal links fail the build, and the guides'
files are what pyclik reads."""

import os
import pkgutil
import re
import subprocess
import sys
import zlib
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

import pyclik
from helpers import PANDA_URDF
from pyclik.config import (
    BUILTIN_MODEL,
    build_scene,
    build_simulation,
    build_tree_simulation,
    load_model,
)
from pyclik.errors import ConfigError
from pyclik.files import Section
from pyclik.limits import CollisionLimit
from pyclik.robot.kinematics import forward_kinematics
from pyclik.ros.arms import build_arms, load_arms
from pyclik.trajectory.motion import load_motion, parse_motion

ROOT = Path(__file__).parent.parent
DOCS = ROOT / "docs"
PROBE = "zz_not_a_key"
"""A key no parser reads: its "unknown key" error lists the keys the section accepts."""


def documented_keys(page: str) -> set[str]:
    """The keys in the first column of the tables of ``docs/formats/PAGE``."""
    text = (DOCS / "formats" / page).read_text()
    return set(re.findall(r"^\| `([A-Za-z0-9_.\[\]]+)` \|", text, re.MULTILINE))


def accepted_keys(parse: Callable[[object], object], data: object, where: str) -> set[str]:
    """The keys the parser accepts in section ``where`` of ``data``, which has the probe key.

    The parser's own error for the unknown probe key lists what the section reads.
    """
    with pytest.raises(ConfigError) as error:
        parse(data)
    message = str(error.value)
    section = re.escape(where) if where else r"\(top level\)"
    pattern = rf": {section}: unknown key\(s\) {PROBE}; expected some of (.*)$"
    match = re.search(pattern, message)
    assert match, message
    keys = match.group(1).split(", ")
    return {f"{where}.{key}" if where else key for key in keys}


def section_of(key: str) -> str:
    return key.rsplit(".", 1)[0] if "." in key else ""


def check_format(page: str, accepted: set[str], rename: dict[str, str]) -> None:
    """Every accepted key is documented, and every documented key is accepted."""
    for concrete, placeholder in rename.items():
        accepted = {re.sub(rf"\b{concrete}\b", placeholder, key) for key in accepted}
    # A list's items are read as KEY[i] (for their messages); the list is KEY.
    accepted = {re.sub(r"\[\d+\]", "[]", key) for key in accepted}
    accepted = {key for key in accepted if not key.endswith("[]")}
    documented = documented_keys(page)
    assert accepted - documented == set(), f"accepted but not in docs/formats/{page}"
    probed = {section_of(key) for key in accepted}
    assert {key for key in documented if section_of(key) in probed} - accepted == set(), (
        f"in docs/formats/{page} but not accepted"
    )
    assert {section_of(key) for key in documented} <= probed | {""}


def choices(parse: Callable[[object], object], data: object) -> list[str]:
    """The values the parser names in its 'expected one of' error for ``data``."""
    with pytest.raises(ConfigError) as error:
        parse(data)
    match = re.search(r"expected one of (.*?); got", str(error.value))
    assert match, str(error.value)
    return match.group(1).split(", ")


def simulation(data: object) -> object:
    return build_simulation(data, "run.yaml")


def test_simulation_format_lists_the_keys_the_parser_accepts(tmp_path: Path) -> None:
    mjcf = tmp_path / "arm.xml"
    mjcf.write_text("<mujoco/>")
    urdf_model = {"urdf": str(PANDA_URDF), "base": "panda_link0", "tip": "panda_hand"}
    probes = {
        "": {PROBE: 1},
        "model": {PROBE: 1},
        "model.dimensions": {"dimensions": {PROBE: 1}},
        "simulation": {PROBE: 1},
        "controller": {PROBE: 1},
        "controller.objectives[0]": {"objectives": [{"beta": 1.0, PROBE: 1}]},
    }
    accepted: set[str] = set()
    for where, section in probes.items():
        top = where.split(".")[0]
        data = section if not where else {top: section}
        accepted |= accepted_keys(simulation, data, where)
    for model in (
        {"file": str(BUILTIN_MODEL), "chain": "right_arm"},
        {**urdf_model, "tool": {"xyz": [0, 0, 0.1]}, "name": "panda"},
    ):
        accepted |= accepted_keys(simulation, {"model": {**model, PROBE: 1}}, "model")
    # A waypoint path needs its points before the parser looks at the other keys.
    waypoints = {"points": [[0.386, -0.3, -0.244]], "times": [1.0]}
    for path in choices(simulation, {"trajectory": {"path": PROBE}}):
        data = {
            "trajectory": {"path": path, PROBE: 1, **(waypoints if path == "waypoints" else {})}
        }
        accepted |= accepted_keys(simulation, data, "trajectory")
    mujoco = {"plant": "mujoco", "bandwidth": 30.0}
    accepted |= accepted_keys(
        simulation, {"simulation": {**mujoco, "physics": {}, PROBE: 1}}, "simulation"
    )
    for physics in (
        {"urdf": str(PANDA_URDF), "armature": 0.1, "damping": 0.2, "friction": 0.1},
        {"mjcf": str(mjcf)},
    ):
        data = {"model": urdf_model, "simulation": {**mujoco, "physics": {**physics, PROBE: 1}}}
        accepted |= accepted_keys(simulation, data, "simulation.physics")
    check_format("simulation.md", accepted, {})


def test_collision_format_lists_the_keys_the_parser_accepts() -> None:
    def tree_simulation(collision: object) -> object:
        data = {
            "robot": {"builtin": "humanoid_tree"},
            "tasks": [[{"type": "posture", "target": "current"}]],
            "simulation": {"time": 1.0},
            "collision": collision,
        }
        return build_tree_simulation(data, "run.yaml")

    accepted = accepted_keys(tree_simulation, {PROBE: 1}, "collision")
    required: dict[str, dict[str, object]] = {
        "capsule": {"start": [0, 0, 0], "end": [0, 0, 1], "radius": 0.1},
        "sphere": {"radius": 0.1},
        "box": {"half_extents": [0.1, 0.1, 0.1]},
    }
    for kind in choices(tree_simulation, {"links": {"joint3": [{"type": PROBE}]}}):
        shape = {"type": kind, **required[kind], PROBE: 1}
        where = "collision.links.joint3[0]"
        accepted |= accepted_keys(tree_simulation, {"links": {"joint3": [shape]}}, where)
    accepted |= accepted_keys(tree_simulation, {"limit": {PROBE: 1}}, "collision.limit")
    check_format("collision.md", accepted, {"joint3": "LINK"})
    example = re.search(
        r"```yaml\n(.*?)```", (DOCS / "formats" / "collision.md").read_text(), re.DOTALL
    )
    assert example
    setup = build_tree_simulation(yaml.safe_load(example.group(1)), "collision.md")
    assert setup.collision is not None
    assert ("torso", "joint12") not in setup.collision.pairs
    assert any(isinstance(limit, CollisionLimit) for limit in setup.stack.limits)


def test_scene_format_lists_the_keys_the_parser_accepts() -> None:
    def scene(data: object) -> object:
        return build_scene(Section(data, "scene.yaml", ""))

    sphere: dict[str, object] = {"name": "ball", "shape": {"type": "sphere", "radius": 0.1}}
    still = {**sphere, "pose": {"position": [0, 0, 0]}}
    accepted = accepted_keys(scene, {"obstacles": [still], PROBE: 1}, "")
    moving = {**sphere, "path": [{"time": 0, "position": [0, 0, 0]}]}
    for entry in (still, moving):
        accepted |= accepted_keys(scene, {"obstacles": [{**entry, PROBE: 1}]}, "obstacles[0]")
    for rotation in ({"rpy": [0, 0, 0]}, {"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}):
        pose: dict[str, object] = {"position": [0, 0, 0], **rotation, PROBE: 1}
        data: dict[str, object] = {"obstacles": [{**sphere, "pose": pose}]}
        accepted |= accepted_keys(scene, data, "obstacles[0].pose")
        data = {"obstacles": [{**sphere, "path": [{"time": 0, **pose}]}]}
        accepted |= accepted_keys(scene, data, "obstacles[0].path[0]")
    check_format("scene.md", accepted, {})
    example = re.search(
        r"```yaml\n(.*?)```", (DOCS / "formats" / "scene.md").read_text(), re.DOTALL
    )
    assert example
    built = build_scene(Section(yaml.safe_load(example.group(1)), "scene.md", ""))
    assert [o.name for o in built.obstacles] == ["table", "post", "ball"]


def test_model_format_lists_the_keys_the_parser_accepts(tmp_path: Path) -> None:
    def model(data: object) -> object:
        path = tmp_path / "model.yaml"
        path.write_text(yaml.safe_dump(data))
        return load_model(path)

    dh = {"joints": [{"d": 0.1}], "base": {"xyz": [0, 0, 0]}, "tool": {"xyz": [0, 0, 0]}}
    urdf_chain = {
        "urdf": str(PANDA_URDF),
        "base": "panda_link0",
        "tip": "panda_hand",
        "tool": {"xyz": [0, 0, 0.1]},
    }
    accepted = accepted_keys(model, {"urdf": str(PANDA_URDF), "chains": {}, PROBE: 1}, "")
    for chain in (dh, urdf_chain):
        data = {"chains": {"arm": {**chain, PROBE: 1}}}
        accepted |= accepted_keys(model, data, "chains.arm")
    data = {"chains": {"arm": {"joints": [{PROBE: 1}]}}}
    accepted |= accepted_keys(model, data, "chains.arm.joints[0]")
    check_format("model.md", accepted, {"arm": "NAME"})


def test_motion_format_lists_the_keys_the_parser_accepts() -> None:
    def motion(data: object) -> object:
        return parse_motion(data, "motion.yaml", arms=("right",))

    line = {"path": "line", "goal": {"position": [0.3, -0.3, -0.2]}, "duration": 1.0}

    def arm(segment: object, start: object = "current", **extra: object) -> dict[str, object]:
        return {"right": {"start": start, "segments": [segment], **extra}}

    accepted = accepted_keys(motion, {"description": "", **arm(line), PROBE: 1}, "")
    accepted |= accepted_keys(motion, arm(line, **{PROBE: 1}), "right")
    for rotation in ({"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, {"rpy": [0, 0, 0]}):
        start = {"position": [0.3, -0.3, -0.2], **rotation, PROBE: 1}
        accepted |= accepted_keys(motion, arm(line, start), "right.start")
        goal = {"position": [0.3, -0.3, -0.2], **rotation, PROBE: 1}
        accepted |= accepted_keys(motion, arm({**line, "goal": goal}), "right.segments[0].goal")
    closed = {"center": [0.3, -0.4, -0.2], "first_axis": [0, 1, 0], "second_axis": [0, 0, 1]}
    extras: dict[str, dict[str, object]] = {
        "line": {"goal": {"position": [0.3, -0.3, -0.2]}},
        "ellipse": {**closed, "semi_axes": [0.08, 0.05]},
        "circle": {**closed, "radius": 0.05},
        "waypoints": {"points": [[0.3, -0.3, -0.2]]},
    }
    paths = choices(motion, arm({"path": PROBE, "duration": 1.0}))
    assert set(paths) == set(extras)
    for path in paths:
        segment = {"path": path, "duration": 1.0, **extras[path], PROBE: 1}
        accepted |= accepted_keys(motion, arm(segment), "right.segments[0]")
    timed = {"path": "waypoints", **extras["waypoints"], "times": [1.0], PROBE: 1}
    accepted |= accepted_keys(motion, arm(timed), "right.segments[0]")
    check_format("motion.md", accepted, {"right": "ARM"})


def test_arms_format_lists_the_keys_the_parser_accepts() -> None:
    def arms(data: object) -> object:
        return build_arms(data, "arms.yaml")

    accepted = accepted_keys(arms, {"urdf": str(PANDA_URDF), "arms": {}, PROBE: 1}, "")
    accepted |= accepted_keys(arms, {"arms": {"right": {PROBE: 1}}}, "arms.right")
    check_format("arms.md", accepted, {"right": "ARM"})


def test_the_ros_guides_arms_and_motion_files_drive_a_panda(tmp_path: Path) -> None:
    guide = (DOCS / "guides" / "ros.md").read_text()
    blocks = re.findall(r"```yaml\n# (\S+)\n(.*?)```", guide, re.DOTALL)
    files = {name: text for name, text in blocks}
    assert {"panda_arms.yaml", "panda_circle.yaml"} <= set(files)
    for name, text in files.items():
        (tmp_path / name).write_text(text.replace("panda.urdf", str(PANDA_URDF)))
    controllers = load_arms(tmp_path / "panda_arms.yaml")
    panda = controllers["panda"]
    assert panda.chain.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert panda.hard
    motion = load_motion(tmp_path / "panda_circle.yaml", arms=tuple(controllers))
    assert set(motion.arms) == set(controllers)
    tool = forward_kinematics(panda.chain, (panda.chain.lower + panda.chain.upper) / 2)
    trajectory = motion.arms["panda"].build(tool)
    assert trajectory.duration == 8.0


def site_inventory(site: Path) -> set[str]:
    """The object names of the built site's inventory (mkdocstrings' objects.inv)."""
    raw = (site / "objects.inv").read_bytes()
    body = zlib.decompress(raw.split(b"\n", 4)[4]).decode()
    return {line.split()[0] for line in body.splitlines() if line.strip()}


def mkdocs_build(config: Path, site: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "mkdocs",
            "build",
            "--strict",
            "--config-file",
            str(config),
            "--site-dir",
            str(site),
        ],
        capture_output=True,
        text=True,
        check=False,
        cwd=config.parent,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )


def public_modules() -> list[str]:
    names = ["pyclik"]
    for module in pkgutil.walk_packages(pyclik.__path__, "pyclik."):
        if not any(part.startswith("_") for part in module.name.split(".")):
            names.append(module.name)
    return names


def test_api_reference_documents_every_public_name(tmp_path: Path) -> None:
    build = mkdocs_build(ROOT / "mkdocs.yml", tmp_path / "site")
    assert build.returncode == 0, build.stderr
    inventory = site_inventory(tmp_path / "site")
    missing = [f"pyclik.{name}" for name in pyclik.__all__ if f"pyclik.{name}" not in inventory]
    assert missing == []
    assert [name for name in public_modules() if name not in inventory] == []
    # The docstrings' Sphinx roles are links or code in the site, never printed verbatim.
    for page in (tmp_path / "site" / "api").rglob("*.html"):
        roles = re.findall(r":(?:mod|func|class|meth|attr|data|exc):`[^`]*`", page.read_text())
        assert roles == [], page


def test_a_broken_internal_link_fails_the_build(tmp_path: Path) -> None:
    settings = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "index.md").write_text("# Home\n\n[the other page](other.md#usage)\n")
    (tmp_path / "docs" / "other.md").write_text("# Other\n\n## Usage\n")
    config = {"site_name": "t", "docs_dir": "docs", "validation": settings["validation"]}
    (tmp_path / "mkdocs.yml").write_text(yaml.safe_dump(config))
    assert mkdocs_build(tmp_path / "mkdocs.yml", tmp_path / "site").returncode == 0
    for broken in ("missing.md", "other.md#no-such-heading"):
        (tmp_path / "docs" / "index.md").write_text(f"# Home\n\n[a link]({broken})\n")
        build = mkdocs_build(tmp_path / "mkdocs.yml", tmp_path / "site")
        assert build.returncode != 0
        assert broken.split("#")[-1] in build.stderr
