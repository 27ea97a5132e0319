"""The browser view as headless Chromium draws it: ``pyclik view --screenshot`` and the tests.

Chromium is Debian's (``apt-get install chromium``), driven through the ``playwright``
package (the ``screenshot`` extra) with no browser download of its own. WebGL is drawn in
software (SwiftShader), so no GPU is needed. Every request the page makes is recorded,
so a caller can check that nothing leaves the machine, and the page counts what it
receives and draws (:meth:`Page.count_frames`), so the view's frame rate is measured in the
browser, not at the server.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pyclik.errors import PyclikError

CHROMIUM_INSTALL = "apt-get update && apt-get install -y chromium"
SCREENSHOT_EXTRA = "screenshot"
"""The extra that brings what a screenshot needs: the view and playwright."""

PLAYWRIGHT_INSTALL = f"pip install 'pyclik[{SCREENSHOT_EXTRA}]'"

CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    # WebGL in software: there is no GPU on CI.
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
)

FRAME_PROBE = """
(() => {
  // What the page receives and draws, for Page.count_frames. viser's client reads its
  // websocket in a worker and posts the scene messages to the page: a message from a
  // worker is a scene update received. An animation frame that issued WebGL draw calls
  // is a frame drawn; one drawn after an update arrived is a frame that showed it.
  const probe = {messages: 0, frames: 0, updated: 0, fresh: false, draws: 0};
  window.__pyclikFrames = probe;
  const NativeWorker = window.Worker;
  window.Worker = function (...args) {
    const worker = new NativeWorker(...args);
    worker.addEventListener("message", () => { probe.messages++; probe.fresh = true; });
    return worker;
  };
  window.Worker.prototype = NativeWorker.prototype;
  for (const context of [WebGLRenderingContext, WebGL2RenderingContext]) {
    for (const name of ["drawArrays", "drawElements", "drawArraysInstanced",
                        "drawElementsInstanced"]) {
      const native = context.prototype[name];
      if (native === undefined) continue;
      context.prototype[name] = function (...args) {
        probe.draws++;
        return native.apply(this, args);
      };
    }
  }
  const nativeFrame = window.requestAnimationFrame.bind(window);
  window.requestAnimationFrame = (callback) => nativeFrame((time) => {
    const before = probe.draws;
    const fresh = probe.fresh;
    callback(time);
    if (probe.draws > before) {
      probe.frames++;
      if (fresh) { probe.updated++; probe.fresh = false; }
    }
  });
})();
"""
"""Counts, in the page, scene messages received and animation frames drawn (see above)."""

SCENE_TIMEOUT = 60.0
"""Longest wait for the page to draw a steady scene [s] (software WebGL on a busy machine)."""


def chromium_executable() -> str:
    """The system's Chromium.

    Raises:
        PyclikError: It is not installed; the message gives the install command.
    """
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    raise PyclikError(f"the browser view's screenshot needs Chromium: {CHROMIUM_INSTALL}")


@dataclass(frozen=True)
class FrameCounts:
    """What the page received and drew over ``seconds`` (:meth:`Page.count_frames`).

    Attributes:
        seconds: Wall time counted over [s].
        websocket_frames: Websocket frames the page received from the server.
        messages: Scene messages the page's websocket worker handed to the page.
        frames: Animation frames in which the page drew (issued WebGL draw calls).
        updated_frames: Frames drawn after a new scene message: the updates shown.
    """

    seconds: float
    websocket_frames: int
    messages: int
    frames: int
    updated_frames: int

    def summary(self) -> str:
        """The counts per second, one line."""
        rate = 1.0 / self.seconds
        return (
            f"browser: {self.updated_frames * rate:.1f} updated frames drawn per second "
            f"({self.frames * rate:.1f} frames drawn, {self.websocket_frames * rate:.1f} "
            f"websocket frames received per second, over {self.seconds:.1f} s)"
        )


@dataclass
class Page:
    """An open page of the view, every URL it has requested, and the frames it received.

    Attributes:
        page: The playwright page.
        requests: URLs the page requested, in order.
        websocket_frames: Websocket frames received so far.
    """

    page: Any
    requests: list[str] = field(default_factory=list)
    websocket_frames: int = 0

    def received(self, _payload: object) -> None:
        """Count a websocket frame (playwright's ``framereceived``)."""
        self.websocket_frames += 1

    def count_frames(self, seconds: float) -> FrameCounts:
        """Count what the page receives and draws over the next ``seconds`` [s]."""
        before, frames = self.page.evaluate("({...window.__pyclikFrames})"), self.websocket_frames
        started = time.monotonic()
        self.page.wait_for_timeout(seconds * 1000.0)
        after = self.page.evaluate("({...window.__pyclikFrames})")
        return FrameCounts(
            seconds=time.monotonic() - started,
            websocket_frames=self.websocket_frames - frames,
            messages=int(after["messages"] - before["messages"]),
            frames=int(after["frames"] - before["frames"]),
            updated_frames=int(after["updated"] - before["updated"]),
        )

    def steady_screenshot(self, out: Path | None = None) -> bytes:
        """A PNG of the page once two screenshots half a second apart are the same.

        Raises:
            PyclikError: The scene did not settle within :data:`SCENE_TIMEOUT`.
        """
        deadline = time.monotonic() + SCENE_TIMEOUT
        previous = b""
        while time.monotonic() < deadline:
            shot: bytes = self.page.screenshot()
            if shot == previous:
                if out is not None:
                    out.write_bytes(shot)
                return shot
            previous = shot
            time.sleep(0.5)
        raise PyclikError(f"view: the page did not settle within {SCENE_TIMEOUT:g} s")


@contextmanager
def open_page(
    url: str, width: int = 960, height: int = 600, *, browser_args: Sequence[str] = ()
) -> Iterator[Page]:
    """Open ``url`` in headless Chromium and wait until the view's canvas is there.

    The notice that WebGL runs in software is hidden: it says nothing about the scene.
    ``browser_args`` are Chromium switches added to :data:`CHROMIUM_ARGS`.

    Raises:
        PyclikError: playwright or Chromium is missing (with the install command), or the
            page did not load.
    """
    executable = chromium_executable()
    try:
        from playwright.sync_api import Error, sync_playwright
    except ImportError as exc:
        raise PyclikError(f"the screenshot needs playwright: {PLAYWRIGHT_INSTALL}") from exc
    with sync_playwright() as driver, tempfile.TemporaryDirectory() as profile:
        context = driver.chromium.launch_persistent_context(
            profile,
            executable_path=executable,
            args=[*CHROMIUM_ARGS, *browser_args],
            headless=True,
            viewport={"width": width, "height": height},
        )
        try:
            page = context.new_page()
            opened = Page(page)
            page.on("request", lambda request: opened.requests.append(request.url))
            page.on("websocket", lambda socket: socket.on("framereceived", opened.received))
            page.add_init_script(FRAME_PROBE)
            page.goto(url)
            page.wait_for_selector("canvas", timeout=SCENE_TIMEOUT * 1000)
            page.add_style_tag(content=".mantine-Notifications-root { display: none; }")
            yield opened
        except Error as exc:
            raise PyclikError(f"view: {url}: {exc.message.splitlines()[0]}") from exc
        finally:
            context.close()


def screenshot(url: str, out: Path, width: int = 960, height: int = 600) -> None:
    """Save the view at ``url`` as headless Chromium draws it, once it is steady, to ``out``."""
    with open_page(url, width, height) as page:
        page.steady_screenshot(out)
