"""A healthy run is quiet: a guard engaging is information, never a WARNING on the terminal,
on the path the main job uses (an FMU checked in fmpy; a scheduler run) — fast versions of the
full check in test_report_demo.py."""

from __future__ import annotations

import logging

import numpy as np

from cpgblocks import Diagram
from cpgblocks.blocks import SimpleServo
from cpgblocks.cli import main
from cpgblocks.fmi.check import check_fmu
from cpgblocks.fmi.export import export_diagram


def servo() -> Diagram:
    d = Diagram("RateLimited")
    d.add("s", SimpleServo(), vmax=0.5)  # a 1 rad step at t = 0: the rate limit engages at once
    d.expose_input("cmd", "s.cmd", unit="rad")
    d.expose_output("pos", "s.pos")
    return d


def test_fmu_check_with_a_guard_engaged_at_start_prints_nothing(tmp_path, capfd):
    path = export_diagram(servo(), 2, tmp_path / "RateLimited.fmu", name="RateLimited",
                          step=1e-3)
    capfd.readouterr()
    res = check_fmu(path, servo().compile(dt=1e-3))
    out = capfd.readouterr()
    assert res.ok, res.problems
    assert "WARNING" not in out.out + out.err and "engaged" not in out.out + out.err


def test_a_run_logs_its_guards_once_at_info(caplog):
    with caplog.at_level(logging.DEBUG, logger="cpgblocks"):
        res = servo().compile().simulate(1.0, 1e-3, inputs={"cmd": 1.0}, backend="python")
    assert res.guards_engaged["s.rate_limit"] > 0
    lines = [r for r in caplog.records if "guards engaged" in r.getMessage()]
    assert [r.levelname for r in lines] == ["INFO"]
    assert "s.rate_limit" in lines[0].getMessage()
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert np.all(np.isfinite(res["s.pos"]))


def test_demo_help_describes_the_main_job(capsys):
    assert main(["demo", "--help"]) == 0
    text = capsys.readouterr().out
    assert "Run the main job and write OUT/report.html" in text and "--jobs" in text
