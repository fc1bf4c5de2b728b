"""The HTML replay in a real browser: headless Chromium opens it from disk with the network
cut off, and its screenshots show the platform (not an empty Meshcat scene), moving (two
moments differ), with no error in the console and nothing loaded from the network."""

import re
import time

import matplotlib.image
import numpy as np
from pydrake.geometry import Meshcat

from gsp_drake.simulation import build_closed_loop, load_scenario, simulate
from gsp_drake.simulation.replay import write_replay

BROWSER_WINDOW = "1280,800"  # the conftest's browser


def _screenshot(driver, path):
    driver.save_screenshot(str(path))
    return matplotlib.image.imread(path)[..., :3]


def _changed(a, b):
    return float((np.abs(a - b).sum(axis=-1) > 0.05).mean())


def test_the_replay_renders_and_moves_offline(browser, tmp_path):
    scenario = load_scenario("complex_trajectory")
    scenario.duration = 1.0
    replay = write_replay(simulate(build_closed_loop(scenario, "finite_time_smc")),
                          tmp_path / "replay.html")
    html = replay.read_text()
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=[\"']https?://", html)
    empty = tmp_path / "empty.html"
    empty.write_text(Meshcat().StaticHtml())

    browser.get(empty.as_uri())
    time.sleep(1.0)
    blank = _screenshot(browser, tmp_path / "empty.png")
    browser.get_log("browser")  # only the replay's own messages below
    browser.get(replay.as_uri())
    time.sleep(0.4)
    early = _screenshot(browser, tmp_path / "early.png")
    time.sleep(0.6)
    later = _screenshot(browser, tmp_path / "later.png")

    assert _changed(early, blank) > 0.10, "the replay looks like an empty scene"
    assert _changed(early, later) > 0.005, "the animation does not move"
    severe = [e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not severe, severe
    loaded = browser.execute_script(
        "return performance.getEntriesByType('resource').map(e => e.name)")
    assert not [u for u in loaded if u.startswith(("http:", "https:"))], loaded
