"""The main job end to end: ``cpgblocks demo`` writes a complete report that a real browser
(headless Chromium) loads with no console errors and every image loaded."""

import json
import shutil
from pathlib import Path

import pytest

from cpgblocks.demo import run_demo

ARTIFACTS = Path(__file__).resolve().parents[2] / "build" / "test-artifacts"


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    result = run_demo(out, progress=False)
    return out, result


@pytest.mark.slow
def test_demo_succeeds_and_writes_every_part(demo):
    out, result = demo
    assert result["ok"], result["failed"]
    html = (out / "report.html").read_text()
    for name in ("frequency", "amplitude", "movement", "infinity"):
        m = json.loads((out / "experiments" / name / "metrics.json").read_text())
        assert set(m["joints"]) == {"LShoulderRoll", "LShoulderPitch", "LElbowYaw"}
        assert f"{name.capitalize()} interaction" in html
    assert html.count("data:image/png;base64,") >= 12
    assert "Against the paper" in html and "Floquet" in html and "Entrainment map" in html
    fmus = sorted((out / "fmus").glob("fmi[23]/*.fmu"))
    assert {p.stem for p in fmus} >= {"JointCPG", "PepperLeftArm", "PepperJointServo"}
    assert html.count("<td class=\"ok\">yes</td>") >= len(fmus)
    assert "class=\"fail\"" not in html


def _chrome():
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not (chromium and driver):
        pytest.skip("headless Chromium and chromedriver are not installed (.ci/run installs them)")
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic",
              "--no-first-run", "--disable-background-networking",
              "--disable-component-update", "--disable-sync", "--window-size=1200,2400"):
        opts.add_argument(a)
    opts.binary_location = chromium
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver), options=opts)


@pytest.mark.slow
def test_report_in_a_real_browser(demo, tmp_path):
    out, _ = demo
    browser = _chrome()
    try:
        browser.get((out / "report.html").resolve().as_uri())
        n_images = browser.execute_script("return document.images.length")
        broken = browser.execute_script(
            "return Array.from(document.images).filter(i => !(i.complete && "
            "i.naturalWidth > 0)).map(i => i.alt)")
        errors = [e for e in browser.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        shot = ARTIFACTS / "report.png"
        browser.save_screenshot(str(shot))
    finally:
        browser.quit()
    assert n_images >= 12
    assert broken == []
    assert errors == []
    assert shot.stat().st_size > 10_000
