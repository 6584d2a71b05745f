"""The desk in a real browser: headless Chromium (Debian's ``chromium``) driven by Playwright.
The page loads and takes control; start makes the plotted tip move; a setpoint is reached on
the plot within the settling time an offline rig run gives (plus the page's frame delay); an
out-of-range gain is refused on the page with the loop's gains unchanged; a second page is
read-only; closing every page leaves the loop running with control released; a screenshot of
the running desk is saved (its path printed)."""

import shutil
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fastapi", reason="the desk needs fastapi (pip install 'phrod[desk]')")
playwright_api = pytest.importorskip("playwright.sync_api",
                                     reason="the browser tests need playwright")
CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium"
                                        if Path("/usr/bin/chromium").exists() else None)
if CHROMIUM is None:
    pytest.skip("Debian's chromium is not installed (apt-get install -y chromium)",
                allow_module_level=True)

from phrod import _core  # noqa: E402
from phrod.desk import Desk, server  # noqa: E402

ELEMENTS = 6
GAINS = (50.0, 1.0)  # the collocated law: passive, it settles in tens of ms
BAND_UM = 0.3  # 15 sensor-noise standard deviations
ARTEFACTS = Path(__file__).resolve().parents[2] / "build" / "test-artefacts"
SAMPLE_PERIOD_S = 0.01  # the plotted samples' spacing (100 samples/s)
# The settling time read off the plot (x of p and p*, against the plot's time axis): from the
# first plotted sample with the new p* to the last one outside the band, once `horizon` s of
# samples after the jump are plotted (null before).
PLOTTED_SETTLING = """([target, band, horizon]) => {
  const d = document.getElementById("plots").data;
  const t = d[0].x, p = d[0].y, goal = d[2].y;
  const first = goal.findIndex((v) => Math.abs(v - target) < 1e-9);
  if (first < 0 || t[t.length - 1] - t[first] < horizon) return null;
  let settled = t[first];
  for (let k = first; k < t.length; k++) if (Math.abs(p[k] - target) > band) settled = t[k] + 0.01;
  return settled - t[first];
}"""


def offline_settling_time(robot, jump_um, tmp_path, seeds=(1, 3, 5)) -> float:
    """The offline rig (run_fiber_rig, the same plant, law and gains) after a jump of the
    setpoint by ``jump_um`` while the loop runs: the time from the jump until |tip - p*| stays
    within BAND_UM, the longest over a few sensor-noise realisations (``seeds``)."""
    config = robot.embedded_config("collocated", GAINS, elements=ELEMENTS)
    jump = 0.05
    target = _core.Trajectory.from_samples(np.array([0.0, jump]),
                                           np.array([[0.0, 0.0], [jump_um * 1e-6, 0.0]]),
                                           _core.Interpolation.HOLD)
    times = []
    for seed in seeds:
        sensors = [robot.sensor_model(which) for which in ("tip", "actuator")]
        sensors[0].seed, sensors[1].seed = seed, seed + 1
        path = tmp_path / f"offline_{seed}.csv"
        _core.run_fiber_rig(rod=robot.rod_params(), piezo=robot.piezo_params(), target=target,
                            duration=0.4, controller=config, elements=ELEMENTS,
                            tip_sensor=sensors[0], actuator_sensor=sensors[1],
                            log_path=str(path))
        log = _core.read_sample_log(str(path))
        outside = np.abs(log["tip_m"] - log["target_m"]) * 1e6 > BAND_UM
        last = log["t_s"][outside][-1] if outside.any() else jump
        times.append(float(last + 1e-4 - jump))
    return max(times)


@pytest.fixture(scope="module")
def desk_url():
    desk = Desk(elements=ELEMENTS, controller="collocated", gains=GAINS)
    app = server.make_app(desk, frame_rate_hz=50.0)
    with server.BackgroundServer(app) as url:
        yield desk, url
    desk.close()


@pytest.fixture(scope="module")
def browser():
    with playwright_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, headless=True)
        yield browser
        browser.close()


def plotted_tip(page):
    return page.evaluate("window.desk.plottedTip()")


def test_the_desk_in_a_browser(desk_url, browser, tmp_path):
    desk, url = desk_url
    context = browser.new_context(viewport={"width": 1400, "height": 900})
    page = context.new_page()
    page.goto(url)
    page.wait_for_function("window.desk.role === 'control'", timeout=20_000)
    assert page.inner_text("#role") == "(controlling)"
    # A second page, loading meanwhile (Plotly takes seconds to compile on a loaded machine).
    second = context.new_page()
    second.goto(url, wait_until="commit")

    # Start makes the plotted tip move (to a setpoint given while stopped).
    page.fill("#sp-x", "2")
    page.fill("#sp-y", "-1")
    page.click("#apply-setpoint")
    page.click("#start")
    page.wait_for_function("window.desk.plottedTip()[0] > 1.0", timeout=10_000)
    page.wait_for_function("Math.abs(window.desk.plottedTip()[1] + 1.0) < 0.3", timeout=10_000)

    # A setpoint jump while running: on the plot's own time axis (the loop's time), the tip
    # is within the band no later than the offline settling time after the jump.
    settling = offline_settling_time(desk.robot, 4.0 - 2.0, tmp_path)
    assert 0.001 < settling < 0.3
    page.fill("#sp-x", "4")
    page.fill("#sp-y", "-1")
    page.click("#apply-setpoint")
    measured = page.wait_for_function(PLOTTED_SETTLING, arg=[4.0, BAND_UM, settling + 0.3],
                                      timeout=30_000).json_value()
    print(f"settling on the page {measured:.3f} s (loop time), offline {settling:.4f} s")
    assert measured <= settling + SAMPLE_PERIOD_S, (measured, settling)
    tips = page.evaluate("window.desk.plottedTips(10)")[0]
    assert np.all(np.abs(np.asarray(tips) - 4.0) < BAND_UM), tips

    # An out-of-range gain is refused on the page; the loop keeps its gains.
    page.fill("#kt", "-5")
    page.click("#apply-gains")
    page.wait_for_function("document.getElementById('message').textContent.includes('Kt')")
    message = page.inner_text("#message")
    assert "refused (400)" in message and "Kt" in message
    assert desk.state()["gains"] == {"Kt": GAINS[0], "bt": GAINS[1]}
    assert page.inner_text("#gains-now") == f"Kt = {GAINS[0]:g} N/m, bt = {GAINS[1]:g} N s/m"

    # A second page watches, read-only.
    second.wait_for_function("window.desk && window.desk.frames > 3", timeout=30_000)
    assert second.inner_text("#role") == "(read-only)"
    assert second.is_disabled("#start") and second.is_disabled("#apply-gains")
    assert not page.is_disabled("#start")

    ARTEFACTS.mkdir(parents=True, exist_ok=True)
    shot = ARTEFACTS / "desk_running.png"
    page.screenshot(path=str(shot))
    print(f"desk screenshot: {shot}")
    assert shot.stat().st_size > 10_000

    # Closing every page: control released, the loop as it was.
    page.close()
    second.close()
    context.close()
    deadline = time.monotonic() + 5.0
    while desk.state()["control_held"] and time.monotonic() < deadline:
        time.sleep(0.05)
    state = desk.state()
    assert state["control_held"] is False
    assert state["running"] is True
    assert state["setpoint_um"]["x_um"] == pytest.approx(4.0)
    assert state["faulted"] is False
