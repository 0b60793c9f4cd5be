"""Headless Chromium through Playwright, with no browser download (Debian's /usr/bin/chromium).

Where the browser or the driver is missing the tests skip, saying what is missing, unless
``SMC_PIN_REQUIRE_BROWSER=1`` (set by .ci/run), which turns that into a failure.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager

import numpy as np
import pytest

CHROMIUM = os.environ.get("SMC_PIN_CHROMIUM", "/usr/bin/chromium")
FLAGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--enable-unsafe-swiftshader", "--disable-dev-shm-usage", "--hide-scrollbars",
]  # fmt: skip


def _missing(what: str) -> None:
    message = f"browser tests need {what}"
    if os.environ.get("SMC_PIN_REQUIRE_BROWSER") == "1":
        pytest.fail(message + " (SMC_PIN_REQUIRE_BROWSER=1)")
    pytest.skip(message)


@contextmanager
def chromium_page(width: int = 800, height: int = 600):
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing("the Python package playwright (pip install -e '.[test]')")
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        _missing(f"Chromium at {CHROMIUM} (apt-get install chromium)")
    home = tempfile.mkdtemp(prefix="smc-pin-chromium-")
    env = dict(os.environ, HOME=home, XDG_CONFIG_HOME=home, XDG_CACHE_HOME=home, TMPDIR=home)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=CHROMIUM, headless=True, args=FLAGS, env=env
            )
            try:
                page = browser.new_page(viewport={"width": width, "height": height})
                yield page
            finally:
                browser.close()
    finally:
        shutil.rmtree(home, ignore_errors=True)


def screenshot(page) -> np.ndarray:  # type: ignore[no-untyped-def]
    import io

    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"), dtype=np.int16)


def changed_pixels(a: np.ndarray, b: np.ndarray, threshold: int = 30) -> int:
    return int(np.sum(np.abs(a - b).max(axis=2) > threshold))
