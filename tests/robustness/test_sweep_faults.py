"""Sweep probes: torn, foreign and duplicated chunks, a corrupt manifest, the memory estimate,
``--out``, Ctrl-C/SIGTERM, a SIGKILL of the main process (no orphan workers) and kills of the
whole process group followed by a resume (the result of an uninterrupted sweep)."""

from __future__ import annotations

import json
import logging
import os
import signal
import time

import numpy as np
import pytest
from probes import alive, children

from cpgblocks.cli import main
from cpgblocks.core.errors import ParameterError
from cpgblocks.sweep import ModelSpec, check_memory, grid, run_sweep

RS = ModelSpec("cpgblocks.controllers.reference:forced_rs_pair")


def _sweep(ckpt, taus=(0.3, 0.32, 0.34, 0.36), **kw):
    return run_sweep(RS, grid({"E.tau_m": list(taus)}), t_end=0.2, dt=1e-3, inputs={"F": 0.3},
                     record=["VE"], record_every=10, chunk_size=1, workers=1,
                     checkpoint=ckpt, progress=False, **kw)


@pytest.fixture
def reference(tmp_path):
    return _sweep(tmp_path / "reference")["VE"]


def _resume_recomputes(ckpt, caplog, reference, chunk, warning):
    """Resume the sweep in ``ckpt``: only ``chunk`` is computed again, with a WARNING saying
    ``warning``, and the result equals the uninterrupted ``reference``."""
    with caplog.at_level(logging.WARNING, "cpgblocks.sweep"):
        res = _sweep(ckpt)
    assert res.computed == [chunk]
    assert warning in caplog.text
    np.testing.assert_array_equal(res["VE"], reference)
    return res


def test_torn_chunk_is_recomputed_with_a_warning(tmp_path, reference, caplog):
    ckpt = tmp_path / "ckpt"
    _sweep(ckpt)
    chunk = ckpt / "chunk-00002.npz"
    chunk.write_bytes(chunk.read_bytes()[:150])  # truncated mid-file
    _resume_recomputes(ckpt, caplog, reference, 2, "torn")
    assert "chunk-00002" in caplog.text


def test_foreign_chunk_is_recomputed_with_a_warning(tmp_path, reference, caplog):
    ckpt, other = tmp_path / "ckpt", tmp_path / "other"
    _sweep(ckpt)
    _sweep(other, taus=(0.4, 0.42, 0.44, 0.46))
    (ckpt / "chunk-00001.npz").write_bytes((other / "chunk-00001.npz").read_bytes())
    _resume_recomputes(ckpt, caplog, reference, 1, "another sweep")


def test_duplicated_chunk_is_recomputed_with_a_warning(tmp_path, reference, caplog):
    ckpt = tmp_path / "ckpt"
    _sweep(ckpt)
    (ckpt / "chunk-00001.npz").write_bytes((ckpt / "chunk-00000.npz").read_bytes())
    res = _resume_recomputes(ckpt, caplog, reference, 1, "duplicated")
    assert not np.array_equal(res["VE"][0], res["VE"][1])


@pytest.mark.parametrize("content", [b"[1,2]", b"{\"key\": 5}", b"\xff\xfe garbage", b""])
def test_corrupt_manifest_is_an_error_naming_the_file_and_the_fix(tmp_path, content):
    ckpt = tmp_path / "ckpt"
    _sweep(ckpt)
    (ckpt / "sweep.json").write_bytes(content)
    with pytest.raises(ParameterError, match=r"sweep\.json.*delete .*sweep\.json"):
        _sweep(ckpt)
    (ckpt / "sweep.json").unlink()  # the fix: the chunks are checked and reused
    assert _sweep(ckpt).computed == []


def test_corrupt_manifest_on_the_command_line(tmp_path, capsys):
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    (ckpt / "sweep.json").write_text("[1,2]")
    code = main(["sweep", "--model", "rs_pair", "--param", "E.tau_m=0.3:0.4:2", "--t-end",
                 "0.1", "--dt", "0.001", "--workers", "1", "--checkpoint", str(ckpt),
                 "--out", str(tmp_path / "s.npz"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    assert str(ckpt / "sweep.json") in err and "delete" in err


def test_a_grid_too_large_is_refused_before_it_is_built(tmp_path, capsys):
    t0 = time.monotonic()
    code = main(["sweep", "--model", "rs_pair", "--param", "E.tau_m=0.3:0.4:10000",
                 "--param", "E.tau_s=0.3:0.4:10000", "--out", str(tmp_path / "s.npz")])
    err = capsys.readouterr().err
    assert code == 1 and time.monotonic() - t0 < 10
    assert "100000000 points" in err and "GiB" in err and "--record-every" in err
    assert not (tmp_path / "s.npz").exists()


def test_memory_estimate_against_a_given_budget():
    # 1000 points × 2 signals × 101 samples × 8 B, twice, plus the points themselves
    need = check_memory(1000, 1, 2, 101, available=10**9)
    assert need == 1000 * (250 + 120) + 2 * 8 * 1000 * 2 * 101
    with pytest.raises(ParameterError, match="--record"):
        check_memory(1000, 1, 2, 101, available=need)


def test_out_takes_a_file_name_and_says_what_it_wrote(tmp_path, capsys):
    base = ["sweep", "--model", "rs_pair", "--param", "E.tau_m=0.3:0.4:2", "--t-end", "0.1",
            "--dt", "0.001", "--workers", "1", "--no-progress"]
    folder = tmp_path / "results"
    folder.mkdir()
    assert main([*base, "--out", str(folder)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert not (tmp_path / "results.npz").exists()
    assert main([*base, "--out", str(tmp_path / "plain")]) == 0
    out = capsys.readouterr().out
    assert f"to {tmp_path / 'plain'}" in out
    with np.load(tmp_path / "plain") as z:  # exactly that name, npz content
        assert z["VE"].shape[0] == 2
    assert not (tmp_path / "plain.npz").exists()


def test_saving_over_a_result_never_leaves_a_torn_file(tmp_path, monkeypatch):
    out = tmp_path / "s.npz"
    res = _sweep(None)
    res.save(out)
    before = out.read_bytes()

    def torn(fh, **arrays):
        fh.write(b"PK\x03\x04 half")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez", torn)
    with pytest.raises(KeyboardInterrupt):
        res.save(out)
    assert out.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["s.npz"]


SLOW = ["sweep", "--model", "slow_models:slow_rs_pair", "--param", "pair.E.tau_m=0.3:0.4:40",
        "--t-end", "1", "--dt", "0.01", "--record", "held", "--chunk-size", "1",
        "--workers", "2", "--no-progress"]


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_sweep_ends_cleanly_and_keeps_its_chunks(cli, tmp_path, sig, code):
    ckpt = tmp_path / "ckpt"
    run = cli(*SLOW, "--checkpoint", ckpt, "--out", tmp_path / "s.npz")
    run.wait_for(lambda: len(list(ckpt.glob("chunk-*.npz"))) >= 2, what="two chunks")
    workers = children(run.proc.pid)
    run.signal(sig)
    rc, out, err = run.finish(30)
    assert rc == code, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "kept in" in lines[0] and str(ckpt) in lines[0]
    assert not (tmp_path / "s.npz").exists()
    deadline = time.monotonic() + 5
    while any(alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(alive(w) for w in workers)


def test_sigkill_of_the_main_process_leaves_no_worker_running(cli, tmp_path):
    ckpt = tmp_path / "ckpt"
    run = cli(*SLOW, "--checkpoint", ckpt, "--out", tmp_path / "s.npz")
    run.wait_for(lambda: len(list(ckpt.glob("chunk-*.npz"))) >= 1, what="a chunk")
    workers = children(run.proc.pid)
    assert len(workers) >= 2
    run.signal(signal.SIGKILL)
    run.proc.wait(10)
    deadline = time.monotonic() + 5
    while any(alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [w for w in workers if alive(w)]
    kept = json.loads((ckpt / "sweep.json").read_text())["points"]
    assert kept == 40


@pytest.mark.timeout_s(120)
def test_sweeps_killed_twice_then_resumed_equal_an_uninterrupted_one(cli, tmp_path):
    sixteen = [a if a != "pair.E.tau_m=0.3:0.4:40" else "pair.E.tau_m=0.3:0.4:16" for a in SLOW]
    rc, _, err = cli(*sixteen, "--out", tmp_path / "ref.npz").finish(60)
    assert rc == 0, err
    ckpt, out = tmp_path / "ckpt", tmp_path / "s.npz"
    for kept in (3, 8):  # kill -9 of the whole process group, twice, midway
        run = cli(*sixteen, "--checkpoint", ckpt, "--out", out)
        run.wait_for(lambda n=kept: len(list(ckpt.glob("chunk-*.npz"))) >= n,
                     what=f"{kept} chunks")
        os.killpg(run.proc.pid, signal.SIGKILL)
        run.proc.wait(10)
    assert not out.exists()
    rc, said, err = cli(*sixteen, "--checkpoint", ckpt, "--out", out).finish(60)
    assert rc == 0 and "read from the checkpoint" in said, said + err
    with np.load(tmp_path / "ref.npz") as want, np.load(out) as got:
        assert sorted(want.files) == sorted(got.files)
        assert all(np.array_equal(want[k], got[k]) for k in want.files)  # bit for bit
