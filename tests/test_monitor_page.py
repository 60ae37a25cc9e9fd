"""'neuroctl monitor' against a running SIL loop (run + sim --realtime), through its API and in a real
headless Chromium: the trend grows, a set point typed on the page moves the loop, an out-of-range
one is refused on the page.

The browser is the system's Chromium driven by selenium through /usr/bin/chromedriver (never a
downloaded browser).  Without it the browser test is skipped locally and fails in CI (CI=true),
where .ci/run installs it.  NEUROCTL_MONITOR_SCREENSHOT=PATH keeps the page's screenshot there
(docs/monitor.md's figure is made so).
"""

from __future__ import annotations

import concurrent.futures
import os
import shutil
import tempfile
import time
from pathlib import Path

import pytest
from monitor_sil import SETPOINT, SilWithMonitor
from transport_helpers import until

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage", "--window-size=1400,1000")


@pytest.fixture(scope="module")
def sil(tmp_path_factory):
    loop = SilWithMonitor(tmp_path_factory.mktemp("monitor"))
    loop.spawn()
    # Chromium starts while the loop's processes start (each takes seconds on a busy machine).
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        browser = pool.submit(_start_browser)
        try:
            loop.browser = browser  # the browser test takes its result (or its failure to start)
            yield loop.wait_ready()
        finally:
            concurrent.futures.wait([browser], timeout=60)
            started = browser.result() if browser.done() and browser.exception() is None else None
            if isinstance(started, tuple):
                started[0].quit()
                shutil.rmtree(started[1], ignore_errors=True)
            loop.stop()


def test_api_status_shows_the_step_count_growing_and_the_trend_buffers(sil):
    first = sil.api_status()
    time.sleep(0.5)  # 25 samples at 20 ms
    second = sil.api_status()
    assert second["status"]["steps"] > first["status"]["steps"] > 0
    assert second["status"]["format"] == "neuroctl.status/1" and second["status"]["timing"] == "periodic"
    trends = second["trends"]
    n = len(trends["t"])
    assert n > len(first["trends"]["t"]) and n > 10
    assert len(trends["y"]) == 1 and len(trends["u"]) == 1 and len(trends["y"][0]) == n == len(trends["u"][0])
    # one point per sample (status.period_s = ts), on the loop's own time axis
    assert trends["t"][-1] - trends["t"][-11] == pytest.approx(trends["steps"][-1] - trends["steps"][-11], abs=3)
    info = second["info"]
    assert info["inputs"] == ["u"] and info["outputs"] == ["y"] and info["input_units"] == ["%"]
    assert info["limits"]["u_max"] == [90.0] and info["limits"]["setpoint_max_rate"] == [2.0]


def test_api_refuses_an_out_of_range_setpoint_and_cross_site_requests(sil):
    code, answer = sil.post("/api/setpoint", b'{"values": [11]}', {"Content-Type": "application/json"})
    assert code == 422 and answer["state"] == "refused" and answer["reason"] == "setpoint_range"
    assert "y = 11 outside [0, 10]" in answer["message"]
    # a form post from another site cannot carry JSON without a preflight; an Origin must be ours
    code, _ = sil.post("/api/setpoint", b'{"values": [5]}', {"Content-Type": "text/plain"})
    assert code == 415
    code, _ = sil.post("/api/setpoint", b'{"values": [5]}', {"Content-Type": "application/json",
                                                            "Origin": "http://example.com"})
    assert code == 403
    status = sil.api_status()["status"]
    assert status["setpoint_target"] == SETPOINT["initial"]  # nothing reached the loop
    assert "bad_mac" not in status["rejected"]["transport"]   # the keyed link: every frame authenticated


def _start_browser():
    """(driver, profile folder), or a string saying what is missing."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        return "needs selenium (pip install 'neuroctl[dev]')"
    if not (os.path.exists(CHROMIUM) and os.path.exists(CHROMEDRIVER)):
        return f"needs {CHROMIUM} and {CHROMEDRIVER} (apt-get install chromium chromium-driver)"
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    profile = tempfile.mkdtemp(prefix="neuroctl-chromium-")
    for flag in (*FLAGS, f"--user-data-dir={profile}"):
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=options), profile


def test_the_page_trends_and_steers_the_loop_in_headless_chromium(sil, tmp_path: Path):
    from selenium.webdriver.common.by import By

    started = sil.browser.result(timeout=60)
    if isinstance(started, str):
        if os.environ.get("CI") == "true":
            pytest.fail(f"the browser test {started}; .ci/run installs it")
        pytest.skip(started)
    driver = started[0]
    try:
        driver.set_page_load_timeout(20)
        driver.get(sil.url)
        points = lambda: driver.execute_script("return window.neuroctlMonitor.points()")  # noqa: E731
        steps = lambda: int(driver.find_element(By.ID, "steps").text or 0)  # noqa: E731
        n0 = until(points, 15, "the page to receive the trend buffers")
        s0 = until(steps, 15, "the page to show the step count")
        until(lambda: points() > n0 + 10 and steps() > s0 + 10, 15, "the trend to grow by push")
        # each record once on the page (a page that joins late must not get points twice)
        assert points() <= len(sil.api_status()["trends"]["t"])
        chart = driver.find_element(By.ID, "chart-y-0")
        assert int(chart.get_attribute("data-points")) > 0, "the y trend was not drawn"
        assert driver.find_element(By.ID, "mode").text in ("MODEL", "FALLBACK")

        # a set point typed on the page moves the loop
        field = driver.find_element(By.ID, "sp-input-0")
        field.clear()
        field.send_keys("6")
        driver.find_element(By.ID, "sp-send").click()
        result = driver.find_element(By.ID, "sp-result")
        until(lambda: result.get_attribute("data-state") in ("accepted", "refused", "not_sent", "unconfirmed"),
              30, "the page to show the set point's answer")
        assert result.get_attribute("data-state") == "accepted", result.text
        status = until(lambda: (s := sil.api_status()["status"])["y"][0] > 5.0 and s, 30, "y to move towards 6")
        assert status["setpoint_target"] == [6.0]
        assert "bad_mac" not in status["rejected"]["transport"]   # the page's set point carried the MAC

        # an out-of-range one is refused on the page, with the reason, and never reaches the loop
        field.clear()
        field.send_keys("15")
        driver.find_element(By.ID, "sp-send").click()
        until(lambda: result.get_attribute("data-state") == "refused", 20, "the page to refuse 15")
        assert "setpoint_range" in result.text and "outside [0, 10]" in result.text, result.text
        assert "refused" in driver.find_element(By.ID, "events").text
        assert sil.api_status()["status"]["setpoint_target"] == [6.0]

        time.sleep(0.6)  # let the trend show the step response before the picture
        shot = tmp_path / "monitor.png"
        driver.save_screenshot(str(shot))
        assert shot.stat().st_size > 10_000
        keep = os.environ.get("NEUROCTL_MONITOR_SCREENSHOT")
        if keep:
            shutil.copyfile(shot, keep)
        # the page's own code raised nothing (the 422 of the refused set point is logged as a network error)
        errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE" and e["source"] == "javascript"]
        assert not errors, errors
    finally:
        driver.get("about:blank")  # the fixture quits the browser
