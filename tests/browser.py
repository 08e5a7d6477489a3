"""Headless Chromium for the report and viewer tests, driven by Selenium through the system's chromedriver (Debian:
``apt-get install chromium chromium-driver``), offline: the driver's path is given, so Selenium Manager
never runs (SE_OFFLINE set as well), and the browser's own network services are switched off.

``load(driver, page)`` opens an HTML file (or a URL), waits for its load event and returns its images and
every error the browser logged while loading it (script exceptions, console errors, failed requests);
``logged_errors(driver)`` those logged since the last look.
"""

from __future__ import annotations

import base64
import os
import shutil
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import pytest

WIDTH, HEIGHT = 1280, 900  # CSS px of the first screen


def _missing() -> str | None:
    """Why no browser can be driven here, or None."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e '.[test]')"
    for binary, package in (("chromium", "chromium"), ("chromedriver", "chromium-driver")):
        if shutil.which(binary) is None:
            return f"{binary} is not installed (apt-get install -y chromium chromium-driver; .ci/run installs both)"
    return None


MISSING = _missing()
needs_browser = pytest.mark.skipif(MISSING is not None, reason=MISSING or "")


@dataclass(frozen=True)
class LoadedPage:
    """A page after its load event. images: one {src, complete, width} per <img> (width: naturalWidth,
    0 when it failed to decode); problems: the browser log's errors, one line each."""

    images: list[dict]
    problems: list[str]


@contextmanager
def chromium(width: int = WIDTH, height: int = HEIGHT) -> Iterator:
    """A headless Chromium (a Selenium WebDriver) with a fresh profile, ``width`` x ``height``; quit on exit."""
    os.environ.setdefault("SE_OFFLINE", "true")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="radiance-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium")
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run", "--no-default-browser-check",
                 f"--user-data-dir={profile}", f"--window-size={width},{height}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(options=options, service=Service(shutil.which("chromedriver")))
    try:  # the viewport itself width x height (--window-size also counts the window's frame)
        driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride", {"width": width, "height": height,
                                                                       "deviceScaleFactor": 1, "mobile": False})
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def load(driver, page: Path | str) -> LoadedPage:
    """Open the HTML file ``page`` (or an http:// URL) and wait for its load event; its images and logged
    errors."""
    driver.get_log("browser")  # reading the log empties it: what follows is this page's
    driver.get(page if str(page).startswith("http://") else Path(page).resolve().as_uri())
    images = driver.execute_script("return Array.from(document.images).map(i => ({src: i.getAttribute('src'), "
                                   "complete: i.complete, width: i.naturalWidth}))")
    return LoadedPage(images, logged_errors(driver))


def logged_errors(driver) -> list[str]:
    """The errors (SEVERE entries) the browser logged since the log was last read, one line each."""
    return [f"{e['source']}: {e['message']}" for e in driver.get_log("browser") if e["level"] == "SEVERE"]


def screenshot(driver, path: Path, full_page: bool = False) -> None:
    """PNG of the first screen (what a reader sees on opening), or of the whole page."""
    params = {"format": "png"}
    if full_page:
        height = driver.execute_script("return document.documentElement.scrollHeight")
        params.update(captureBeyondViewport=True, clip={"x": 0, "y": 0, "width": WIDTH, "height": height, "scale": 1})
    data = driver.execute_cdp_cmd("Page.captureScreenshot", params)["data"]
    Path(path).write_bytes(base64.b64decode(data))
