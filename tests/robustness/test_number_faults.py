"""Probes of bad numbers and inputs on the command line: every value finite and in range (a
usage error, exit 2, naming the option and what is allowed), duplicates refused, booleans and
sequences refused as parameters, CSV tables read through a BOM and warned about when they do
not cover the run."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest
from probes import cli_env

from cpgblocks.cli import main

SIM = ["simulate", "user_lag:user_lag", "--t-end", "1", "--dt", "0.01"]
SWEEP = ["sweep", "--model", "rs_pair", "--t-end", "0.1", "--dt", "0.001", "--workers", "1",
         "--no-progress"]


def run(capsys, args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "RuntimeWarning" not in err
    return code, out, err


@pytest.mark.parametrize("args,said", [
    (["--dt=0"], "--dt"), (["--dt=-0.01"], "--dt"), (["--dt=nan"], "--dt"),
    (["--t-end=inf"], "--t-end"),
    (["--input", "u=nan"], "not finite"), (["--input", "u=sin:1:inf"], "not finite"),
    (["--input", "u=step:0.5:1e400"], "not finite"),
    (["--input", "u=1", "--input", "u=5"], "'u' is given twice"),
    (["--set", "lag.tau=True"], "a parameter takes one number"),
    (["--set", "lag.tau=(1,2)"], "a parameter takes one number"),
    (["--set", "lag.tau=[1,2]"], "a parameter takes one number"),
    (["--set", "lag.tau=nan"], "lag.tau"), (["--set", "lag.tau=-1"], "lag.tau"),
    (["--set", "lag.tau=abc"], "lag.tau"), (["--set", "lag.y=1e400"], "finite"),
    (["--set", "lag.tau=0.1", "--set", "lag.tau=0.2"], "twice"),
])
def test_simulate_refuses_bad_numbers(tmp_path, capsys, args, said):
    code, _, err = run(capsys, [*SIM, *args, "--out", tmp_path / "r.csv"])
    assert code == 2 and said in err, err
    assert not (tmp_path / "r.csv").exists()


def test_huge_finite_inputs_are_one_line(tmp_path, capsys):
    for expr in ("step:0.5:1e308", "sin:1:1e308:1e308"):
        code, _, err = run(capsys, [*SIM, "--input", f"u={expr}", "--out", tmp_path / "r.csv",
                                    "--backend", "python"])
        assert code == 1 and len(err.strip().splitlines()) == 1, err
        assert "not finite" in err or "non-finite" in err


@pytest.mark.parametrize("args,said", [
    (["--t-end=nan", "--param", "E.tau_m=0.3:0.4:2"], "--t-end"),
    (["--t-end=inf", "--param", "E.tau_m=0.3:0.4:2"], "--t-end"),
    (["--param", "E.tau_m=nan:0.4:4"], "finite"), (["--param", "E.tau_m=0.3:inf:4"], "finite"),
    (["--param", "E.tau_m=0.3:0.4:2", "--param", "E.tau_m=0.3:0.5:2"], "given twice"),
    (["--param", "E.tau_m=0.3:0.4:2", "--workers", "0"], "--workers"),
    (["--param", "E.tau_m=0.3:0.4:2", "--chunk-size", "0"], "--chunk-size"),
])
def test_sweep_refuses_bad_numbers(tmp_path, capsys, args, said):
    code, _, err = run(capsys, [*SWEEP, *args, "--out", tmp_path / "s.npz"])
    assert code == 2 and said in err, err
    assert not (tmp_path / "s.npz").exists()


@pytest.mark.parametrize("t_end", ["nan", "inf", "-5", "0"])
def test_ssp_export_refuses_a_bad_stop_time(tmp_path, capsys, t_end):
    code, _, err = run(capsys, ["ssp", "export", "Lag", f"--t-end={t_end}", "--out", tmp_path])
    assert code == 2 and "--t-end" in err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("args", [["--duration=nan"], ["--duration=0"], ["--dt=0"]])
def test_experiment_refuses_bad_numbers(tmp_path, capsys, args):
    code, _, err = run(capsys, ["experiment", "frequency", *args, "--out", tmp_path / "o"])
    assert code == 2


def _table(path, text, bom=False):
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode())
    return path


def test_a_csv_with_a_bom_reads_as_without(tmp_path, capsys):
    text = "time,u\n0,1\n0.5,1\n1,1\n"
    a = _table(tmp_path / "a.csv", text)
    b = _table(tmp_path / "b.csv", text, bom=True)
    for src, out in ((a, "ra.csv"), (b, "rb.csv")):
        code, _, err = run(capsys, [*SIM, "--input", f"u=csv:{src}", "--out", tmp_path / out])
        assert code == 0, err
        assert "covers" not in err
    assert (tmp_path / "ra.csv").read_bytes() == (tmp_path / "rb.csv").read_bytes()
    last = float((tmp_path / "rb.csv").read_text().splitlines()[-1].split(",")[1])
    assert abs(last - (1 - math.exp(-1 / 0.3))) < 1e-8  # the lag's step response


@pytest.mark.parametrize("command", ["simulate", "sweep"])
@pytest.mark.parametrize("text,span,said", [
    ("time,u\n0,1\n0.2,1\n", "0 … 0.2 s", "after 0.2 s its last value is held"),
    ("time,u\n-2,1\n-1,3\n", "-2 … -1 s", "after -1 s its last value is held"),
    ("time,u\n0.5,1\n1,1\n", "0.5 … 1 s", "before 0.5 s its first value is held"),
])
def test_a_csv_that_does_not_cover_the_run_is_warned_about(tmp_path, capsys, command, text,
                                                           span, said):
    src = _table(tmp_path / "short.csv", text)
    args = ([*SIM, "--out", tmp_path / "r.csv"] if command == "simulate" else
            ["sweep", "--model", "user_lag:user_lag", "--param", "lag.tau=0.2:0.4:2",
             "--t-end", "1", "--dt", "0.01", "--workers", "1", "--no-progress",
             "--out", tmp_path / "r.npz"])
    code, _, err = run(capsys, [*args, "--input", f"u=csv:{src}"])
    (line,) = [ln for ln in err.splitlines() if "covers" in ln]
    assert code == 0 and line.startswith(f"cpgblocks {command}: warning: input 'u'"), err
    assert f"the table {src} covers t = {span} of a run of 0 … 1 s; {said}" in line


def test_a_csv_that_covers_the_run_is_not_warned_about_by_sweep(tmp_path, capsys):
    src = _table(tmp_path / "full.csv", "time,u\n0,1\n1,1\n")
    code, _, err = run(capsys, ["sweep", "--model", "user_lag:user_lag", "--param",
                                "lag.tau=0.2:0.4:2", "--t-end", "1", "--dt", "0.01",
                                "--workers", "1", "--no-progress", "--input", f"u=csv:{src}",
                                "--out", tmp_path / "r.npz"])
    assert code == 0 and "covers" not in err, err


@pytest.mark.timeout_s(60)
@pytest.mark.parametrize("backend", ["native", "python"])
def test_a_run_too_long_for_memory_is_one_line(tmp_path, backend):
    # 10¹² steps: in a process of its own, so that a machine that overcommits memory kills
    # that process and not the test run
    res = subprocess.run([sys.executable, "-m", "cpgblocks.cli", "simulate", "user_lag:user_lag",
                          "--t-end", "1e9", "--dt", "1e-3", "--input", "u=1", "--backend",
                          backend, "--out", str(tmp_path / "r.csv")], env=cli_env(),
                         capture_output=True, text=True, timeout=50)
    err = res.stderr.strip()
    assert res.returncode == 1 and "Traceback" not in err and len(err.splitlines()) == 1, err
    assert "out of memory; make the run smaller" in err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("args,said", [
    (["--input", "x=1"], "the model has no input 'x' (inputs: u)"),
    (["--set", "nope.tau=1"], "user_lag has no block 'nope' (blocks: lag)"),
    (["--set", "lag.nope=1"], "block lag has no parameter or state 'nope' (parameters: tau, k"),
    (["--record", "nope"], "unknown signal to record 'nope' (signals: lag.y, u)"),
])
def test_unknown_names_are_usage_errors_listing_the_names(tmp_path, capsys, args, said):
    code, _, err = run(capsys, [*SIM, *args, "--out", tmp_path / "r.csv"])
    assert code == 2 and said in err, err
    code, _, err = run(capsys, ["sweep", "--model", "user_lag:user_lag", "--param",
                                "nope=0.1:0.2:2", "--t-end", "1", "--dt", "0.01", "--out",
                                tmp_path / "s.npz"])
    assert code == 2 and "unknown parameter 'nope' (parameters: lag.tau, lag.k" in err, err


@pytest.mark.parametrize("text,said", [
    ("time,u\n0,1\n0.5,nan\n1,1\n", "non-finite"),
    ("time,u\n0,1\n0.5,inf\n1,1\n", "non-finite"),
    ("time,u\n0,1\n1,1\n0.5,1\n", "must increase strictly"),
    ("time,u\n0,1\n0.5,1\n0.5,2\n1,1\n", "must increase strictly"),
    ("t,u\n0,1\n1,1\n", "no 'time' column (columns: t, u)"),
    ("time,u,v\n0,1,2\n1,1,2\n", "has columns u, v; name one"),
    ("time,u\n0,1\n0.5,\n1,1\n", "a row that is not numbers"),
    ("time,u\n0,1\n0.5\n1,1\n", "a row that is not numbers"),
    ("time;u\n0;1\n1;1\n", "no 'time' column (columns: time;u)"),
])
def test_a_bad_csv_input_is_a_usage_error_naming_the_file(tmp_path, capsys, text, said):
    src = _table(tmp_path / "bad.csv", text)
    code, _, err = run(capsys, [*SIM, "--input", f"u=csv:{src}", "--out", tmp_path / "r.csv"])
    assert code == 2 and said in err and str(src) in err, err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "r.csv").exists()
