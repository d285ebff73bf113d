"""Probes of other inputs: a video or a config file that is a device, a pipe or a folder is
named as such (not as a file that does not exist) and never read; a torn or garbage video warns
or is one line; a user's factory that fails is one line, one that loops stops on a signal; a
Dask scheduler that is not there is one line."""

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


FACTORIES = '''
def raises():
    raise RuntimeError("boom")


def forty_two():
    return 42


def recurses():
    return recurses()


def loops():
    import time
    print("looping", flush=True)
    while True:
        time.sleep(0.01)
'''


@pytest.mark.parametrize("ref,said", [
    ("um.py:raises", "the factory raised RuntimeError: boom"),
    ("um.py:forty_two", "the factory returned a int; expected a Diagram"),
    ("um.py:missing", "um.py has no 'missing'; its functions and classes: forty_two, loops"),
    ("um.py:recurses", "the factory raised RecursionError"),
    ("syntax.py:broken", "running syntax.py failed: SyntaxError"),
    ("none.py:x", "file none.py not found"),
])
def test_a_user_factory_that_fails_is_one_line(tmp_path, capsys, monkeypatch, ref, said):
    (tmp_path / "um.py").write_text(FACTORIES)
    (tmp_path / "syntax.py").write_text("def broken(:\n    pass\n")
    monkeypatch.chdir(tmp_path)
    code = main(["simulate", ref, "--t-end", "1", "--out", "r.csv"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and said in err, err
    assert "Traceback" not in err and not (tmp_path / "r.csv").exists()


@pytest.mark.timeout_s(60)
@pytest.mark.parametrize("sig,code", [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_user_factory_that_loops_stops_on_a_signal(tmp_path, cli, sig, code):
    import signal

    (tmp_path / "um.py").write_text(FACTORIES)
    c = cli("simulate", "um.py:loops", "--t-end", "1", "--out", "r.csv")
    line = c.proc.stdout.readline()  # the factory says it is looping
    assert line.strip() == "looping"
    c.signal(getattr(signal, sig))
    rc, _, err = c.finish(timeout=30)
    assert rc == code and "Traceback" not in err and len(err.strip().splitlines()) <= 1, err


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    pytest.importorskip("cv2")  # the synthetic video is written with OpenCV
    from cpgblocks.scenarios import ScenarioOptions
    from cpgblocks.vision.synthetic import SyntheticConfig, write_video

    folder = tmp_path_factory.mktemp("videos")
    video, _ = write_video("infinity", ScenarioOptions(duration=4.0, t_change=2.0),
                           folder / "clip.avi", SyntheticConfig(hidden_intervals=()))
    data = video.read_bytes()
    made = {"truncated": data[: len(data) // 2], "garbage": os.urandom(40_000),
            "header only": data[:4096]}
    for name, content in made.items():
        (folder / f"{name.replace(' ', '_')}.avi").write_bytes(content)
    return folder


@pytest.mark.timeout_s(60)
@pytest.mark.parametrize("kind", ["truncated", "garbage", "header only"])
def test_a_truncated_or_garbage_video_warns_or_is_one_line(videos, tmp_path, kind):
    video = videos / f"{kind.replace(' ', '_')}.avi"
    # a subprocess: OpenCV's own parser writes to the process's stderr, in bytes of the file
    res = subprocess.run([sys.executable, "-m", "cpgblocks.cli", "track", str(video), "--csv",
                          str(tmp_path / "t.csv")], env=cli_env(), capture_output=True,
                         timeout=50)
    err = res.stderr.decode("utf-8", "replace")
    assert "Traceback" not in err
    if kind == "truncated":
        assert res.returncode == 0 and "announced frames decoded (truncated or corrupt)" in err
        rows = (tmp_path / "t.csv").read_text().splitlines()
        assert 1 < len(rows) < 41  # the frames decoded, fewer than the 40 announced
    else:
        ours = [ln for ln in err.splitlines() if ln.startswith("cpgblocks")]
        assert res.returncode == 1 and len(ours) == 1, err
        assert f"video file '{video}' cannot be opened: corrupt, truncated" in ours[0]
