"""Headless Chromium for the page tests, through selenium and chromium-driver (Debian's
``chromium`` and ``chromium-driver``, installed by ``scripts/install_system_deps.sh``). Holds no
tests. :func:`open_page` fails on any JavaScript console error and writes a screenshot."""

from __future__ import annotations

import shutil
import time
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = ("chromium", "chromium-browser", "google-chrome")
DRIVER = ("chromedriver", "chromium-driver")


def _which(names: tuple[str, ...]) -> str | None:
    return next((p for p in map(shutil.which, names) if p), None)


def start_browser(width: int = 1400, height: int = 1000) -> Any:
    """A headless Chromium driven by selenium; skips the test, with the reason, only when the
    browser, its driver or selenium is genuinely absent."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.options import Options
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("selenium is not installed (pip install -e '.[test]')")
    browser, driver = _which(CHROMIUM), _which(DRIVER)
    if browser is None or driver is None:
        pytest.skip("headless Chromium is not installed (apt-get install chromium "
                    "chromium-driver; scripts/install_system_deps.sh does it)")
    opts = Options()
    opts.binary_location = browser
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              f"--window-size={width},{height}", "--disable-extensions"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver), options=opts)


def console_errors(driver: Any) -> list[str]:
    return [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]


def open_page(driver: Any, page: Path, screenshot: Path, ready: str = "body[data-ready]",
              timeout: float = 10.0) -> float:
    """Load ``page`` from disk, wait for ``ready``, assert no console error, write a full-page
    screenshot; returns the wall seconds the load took."""
    from selenium.webdriver.common.by import By

    driver.get_log("browser")  # drop what earlier pages logged
    t0 = time.perf_counter()
    driver.get(page.resolve().as_uri())
    end = t0 + timeout
    while not driver.find_elements(By.CSS_SELECTOR, ready):
        if time.perf_counter() > end:
            raise AssertionError(f"{page}: not ready after {timeout} s; console: "
                                 f"{driver.get_log('browser')}")
        time.sleep(0.02)
    wall = time.perf_counter() - t0
    errors = console_errors(driver)
    assert not errors, f"{page}: JavaScript console errors: {errors}"
    screenshot_full(driver, screenshot)
    return wall


def screenshot_full(driver: Any, path: Path) -> Path:
    size = driver.get_window_size()
    h = driver.execute_script("return document.documentElement.scrollHeight")
    driver.set_window_size(size["width"], min(max(size["height"], int(h) + 40), 4000))
    driver.save_screenshot(str(path))
    driver.set_window_size(size["width"], size["height"])
    return path
