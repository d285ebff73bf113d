"""Probes of commands run at once into one destination: FMU builds into one ``--out`` (of one
name and of two), sweeps sharing a checkpoint and a result file, experiments into one run
folder. Each ends with whole, valid outputs: every record kept, every FMU passing its check, the
sweep's result that of a lone run, the run folder one complete run."""

from __future__ import annotations

import json
import multiprocessing
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from probes import cli_env

from cpgblocks.fmi import user_models
from cpgblocks.fmi.check import validate
from cpgblocks.lowering.c_compiler import find_compiler

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


def at_once(*commands, timeout=120) -> list[tuple[int, str]]:
    """Start every ``cpgblocks`` command, then wait for all: (exit code, stderr) of each."""
    procs = [subprocess.Popen([sys.executable, "-m", "cpgblocks.cli", *map(str, args)],
                              env=cli_env(), cwd=Path(__file__).parent, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for args in commands]
    errs = [p.communicate(timeout=timeout)[1] for p in procs]
    return [(p.returncode, err) for p, err in zip(procs, errs, strict=True)]


@needs_cc
@pytest.mark.timeout_s(150)
def test_fmu_builds_into_one_folder_keep_every_fmu_and_record(tmp_path):
    build = ["fmu", "build", "--model", "user_lag:user_lag", "--fmi", "2", "--name"]
    for round_ in range(2):  # the probe's 3 rounds agreed; the record's race is pinned below
        out = tmp_path / f"out{round_}"
        # two builds of one name and one of another, into one folder at once
        results = at_once(*[[*build, name, "--out", out] for name in ("ParA", "ParA", "ParB")])
        assert all(code == 0 and "Traceback" not in err for code, err in results), results
        assert sorted(json.loads((out / "models.json").read_text())) == ["ParA", "ParB"]
        for name in ("ParA", "ParB"):
            fmu = out / "fmi2" / f"{name}.fmu"
            with zipfile.ZipFile(fmu) as zf:
                assert zf.testzip() is None
            assert validate(fmu) == []
        assert not [p for p in out.rglob("*") if ".part" in p.name]
    res = subprocess.run([sys.executable, "-m", "cpgblocks.cli", "fmu", "check", "--out", out,
                          "--model", "user_lag:user_lag", "--t-end", "0.5"], env=cli_env(),
                         cwd=Path(__file__).parent, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "2/2 FMUs passed" in res.stdout, res.stdout + res.stderr


def _record(folder: str, name: str) -> None:
    user_models.record(Path(folder), name, "user_lag:user_lag", [], 0.001)


@pytest.mark.timeout_s(60)
def test_records_written_at_once_are_all_kept(tmp_path):
    # the read-modify-write of models.json, six processes at once (without the folder's
    # lock, several of six were lost in most rounds)
    names = [f"M{i}" for i in range(6)]
    with multiprocessing.get_context("fork").Pool(6) as pool:
        for round_ in range(5):
            folder = tmp_path / str(round_)
            folder.mkdir()
            pool.starmap(_record, [(str(folder), n) for n in names])
            assert sorted(user_models.read(folder)) == names
            assert [p.name for p in folder.iterdir()] == ["models.json"]  # no lock file left


SWEEP = ["sweep", "--model", "rs_pair", "--param", "E.tau_m=0.3:0.4:3", "--t-end", "0.2",
         "--dt", "0.001", "--workers", "1", "--chunk-size", "1", "--no-progress"]


def _arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.timeout_s(120)
def test_two_sweeps_sharing_a_checkpoint_and_a_result_agree_with_a_lone_one(tmp_path):
    ref = tmp_path / "ref.npz"
    ((code, err),) = at_once([*SWEEP, "--out", ref])
    assert code == 0, err
    want = _arrays(ref)
    for round_ in range(2):
        out, ck = tmp_path / f"s{round_}.npz", tmp_path / f"ck{round_}"
        results = at_once(*[[*SWEEP, "--checkpoint", ck, "--out", out]] * 2)
        assert all(code == 0 and "Traceback" not in err for code, err in results), results
        got = _arrays(out)
        assert got.keys() == want.keys()
        assert all(np.array_equal(got[k], want[k]) for k in want)


@pytest.mark.timeout_s(150)
def test_two_experiments_into_one_folder_leave_one_complete_run(tmp_path):
    out = tmp_path / "out"  # one round (7 s of two runs at once); the probe's three agreed
    args = ["experiment", "frequency", "--duration", "2", "--out", out, "--no-progress"]
    results = at_once(args, args)
    assert all(code == 0 and "Traceback" not in err for code, err in results), results
    assert [p.name for p in out.iterdir()] == ["frequency"]  # no staging folder left
    run = out / "frequency"
    manifest = json.loads((run / "run.json").read_text())
    assert manifest["complete"] is True
    assert sorted(p.name for p in run.iterdir()) == sorted([*manifest["files"], "run.json"])
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics and "warnings" in metrics
