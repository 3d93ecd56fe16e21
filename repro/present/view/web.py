"""The web viewer rendered headlessly: `web_screenshot`, a PNG of ``rerun --serve-web`` in
Chromium, in the light or the dark theme.

The native viewer's headless screenshot (`repro.present.view.viewer.screenshot`) shows the dark
theme only; the web viewer takes ``&theme=light|dark`` in its URL, so this is how the view's
legibility in the light theme is checked (docs/RECORDING.md shows the results). It needs
Playwright (``pip install 'repro[web]'``, which ``make setup`` installs) and a Chromium binary
from the system (Debian/Ubuntu: ``apt-get install chromium``); with no GPU, Chromium draws WebGL
through SwiftShader on the CPU, which takes a minute or more for a small recording.
"""

from __future__ import annotations

import io
import os
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from repro.core import safeio
from repro.present.view.viewer import ViewerError, serve_web

__all__ = ["CHROMIUM_FLAGS", "THEMES", "chromium_executable", "showing_welcome", "web_screenshot"]

THEMES = ("light", "dark")

CHROMIUM_FLAGS = (
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-quic",
    "--no-first-run",
)
"""Chromium's flags for a headless render with no GPU and a closed network: WebGL 2 through
SwiftShader (the web viewer falls back to it from WebGPU), and no background connections (each
would be refused, many at a time)."""


def chromium_executable() -> str:
    """``$REPRO_CHROMIUM``, else ``chromium`` or ``chromium-browser`` on PATH; a ViewerError
    saying what to install when there is none."""
    found = os.environ.get("REPRO_CHROMIUM") or next(
        (p for p in map(shutil.which, ("chromium", "chromium-browser")) if p), None
    )
    if not found:
        raise ViewerError(
            "web_screenshot needs Chromium: apt-get install chromium (or set REPRO_CHROMIUM)"
        )
    return found


def showing_welcome(png: bytes) -> bool:
    """Whether a screenshot shows the web viewer's welcome page, not the recording.

    Until the recording has streamed in, the viewer shows its source list with the welcome item
    selected, a pill of the selection blue at the top left; once the recording's blueprint is
    applied that panel is hidden (our blueprint collapses it). Rerun 0.41's layout.
    """
    from PIL import Image  # lazy: matplotlib's dependency, only needed here

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    corner = rgb[40:110, 0:210]
    r, g, b = corner[..., 0], corner[..., 1], corner[..., 2]
    return int(np.sum((b > 180) & (r < 90) & (b - g > 60))) > 200


def web_screenshot(
    rrd: str | os.PathLike[str],
    png: str | os.PathLike[str],
    *,
    theme: str = "light",
    size: tuple[int, int] = (1600, 1000),
    timeout: float = 600.0,
    poll: float = 5.0,
) -> Path:
    """Render ``rrd`` in the web viewer, in headless Chromium, in ``theme``, and save a PNG.

    Serves the file with `serve_web` (127.0.0.1, free ports), opens its URL with
    ``&theme=THEME`` and takes a screenshot every ``poll`` seconds; the one saved is the first
    that no longer shows the welcome page (`showing_welcome`) and that the next one repeats
    (drawn and settled). The viewer and the browser are stopped in every case.

    Raises
    ------
    ValueError
        An unknown theme.
    ViewerError
        No Playwright or Chromium, the viewer did not start, or no settled drawing within
        ``timeout`` seconds.
    """
    if theme not in THEMES:
        raise ValueError(f"theme must be one of {', '.join(THEMES)}, got {theme!r}")
    try:
        from playwright.sync_api import sync_playwright  # lazy: the optional 'web' extra
    except ImportError:
        raise ViewerError(
            "web_screenshot needs Playwright: pip install 'repro[web]' (make setup does)"
        ) from None
    browser_path = chromium_executable()
    server = serve_web(rrd)
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=browser_path, args=list(CHROMIUM_FLAGS))
            try:
                page = browser.new_page(viewport={"width": size[0], "height": size[1]})
                page.goto(f"{server.url}&theme={theme}")
                shot = _settled(page, timeout, poll)
            finally:
                browser.close()
    finally:
        server.terminate()
    out = Path(png)
    with safeio.atomic_output(out, force=True) as tmp:
        Path(tmp).write_bytes(shot)
    return out


def _settled(page: Any, timeout: float, poll: float) -> bytes:
    deadline = time.monotonic() + timeout
    previous = None
    while time.monotonic() < deadline:
        page.wait_for_timeout(poll * 1000)
        shot = page.screenshot(timeout=timeout * 1000)
        if shot == previous and not showing_welcome(shot):
            return bytes(shot)
        previous = shot
    raise ViewerError(f"the web viewer showed no settled drawing of the recording in {timeout:g} s")
