"""The browser view in a real browser: headless Chromium draws the arm and follows the slider.

Needs Debian's chromium and the playwright package (the screenshot extra); without them the
tests fail with the install command (pyclik.view.screenshot), they are not skipped.
"""

from __future__ import annotations

import io
import os
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from helpers import PANDA_URDF, load_script
from pyclik.cli import main
from pyclik.control.controller import ClikController
from pyclik.paper.humanoid import humanoid_arm
from pyclik.paper.parameters import GAINS_KP2, ellipse_trajectory
from pyclik.robot.chain import SerialChain
from pyclik.sim.simulation import simulate
from pyclik.sim.stream import simulate_to_csv
from pyclik.typing import FloatArray
from pyclik.view.browser import BrowserView, LiveRun, LiveView
from pyclik.view.scene import ArmTrack, TreeTrack, load_meshes, load_tracks, visual_poses
from pyclik.view.screenshot import Page, open_page

WIDTH, HEIGHT = 800, 600


def image(png: bytes) -> FloatArray:
    result: FloatArray = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)
    return result


def project(client: Any, points: FloatArray) -> FloatArray:
    """Pixel coordinates (u right, v down) of world points in the client's camera, (N, 2).

    viser's camera: ``wxyz`` turns camera axes (OpenCV: x right, y down, z forward) into
    world axes; ``fov`` is the vertical field of view [rad].
    """
    from viser import transforms

    camera = client.camera
    rotation = transforms.SO3(camera.wxyz).as_matrix()
    local = (points - camera.position) @ rotation
    focal = (HEIGHT / 2.0) / np.tan(camera.fov / 2.0)
    u = WIDTH / 2.0 + focal * local[:, 0] / local[:, 2]
    v = HEIGHT / 2.0 + focal * local[:, 1] / local[:, 2]
    result: FloatArray = np.column_stack([u, v])
    return result


def changed_near(before: FloatArray, after: FloatArray, pixels: FloatArray, radius: int = 6) -> int:
    """How many of ``pixels`` have a changed pixel within ``radius`` of them."""
    changed = np.any(np.abs(before - after) > 30.0, axis=2)
    hits = 0
    for u, v in np.round(pixels).astype(int):
        window = changed[max(v - radius, 0) : v + radius + 1, max(u - radius, 0) : u + radius + 1]
        hits += bool(window.any())
    return hits


@pytest.fixture(scope="module")
def track() -> ArmTrack:
    arm = humanoid_arm("right")
    run = simulate(ClikController(arm, gains=GAINS_KP2), ellipse_trajectory(4.0), label="right")
    return ArmTrack.from_run(arm, run)


@pytest.fixture(scope="module")
def view(track: ArmTrack) -> Iterator[BrowserView]:
    shown = BrowserView({track.name: track.chain}, port=0)
    shown.show([track])
    yield shown
    shown.close()


@pytest.fixture
def page(view: BrowserView) -> Iterator[Page]:
    # One page per test: playwright's sync API cannot run while another test's is open.
    with open_page(view.url, WIDTH, HEIGHT) as opened:
        yield opened


def arm_visible(view: BrowserView, visible: bool) -> None:
    for nodes in view._nodes.values():
        for handle in (nodes.links, nodes.joints, *nodes.actual, *nodes.desired):
            handle.visible = visible


def test_the_arm_is_drawn_where_its_joints_project(
    view: BrowserView, page: Page, track: ArmTrack
) -> None:
    drawn = image(page.steady_screenshot())
    arm_visible(view, False)
    try:
        empty = image(page.steady_screenshot())
    finally:
        arm_visible(view, True)
    (client,) = view.server.get_clients().values()
    joints = project(client, track.points[0][1:])
    inside = (
        (joints[:, 0] > 0) & (joints[:, 0] < WIDTH) & (joints[:, 1] > 0) & (joints[:, 1] < HEIGHT)
    )
    assert inside.all(), f"the joints project outside the page: {joints.tolist()}"
    # Every joint and the tool: something was drawn there that the empty scene lacks.
    assert changed_near(empty, drawn, joints) == len(joints)
    # And the difference is the arm, not the whole page.
    assert np.mean(np.any(np.abs(empty - drawn) > 30.0, axis=2)) < 0.2


def test_moving_the_slider_in_the_page_moves_the_arm(
    view: BrowserView, page: Page, track: ArmTrack
) -> None:
    start = image(page.steady_screenshot())
    (client,) = view.server.get_clients().values()
    assert view.time_slider.value == 0.0
    # A click half-way along the slider's track, as a user would move it.
    box = page.page.locator(".mantine-Slider-root").first.bounding_box()
    page.page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    deadline = time.monotonic() + 30.0
    while view.time_slider.value == 0.0 and time.monotonic() < deadline:
        time.sleep(0.1)
    middle = view.time_slider.value
    assert middle == pytest.approx(float(track.time[-1]) / 2, abs=0.5)
    end = image(page.steady_screenshot())
    # The tool was at p(0) and is now at p(t), a path's width away: both places changed.
    k = track.index(middle)
    assert np.linalg.norm(track.points[0][-1] - track.points[k][-1]) > 0.1
    tool = project(client, np.array([track.points[0][-1], track.points[k][-1]]))
    assert changed_near(start, end, tool) == 2


def test_every_request_stays_on_the_view(view: BrowserView, page: Page) -> None:
    assert page.requests
    foreign = [url for url in page.requests if not url.startswith((view.url, "blob:", "data:"))]
    assert not foreign


def test_a_urdf_arm_is_drawn_with_its_meshes() -> None:
    panda = SerialChain.from_urdf(PANDA_URDF, base="panda_link0", tip="panda_hand")
    meshes = load_meshes(panda)
    assert meshes is not None
    q = np.array([0.3, -0.4, 0.2, -2.0, 0.1, 1.8, 0.6])
    shown = BrowserView({"panda": panda}, port=0)
    try:
        shown.publish(0.0, {"panda": (q, None, None)})
        deadline = time.monotonic() + 30.0
        while shown.frames == 0 and time.monotonic() < deadline:
            time.sleep(0.1)
        (nodes,) = shown._nodes.values()
        assert nodes.meshes is not None
        assert not nodes.links.visible  # the meshes replace the cylinders
        with open_page(shown.url, WIDTH, HEIGHT) as opened:
            drawn = image(opened.steady_screenshot())
            for handle in nodes.meshes.frames.values():
                handle.visible = False
            bare = image(opened.steady_screenshot())
            (client,) = shown.server.get_clients().values()
    finally:
        shown.close()
    # The middle of each link's mesh, where pyclik's kinematics puts it, is drawn.
    middles = np.array(
        [
            (pose @ np.append(mesh.bounding_box.centroid, 1.0))[:3]
            for (_, mesh), pose in zip(meshes, visual_poses(panda, q), strict=True)
        ]
    )
    assert changed_near(bare, drawn, project(client, middles), radius=2) == len(middles)
    # Meshes, not lines: the arm covers a good part of the page.
    assert np.mean(np.any(np.abs(bare - drawn) > 30.0, axis=2)) > 0.02


def test_a_tree_is_drawn_where_its_joints_project(tmp_path: Path) -> None:
    box = Path(__file__).parents[2] / "src/pyclik/data/dual_arm_box.yaml"
    out = tmp_path / "box"
    assert main(["simulate", "--config", str(box), "--out", str(out), "--time", "2"]) == 0
    (tree,) = load_tracks([out])
    assert isinstance(tree, TreeTrack)
    shown = BrowserView({tree.name: tree.model}, port=0)
    try:
        shown.show([tree])
        (nodes,) = shown._nodes.values()
        # Both frame tasks' desired and actual frames.
        assert len(nodes.desired) == len(nodes.actual) == 2
        with open_page(shown.url, WIDTH, HEIGHT) as opened:
            drawn = image(opened.steady_screenshot())
            arm_visible(shown, False)
            empty = image(opened.steady_screenshot())
            (client,) = shown.server.get_clients().values()
    finally:
        shown.close()
    # Every joint of both arms: something was drawn there that the empty scene lacks.
    joints = project(client, tree.points[0][tree.drawing.joint_points])
    assert changed_near(empty, drawn, joints) == len(joints)
    assert np.mean(np.any(np.abs(empty - drawn) > 30.0, axis=2)) < 0.2


def test_live_view_draws_in_its_own_process() -> None:
    chains = {side: humanoid_arm(side) for side in ("right", "left")}
    live = LiveView(chains, port=0)
    try:
        with urllib.request.urlopen(live.url, timeout=30.0) as response:
            assert b"<html" in response.read(4096).lower()
        trajectory = ellipse_trajectory(2.0)
        started = time.monotonic()
        t = 0.0
        while t < 2.0:
            desired = trajectory.sample(t)
            q = np.full(7, 0.3 * t)
            live.publish(
                t, {"right": (q, desired.position, desired.rotation), "left": (q, None, None)}
            )
            time.sleep(0.01)
            t = time.monotonic() - started
    finally:
        summary = live.close()
    found = re.match(r"view: (\d+) scene updates", summary)
    assert found, summary
    # DEFAULT_FPS per second are asked for; a loaded machine gets fewer, but the view did draw.
    assert int(found[1]) >= 5, summary


def test_a_live_tree_view_draws_in_its_own_process() -> None:
    from pyclik.view.tree_run import model_from_file

    model = model_from_file(Path(__file__).parents[2] / "src/pyclik/data/dual_arm_box.yaml")
    tree = model.tree
    target = tree.frame_pose(tree.neutral(), "box")
    live = LiveView({"box": model}, port=0)
    try:
        started = time.monotonic()
        t = 0.0
        while t < 1.5:
            q = np.full(tree.n_q, 0.02 * t)
            live.publish(t, {"box": (q, {"box": target, "grip": None})})
            time.sleep(0.01)
            t = time.monotonic() - started
    finally:
        summary = live.close()
    found = re.match(r"view: (\d+) scene updates", summary)
    assert found, summary
    assert int(found[1]) >= 5, summary


def test_a_failure_of_the_drawing_thread_ends_serving_with_its_error() -> None:
    from pyclik.errors import PyclikError

    shown = BrowserView({"right": humanoid_arm("right")}, port=0)
    try:
        # An arm the view does not draw: the drawing thread fails as it takes the sample.
        shown.publish(0.0, {"left": (np.zeros(7), None, None)})
        with pytest.raises(PyclikError, match=r"view: drawing failed \(KeyError\('left'\)\)"):
            shown.serve()
    finally:
        shown.close()


def test_a_view_whose_process_ended_says_so_and_is_closed() -> None:
    live = LiveView({"right": humanoid_arm("right")}, port=0)
    assert live.alive
    live._process.kill()
    live._process.join(timeout=30.0)
    assert not live.alive
    # The end of the pipe, not a 10 s wait for a summary that never comes, nor an EOFError.
    assert live.close() == "view: its process ended (exit code -9)"


def test_an_address_that_cannot_be_served_is_refused_before_any_server_starts() -> None:
    import socket

    from pyclik.errors import InvalidInputError
    from pyclik.view.address import check_address

    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        taken = listener.getsockname()[1]
        # A port out of range is checked alone: before the check, viser waited for ever
        # (tests/test_cli.py runs the commands with it, in a subprocess with a timeout).
        with pytest.raises(InvalidInputError, match="expected an integer in 0-65535, got 70000"):
            check_address("127.0.0.1", 70000)
        for make in (BrowserView, LiveView):
            for host, port, message in (
                ("127.0.0.1", taken, f"127.0.0.1:{taken} (Address already in use)"),
                ("192.0.2.1", 0, "cannot serve on 192.0.2.1:0"),  # TEST-NET-1: not here
            ):
                with pytest.raises(InvalidInputError, match=re.escape(message)):
                    make({"right": humanoid_arm("right")}, host=host, port=port)


def test_the_page_counts_the_updates_it_receives_and_draws() -> None:
    live = LiveView({side: humanoid_arm(side) for side in ("right", "left")}, port=0)
    running = threading.Event()
    running.set()
    publish = load_script("measure_view").publish_moving_arms
    publisher = threading.Thread(target=publish, args=(live, running))
    publisher.start()
    try:
        with open_page(live.url, WIDTH, HEIGHT) as opened:
            moving = opened.count_frames(2.0)
            running.clear()
            publisher.join()
            opened.page.wait_for_timeout(1000.0)
            still = opened.count_frames(2.0)
    finally:
        running.clear()
        publisher.join()
        live.close()
    assert moving.websocket_frames > 0
    assert moving.messages > 0
    assert 0 < moving.updated_frames <= moving.frames
    assert moving.updated_frames <= moving.messages
    # Once the arms stop, no update arrives and none is drawn.
    assert still.websocket_frames == still.messages == still.updated_frames == 0
    assert "updated frames drawn per second" in moving.summary()


def test_simulate_view_is_live_then_replays_the_whole_run(tmp_path: Path) -> None:
    wait_for = load_script("measure_view").wait_for
    log = tmp_path / "simulate.log"
    pyclik = Path(sys.executable).with_name("pyclik")
    # Long enough at real time for Chromium to open the page on a busy machine.
    command = [str(pyclik), "simulate", "--out", str(tmp_path / "run"), "--duration", "20"]
    with log.open("w") as out:
        process = subprocess.Popen([*command, "--view", "--port", "0"], stdout=out, stderr=out)
    try:
        url = wait_for(log, r"View at (http://\S+),", 120.0)[1]
        with open_page(url, WIDTH, HEIGHT) as opened:
            thumb = opened.page.locator(".mantine-Slider-thumb").first
            live = opened.count_frames(1.5)
            during = float(thumb.get_attribute("aria-valuemax") or "nan")
            # At real time, the run is still being computed while the page shows it.
            assert "Simulated" not in log.read_text()
            wait_for(log, r"Replay of the run at", 120.0)
            deadline = time.monotonic() + 30.0
            while float(thumb.get_attribute("aria-valuemax") or "nan") < 20.0:
                assert time.monotonic() < deadline, "the slider never spanned the run"
                opened.page.wait_for_timeout(200.0)
    finally:
        process.send_signal(signal.SIGINT)
        process.wait(timeout=30.0)
    assert live.updated_frames > 0, live.summary()
    assert 0.0 < during < 20.0
    assert process.returncode == 130
    assert re.search(r"pyclik simulate: view: \d+ scene updates", log.read_text())


def _sigint_as_at_a_terminal() -> None:
    """In the child, before exec: SIGINT ends it even where the tests run with it ignored."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("wait_for_replay", [False, True], ids=["starting", "replaying"])
def test_ctrl_c_at_a_terminal_ends_simulate_view_with_no_traceback(
    tmp_path: Path, wait_for_replay: bool
) -> None:
    wait_for = load_script("measure_view").wait_for
    # Compiled (cached) first, so that the Ctrl-C lands in the run: numba's compiler, in an
    # LLVM callback, would swallow it.
    simulate_to_csv(
        ClikController(humanoid_arm("right")), ellipse_trajectory(0.1), tmp_path / "a.csv"
    )
    log = tmp_path / "simulate.log"
    pyclik = Path(sys.executable).with_name("pyclik")
    command = [str(pyclik), "simulate", "--out", str(tmp_path / "run"), "--duration", "3"]
    with log.open("w") as out:
        # A group of its own, as a terminal's foreground job: Ctrl-C reaches every process
        # in it, the view's too. Paced at real time, the run is still computed at "View at".
        process = subprocess.Popen(
            [*command, "--view", "--port", "0"],
            stdout=out,
            stderr=out,
            start_new_session=True,
            preexec_fn=_sigint_as_at_a_terminal,
        )
    try:
        wait_for(log, r"Replay of the run at" if wait_for_replay else r"View at", 120.0)
    finally:
        os.killpg(process.pid, signal.SIGINT)
        process.wait(timeout=60.0)
    assert process.returncode == 130, log.read_text()
    assert "Traceback" not in log.read_text()
    assert "KeyboardInterrupt" not in log.read_text()


def test_simulate_view_of_a_tree_is_live_then_replays_it(tmp_path: Path) -> None:
    wait_for = load_script("measure_view").wait_for
    box = Path(__file__).parents[2] / "src/pyclik/data/dual_arm_box.yaml"
    log = tmp_path / "simulate.log"
    pyclik = Path(sys.executable).with_name("pyclik")
    command = [str(pyclik), "simulate", "--config", str(box), "--out", str(tmp_path / "run")]
    with log.open("w") as out:
        process = subprocess.Popen(
            [*command, "--time", "2", "--view", "--port", "0"],
            stdout=out,
            stderr=out,
            start_new_session=True,
            preexec_fn=_sigint_as_at_a_terminal,
        )
    try:
        url = wait_for(log, r"View at (http://\S+),", 120.0)[1]
        wait_for(log, r"Replay of the run at", 120.0)
        with urllib.request.urlopen(url, timeout=30.0) as response:
            assert b"<html" in response.read(4096).lower()
    finally:
        os.killpg(process.pid, signal.SIGINT)
        process.wait(timeout=60.0)
    text = log.read_text()
    assert process.returncode == 130, text
    assert "Traceback" not in text
    # At real time, 2 s of the run were drawn as they came.
    found = re.search(r"pyclik simulate: view: (\d+) scene updates", text)
    assert found, text
    assert int(found[1]) >= 5, text
    assert (tmp_path / "run" / "timeseries.csv").is_file()


def test_a_live_run_is_paced_at_real_time_unless_told_otherwise() -> None:
    arm = humanoid_arm("right")
    run = simulate(ClikController(arm, gains=GAINS_KP2), ellipse_trajectory(1.0), label="right")
    live = LiveView({"right": arm}, port=0)
    try:
        LiveRun(live, "right", real_time=False)(run)
        started = time.perf_counter()
        paced = LiveRun(live, "right")
        for first in range(0, len(run.time), 10):
            paced(run.rows(slice(first, first + 10)))
        elapsed = time.perf_counter() - started
    finally:
        summary = live.close()
    # Each sample waits for its time, counted from the first: the run takes its own length.
    assert elapsed >= float(run.time[-1] - run.time[0])
    assert re.match(r"view: [1-9]\d* scene updates", summary), summary


def test_a_path_is_a_trail_of_points_closer_than_their_spacing() -> None:
    from pyclik.view.browser import MAX_TRAIL_STEPS, _trail

    rng = np.random.default_rng(7)
    samples = np.cumsum(rng.normal(scale=0.01, size=(50, 3)), axis=0)
    trail = _trail(samples, 0.004)
    gaps = np.linalg.norm(np.diff(trail, axis=0), axis=1)
    steps = np.linalg.norm(np.diff(samples, axis=0), axis=1)
    # Every sample is on the trail, and no two neighbours are farther apart than the
    # spacing unless their segment needed more than MAX_TRAIL_STEPS points.
    assert all(np.any(np.all(np.isclose(trail, s), axis=1)) for s in samples)
    assert np.all(gaps <= np.maximum(0.004, steps.max() / MAX_TRAIL_STEPS) + 1e-12)
    assert np.all(gaps[gaps > 0.004 + 1e-12] >= 0.004)
    # A sample without a desired pose (NaN) drops the segments on either side of it.
    samples[20] = np.nan
    broken = _trail(samples, 0.004)
    assert np.all(np.isfinite(broken))
    assert len(broken) < len(trail)
    assert len(_trail(samples[20:21], 0.004)) == 0


def test_a_growing_path_resends_only_its_last_chunk_in_place() -> None:
    from pyclik.view.browser import PATH_CHUNK, _Path

    shown = BrowserView({"right": humanoid_arm("right")}, port=0)
    try:
        path = _Path(shown.server, "/test_path", (0, 150, 0), 0.01)
        angles = np.linspace(0.0, 6.0, 2 * PATH_CHUNK + 40)
        positions = np.column_stack([0.3 * np.cos(angles), 0.3 * np.sin(angles), angles * 0.01])
        path.draw(positions, 10)
        first = path._chunks[0][0]
        for k in range(11, len(positions)):
            path.draw(positions, k)
        # One node per chunk; the first, filled long ago, is the node it started as.
        assert sorted(path._chunks) == [0, 1, 2]
        assert path._chunks[0][0] is first
        assert path._chunks[0][1] == PATH_CHUNK + 1  # it ends where the next begins
        last = np.asarray(path._chunks[2][0].points)
        assert np.allclose(last[-1], positions[-1], atol=1e-6)
        path.draw(positions, 5)  # back to the start (the slider moved): chunks 1, 2 go
        assert sorted(path._chunks) == [0]
    finally:
        shown.close()


def test_the_render_scale_goes_into_the_url_and_is_checked() -> None:
    from pyclik.errors import InvalidInputError

    shown = BrowserView({"right": humanoid_arm("right")}, port=0, render_scale=0.5)
    try:
        assert shown.url.endswith("/?fixedDpr=0.5")
    finally:
        shown.close()
    for bad in (0.0, -1.0, 5.0, float("nan")):
        with pytest.raises(InvalidInputError, match=r"render_scale: expected a number in"):
            BrowserView({"right": humanoid_arm("right")}, port=0, render_scale=bad)
    with pytest.raises(InvalidInputError, match=r"render_scale"):
        LiveView({"right": humanoid_arm("right")}, port=0, render_scale=0.0)


def test_the_arm_follows_every_live_sample_and_the_slider_a_few_times_a_second() -> None:
    from pyclik.view.browser import SLIDER_UPDATES

    arm = humanoid_arm("right")
    shown = BrowserView({"right": arm}, port=0)
    moved: list[float] = []
    shown.time_slider.on_update(lambda _: moved.append(time.monotonic()))
    try:
        started = time.monotonic()
        while time.monotonic() - started < 2.0:
            t = time.monotonic() - started
            shown.publish(t, {"right": (np.full(7, 0.2 * t), None, None)})
            time.sleep(0.01)
        time.sleep(0.5)
        drawn = shown._time
    finally:
        shown.close()
    assert drawn == pytest.approx(2.0, abs=0.1)
    assert shown.time_slider.value == pytest.approx(drawn, abs=1e-9)
    # The arm is drawn at every update (DEFAULT_FPS per second asked); the slider moved far less.
    assert shown.frames > len(moved)
    assert len(moved) <= 2.5 * SLIDER_UPDATES + 2
