"""The browser view as headless Chromium draws it: ``pyclik view --screenshot`` and the tests.

Chromium is Debian's (``apt-get install chromium``), driven through the ``playwright``
package (the ``test`` extra) with no browser download of its own. WebGL is drawn in
software (SwiftShader), so no GPU is needed. Every request the page makes is recorded,
so a caller can check that nothing leaves the machine.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pyclik.errors import PyclikError

CHROMIUM_INSTALL = "apt-get update && apt-get install -y chromium"
PLAYWRIGHT_INSTALL = "pip install 'pyclik[test]' (or pip install playwright)"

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


@dataclass
class Page:
    """An open page of the view, and every URL it has requested.

    Attributes:
        page: The playwright page.
        requests: URLs the page requested, in order.
    """

    page: Any
    requests: list[str] = field(default_factory=list)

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
def open_page(url: str, width: int = 960, height: int = 600) -> Iterator[Page]:
    """Open ``url`` in headless Chromium and wait until the view's canvas is there.

    The notice that WebGL runs in software is hidden: it says nothing about the scene.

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
            args=list(CHROMIUM_ARGS),
            headless=True,
            viewport={"width": width, "height": height},
        )
        try:
            page = context.new_page()
            opened = Page(page)
            page.on("request", lambda request: opened.requests.append(request.url))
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
