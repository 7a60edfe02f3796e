"""Headless Chromium (Debian's chromium + chromium-driver) through selenium, for the HTML
reports: open a file with the network off limits and collect what the page did."""
from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--window-size=1300,1000",
         "--enable-unsafe-swiftshader")      # WebGL (the 3-D plot) in software, as --disable-gpu leaves it


def chromium_or_skip():
    """A selenium Chrome driver on a fresh profile; skips where Chromium is not installed
    (CI installs it: .ci/run), fails there instead."""
    if not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()):
        message = f"needs Debian's chromium and chromium-driver ({CHROMIUM}, {CHROMEDRIVER})"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    profile = tempfile.mkdtemp(prefix="gsfmu-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in FLAGS + (f"--user-data-dir={profile}",):
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    driver.set_page_load_timeout(300)
    driver.profile_dir = profile
    return driver


def close(driver) -> None:
    driver.quit()
    shutil.rmtree(driver.profile_dir, ignore_errors=True)


@dataclass
class Visit:
    url: str
    console: list          # browser log entries (level, message)
    requests: list         # URLs the page asked for (Network.requestWillBeSent)
    failed_loads: list     # Network.loadingFailed entries
    resources: list        # performance.getEntriesByType("resource") names
    plots: dict            # plot id -> {"traces", "types", "rendered"}


def visit(driver, path: Path, timeout: float = 240.0) -> Visit:
    """Load ``path`` after about:blank (so the logs hold only this page's events), wait until
    every plot container has been drawn, and return what happened."""
    driver.get("about:blank")
    driver.get_log("browser")
    driver.get_log("performance")
    url = Path(path).resolve().as_uri()
    driver.get(url)
    deadline = time.monotonic() + timeout
    plots = {}
    while time.monotonic() < deadline:
        plots = driver.execute_script("""
            const out = {};
            for (const d of document.querySelectorAll('.plotly-plot')) {
              out[d.id] = {traces: (d.data || []).length, types: (d.data || []).map(t => t.type),
                           rendered: d.classList.contains('js-plotly-plot') && !!d._fullLayout
                                     && d.querySelectorAll('.main-svg').length > 0};
            }
            return out;""")
        if plots and all(p["rendered"] for p in plots.values()):
            break
        time.sleep(0.5)
    perf = [json.loads(e["message"])["message"] for e in driver.get_log("performance")]
    return Visit(url=url, console=[(e["level"], e["message"]) for e in driver.get_log("browser")],
                 requests=[m["params"]["request"]["url"] for m in perf if m["method"] == "Network.requestWillBeSent"],
                 failed_loads=[m["params"] for m in perf if m["method"] == "Network.loadingFailed"],
                 resources=driver.execute_script(
                     "return performance.getEntriesByType('resource').map(e => e.name)"),
                 plots=plots)


def console_errors(v: Visit) -> list:
    return [(level, msg) for level, msg in v.console if level == "SEVERE"]
