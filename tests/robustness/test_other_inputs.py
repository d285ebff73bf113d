"""Probes of other inputs: a video or a config file that is a device, a pipe or a folder is
named as such (not as a file that does not exist) and never read; a Dask scheduler that is not
there is one line."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from probes import cli_env

from cpgblocks.cli import main


@pytest.mark.parametrize("kind", ["/dev/null", "/dev/zero", "fifo"])
def test_a_video_that_is_a_device_or_a_pipe(tmp_path, capsys, kind):
    pytest.importorskip("cv2")
    path = kind
    if kind == "fifo":
        path = str(tmp_path / "pipe")
        os.mkfifo(path)
    assert main(["track", path]) == 1
    err = capsys.readouterr().err
    assert "is not a regular file" in err and "does not exist" not in err
    assert "Traceback" not in err


@pytest.mark.timeout_s(20)  # the alarm also ends a read that would block on the pipe
@pytest.mark.parametrize("kind", ["/dev/zero", "/dev/urandom", "/dev/null", "fifo", "folder",
                                  "random bytes"])
def test_a_config_that_is_not_a_toml_file_is_one_line(tmp_path, capsys, kind):
    path = {"fifo": tmp_path / "pipe", "folder": tmp_path, "random bytes": tmp_path / "r.toml"
            }.get(kind, kind)
    if kind == "fifo":
        os.mkfifo(path)  # nobody writes: reading it would wait for ever
    if kind == "random bytes":
        path.write_bytes(bytes([0xE5]) + os.urandom(4000))
    code = main(["--config", str(path), "simulate", "user_lag:user_lag", "--t-end", "1",
                 "--out", str(tmp_path / "r.csv")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and str(path) in err, err
    said = {"folder": "is a folder", "random bytes": "is not UTF-8"}.get(
        kind, "is not a regular file")
    assert said in err and "not found" not in err and "Traceback" not in err, err


@pytest.mark.timeout_s(40)
@pytest.mark.parametrize("address,said", [
    ("tcp://127.0.0.1:1", "Timed out trying to connect to tcp://127.0.0.1:1"),
    ("garbage", "missing port number in address 'garbage'"),
])
def test_a_dask_scheduler_that_is_not_there_is_one_line(tmp_path, address, said):
    pytest.importorskip("distributed")
    # Dask's connect timeout (30 s by default) shortened through its own configuration
    env = cli_env(DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="2s")
    res = subprocess.run([sys.executable, "-m", "cpgblocks.cli", "sweep", "--model", "rs_pair",
                          "--param", "E.tau_m=0.3:0.4:2", "--t-end", "0.1", "--dt", "0.001",
                          "--no-progress", "--scheduler", address, "--out",
                          str(tmp_path / "s.npz")], env=env, capture_output=True, text=True,
                         timeout=30)
    err = res.stderr.strip()
    assert res.returncode == 1 and len(err.splitlines()) == 1 and said in err, err
    assert not (tmp_path / "s.npz").exists()
