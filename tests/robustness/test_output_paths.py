"""Probes of where results go: an ``--out`` that is a file, a result file and a run folder
reached through symbolic links (written where the link points, the link kept), and a parent
that is a file (one line naming it)."""

from __future__ import annotations

import json
import os

import pytest

from cpgblocks.cli import main
from cpgblocks.core.atomic import write_text
from cpgblocks.core.errors import WriteError
from cpgblocks.core.run_folder import MANIFEST, RunFolder


def test_a_result_file_through_a_link_updates_its_target(tmp_path):
    target = tmp_path / "real" / "r.txt"
    target.parent.mkdir()
    target.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(target)
    write_text(link, "new")
    assert link.is_symlink() and target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["link.txt", "r.txt", "real"]


def test_a_run_folder_through_a_link_updates_its_target(tmp_path):
    real = tmp_path / "real" / "frequency"
    real.mkdir(parents=True)
    (real / MANIFEST).write_text("{}")
    (real / "old.png").write_text("old")
    link = tmp_path / "frequency"
    link.symlink_to(real, target_is_directory=True)
    with RunFolder(link, "experiment frequency") as run:
        run.file("metrics.json").write_text("{}")
        run.commit()
    assert link.is_symlink() and os.path.realpath(link) == str(real)
    assert sorted(p.name for p in real.iterdir()) == sorted([MANIFEST, "metrics.json"])
    assert json.loads((real / MANIFEST).read_text())["command"] == "experiment frequency"
    assert not [p for p in tmp_path.rglob(".*")]  # no staging or parked link left


def test_a_parent_that_is_a_file_is_named(tmp_path):
    (tmp_path / "afile").write_text("x")
    with pytest.raises(WriteError, match=f"{tmp_path / 'afile'} is a file, not a folder"):
        write_text(tmp_path / "afile" / "fmi2" / "x.fmu", "y")


@pytest.mark.parametrize("args", [
    ["fmu", "build", "Gain", "--out"], ["ssp", "export", "SineSource", "--out"],
    ["experiment", "frequency", "--out"]])
def test_an_out_folder_that_is_a_file_is_a_usage_error(tmp_path, capsys, args):
    afile = tmp_path / "afile"
    afile.write_text("keep")
    assert main([*args, str(afile)]) == 2
    err = capsys.readouterr().err
    assert "is not a folder" in err and "Traceback" not in err and "Errno" not in err
    assert afile.read_text() == "keep"


def test_a_result_under_a_file_is_a_usage_error(tmp_path, capsys):
    (tmp_path / "afile").write_text("keep")
    code = main(["sweep", "--model", "rs_pair", "--param", "E.tau_m=0.3:0.4:2", "--t-end",
                 "0.1", "--dt", "0.001", "--out", str(tmp_path / "afile" / "s.npz")])
    err = capsys.readouterr().err
    assert code == 2 and "is a file, not a folder" in err
