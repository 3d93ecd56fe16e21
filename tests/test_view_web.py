"""The web viewer rendered headlessly (repro.present.view.web): the welcome-page detector on
drawn images, the refusals, and (slow, with Chromium and Playwright installed) a real render in
the light theme."""

from __future__ import annotations

import importlib.util
import io
import shutil

import numpy as np
import pytest
from PIL import Image

from repro.core.config import load_config
from repro.present.view import ViewerError, web_screenshot, write_view
from repro.present.view import web as web_mod
from repro.runs.run import run_experiment


def _png(rgb: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(rgb.astype(np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def _page(background: int) -> np.ndarray:
    return np.full((1000, 1600, 3), background, dtype=np.uint8)


@pytest.mark.parametrize("background", [250, 15])
def test_the_welcome_pages_selected_source_is_recognised(background):
    page = _page(background)
    assert not web_mod.showing_welcome(_png(page))
    page[57:80, 8:190] = (37, 99, 235)  # the selected "Welcome to rerun" source, selection blue
    assert web_mod.showing_welcome(_png(page))


def test_a_drawn_view_with_blue_elsewhere_is_not_the_welcome_page():
    page = _page(250)
    page[600:800, 900:1300] = (37, 99, 235)  # e.g. blue bars of a plot
    page[60:62, 20:40] = (37, 99, 235)  # a few blue pixels at the top left: a tab's underline
    assert not web_mod.showing_welcome(_png(page))


def test_an_unknown_theme_is_refused(tmp_path):
    with pytest.raises(ValueError, match="theme must be one of light, dark"):
        web_screenshot(tmp_path / "v.rrd", tmp_path / "v.png", theme="sepia")


def test_no_chromium_is_one_line_saying_what_to_install(monkeypatch):
    monkeypatch.delenv("REPRO_CHROMIUM", raising=False)
    monkeypatch.setattr(web_mod.shutil, "which", lambda name: None)
    with pytest.raises(ViewerError, match="apt-get install chromium"):
        web_mod.chromium_executable()


def _can_render() -> str | None:
    if importlib.util.find_spec("playwright") is None:
        return "Playwright is not installed (pip install 'repro[web]')"
    if not (shutil.which("chromium") or shutil.which("chromium-browser")):
        return "Chromium is not installed (apt-get install chromium)"
    return None


@pytest.mark.slow
def test_the_light_theme_render_shows_the_recording(tmp_path):
    why = _can_render()
    if why:
        pytest.skip(why)
    rec = tmp_path / "run.mcap"
    run_experiment(load_config("smoke"), 0, rec, quiet=True)
    summary = write_view(rec, tmp_path / "view.rrd")
    png = web_screenshot(summary.path, tmp_path / "light.png", theme="light", size=(1280, 800))
    rgb = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert rgb.shape[:2] == (800, 1280)
    assert not web_mod.showing_welcome(png.read_bytes())
    assert rgb.mean() > 180, "the light theme's background is light"
    # The Throw view draws the arm in its own colour (205, 145, 85).
    near = np.all(np.abs(rgb - np.array([205, 145, 85])) <= 12, axis=-1).sum()
    assert near >= 100, f"the arm is not drawn ({near} pixels of its colour)"
