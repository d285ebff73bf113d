"""Probes of other inputs: a video that is a device or a pipe is named as such, not as a file
that does not exist."""

from __future__ import annotations

import os

import pytest

from cpgblocks.cli import main

pytest.importorskip("cv2")


@pytest.mark.parametrize("kind", ["/dev/null", "/dev/zero", "fifo"])
def test_a_video_that_is_a_device_or_a_pipe(tmp_path, capsys, kind):
    path = kind
    if kind == "fifo":
        path = str(tmp_path / "pipe")
        os.mkfifo(path)
    assert main(["track", path]) == 1
    err = capsys.readouterr().err
    assert "is not a regular file" in err and "does not exist" not in err
    assert "Traceback" not in err
