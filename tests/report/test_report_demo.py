"""The main job end to end: ``cpgblocks demo`` writes a complete report that a real browser
(headless Chromium) loads with no console errors and every image loaded."""

import json
import logging
import os
import shutil
import sys
from pathlib import Path

import pytest

from cpgblocks.demo import run_demo

ARTIFACTS = Path(__file__).resolve().parents[2] / "build" / "test-artifacts"


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """The main job with its progress and the CLI's log format, everything written to the
    process's stdout and stderr (worker processes and C code included) captured at the file
    descriptors."""
    out = tmp_path_factory.mktemp("demo")
    terminal = out.parent / f"{out.name}.terminal.txt"
    fd2 = open(2, "w", buffering=1, closefd=False)  # whatever file descriptor 2 is  # noqa: SIM115
    handler = logging.StreamHandler(fd2)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    handler.setLevel(logging.WARNING)
    logging.getLogger().addHandler(handler)
    saved = [os.dup(1), os.dup(2)]
    sys.stdout.flush()
    sys.stderr.flush()
    with terminal.open("wb") as fh:
        os.dup2(fh.fileno(), 1)
        os.dup2(fh.fileno(), 2)
        try:
            result = run_demo(out, progress=lambda line: print(line, file=fd2))
        finally:
            fd2.flush()
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            logging.getLogger().removeHandler(handler)
    return out, result, terminal.read_text(errors="replace")


@pytest.mark.slow
def test_a_healthy_demo_prints_no_warning(demo):
    _, result, terminal = demo
    assert result["ok"]
    assert [line for line in terminal.splitlines() if "WARNING" in line] == []
    assert "in 2 worker processes, 2 at a time in parallel" in terminal
    assert "ETA" in terminal  # the long parts say how far they are


@pytest.mark.slow
def test_demo_succeeds_and_writes_every_part(demo):
    out, result, _ = demo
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
    out, _, _ = demo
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


#: The page's checks in the browser: the FMU table's rows, text nodes with a backtick (code
#: left unrendered; tracebacks in <pre> excepted), each image's rendered width and source.
PAGE_FACTS = """
const fmuTable = document.querySelector('#fmus table');
const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
const ticks = [];
for (let n = walker.nextNode(); n; n = walker.nextNode()) {
  if (n.nodeValue.includes('`') && !n.parentElement.closest('pre')) ticks.push(n.nodeValue);
}
return {
  fmuRows: Array.from(fmuTable.tBodies[0].rows).map(r => r.cells[0].textContent + ' ' +
                                                        r.cells[1].textContent),
  ticks: ticks,
  widths: Array.from(document.images).map(i => [i.title, i.getBoundingClientRect().width]),
  sources: Array.from(document.images).map(i => i.src),
};
"""


@pytest.mark.slow
def test_report_reads_well_in_a_real_browser(demo):
    out, _, _ = demo
    browser = _chrome()
    try:
        browser.get((out / "report.html").resolve().as_uri())
        facts = browser.execute_script(PAGE_FACTS)
    finally:
        browser.quit()
    built = sorted(f"{p.stem} {p.parent.name[-1]}.0" for p in (out / "fmus").glob("fmi[23]/*.fmu"))
    assert sorted(facts["fmuRows"]) == built  # one row per FMU built, the Fast ones included
    assert {"JointCPGFast 2.0", "PepperLeftArmFast 3.0"} <= set(facts["fmuRows"])
    assert facts["ticks"] == []
    narrow = [(name, w) for name, w in facts["widths"] if w < 500]
    assert narrow == []
    assert len(facts["sources"]) == len(set(facts["sources"]))  # no image shown twice
