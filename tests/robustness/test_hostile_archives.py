"""Probes of FMUs and SSPs made by someone else: links, absolute and ``..`` entries, an entry of
1 GiB, components outside the archive, hostile XML. Each is refused with one line naming the
entry (or the limit and how to raise it), nothing is written outside the target, and nothing
extracted is left behind."""

from __future__ import annotations

import shutil
import stat
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cpgblocks.cli import main
from cpgblocks.core import archive
from cpgblocks.core.errors import FmuError
from cpgblocks.cosim.fmu_unit import FmuUnit
from cpgblocks.cosim.ssp_import import import_ssp, validate_ssp
from cpgblocks.lowering.c_compiler import find_compiler

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("built")
    assert main(["fmu", "build", "Gain", "--fmi", "2", "--out", str(out)]) == 0
    assert main(["ssp", "export", "SineSource", "--out", str(out), "--step", "0.05"]) == 0
    return out / "fmi2" / "Gain.fmu", out / "SineSource.ssp"


@pytest.fixture
def tmpdir_watch(tmp_path, monkeypatch):
    """``$TMPDIR`` as an empty folder of this test: what is left in it is a leak."""
    folder = tmp_path / "TMPDIR"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def _with_entry(src: Path, dst: Path, name: str, data: bytes = b"x", link: bool = False,
                replace: dict[str, bytes] | None = None) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            zout.writestr(info, (replace or {}).get(info.filename, zin.read(info)))
        if name:
            info = zipfile.ZipInfo(name)
            if link:
                info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zout.writestr(info, data)
    return dst


HOSTILE = {
    "absolute": ("/abs/x.txt", b"x", False, "absolute path"),
    "dotdot": ("../../x.txt", b"x", False, "outside the archive"),
    "symlink": ("linkdir", b"/tmp", True, "link"),
}


@pytest.mark.parametrize("kind", HOSTILE)
def test_a_hostile_fmu_is_refused_by_the_unit_and_leaves_nothing(built, tmp_path, tmpdir_watch,
                                                                 kind):
    name, data, link, why = HOSTILE[kind]
    fmu = _with_entry(built[0], tmp_path / "Gain.fmu", name, data, link)
    with pytest.raises(FmuError, match=why):
        FmuUnit(fmu, period=0.01).unzip_dir()
    assert list(tmpdir_watch.iterdir()) == [] and not Path("/abs/x.txt").exists()


@pytest.mark.parametrize("kind", HOSTILE)
def test_a_hostile_fmu_in_fmu_check_is_one_row(built, tmp_path, tmpdir_watch, capsys, kind):
    name, data, link, why = HOSTILE[kind]
    (tmp_path / "d" / "fmi2").mkdir(parents=True)
    _with_entry(built[0], tmp_path / "d" / "fmi2" / "Gain.fmu", name, data, link)
    assert main(["fmu", "check", "--out", str(tmp_path / "d"), "--t-end", "0.1"]) == 1
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "FAIL" in out and "0/1 FMUs passed" in out
    assert list(tmpdir_watch.iterdir()) == []


def test_a_huge_entry_is_refused_before_anything_is_written(built, tmp_path, tmpdir_watch):
    fmu = tmp_path / "big.fmu"
    shutil.copyfile(built[0], fmu)
    with zipfile.ZipFile(fmu, "a", zipfile.ZIP_DEFLATED) as zf, \
            zf.open("resources/big.bin", "w", force_zip64=True) as f:
        block = bytes(1 << 20)
        for _ in range(1024):  # 1 GiB of zeros, about 1 MB compressed
            f.write(block)
    assert fmu.stat().st_size < 5 * 2 ** 20
    with pytest.raises(archive.ArchiveError, match=archive.MAX_BYTES_ENV):
        archive.extract(fmu)
    assert list(tmpdir_watch.iterdir()) == []


def test_the_limits_are_named_and_overridable(built, tmp_path, tmpdir_watch, monkeypatch):
    monkeypatch.setenv(archive.MAX_ENTRIES_ENV, "3")
    with pytest.raises(archive.ArchiveError, match=f"more than 3; set {archive.MAX_ENTRIES_ENV}"):
        archive.extract(built[0])
    monkeypatch.setenv(archive.MAX_ENTRIES_ENV, "100000")
    folder = archive.extract(built[0])
    assert (folder / "modelDescription.xml").is_file()
    shutil.rmtree(folder)


def test_an_archive_lying_about_its_sizes_is_stopped_at_the_limit(tmp_path, tmpdir_watch):
    src = tmp_path / "lie.zip"
    with zipfile.ZipFile(src, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("a.bin", bytes(4 << 20))
    # the central directory says 10 bytes; the member inflates to 4 MiB
    data = bytearray(src.read_bytes())
    cd = data.rfind(b"PK\x01\x02")
    data[cd + 24:cd + 28] = (10).to_bytes(4, "little")
    src.write_bytes(bytes(data))
    with pytest.raises(archive.ArchiveError):
        archive.extract(src, max_bytes=1 << 20)
    assert list(tmpdir_watch.iterdir()) == []


def test_a_full_disk_while_extracting_leaves_nothing(built, tmp_path, tmpdir_watch,
                                                      monkeypatch):
    real = archive._copy  # the fault injected where bytes are written
    calls = []

    def fail_second(*args):
        calls.append(1)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(*args)

    monkeypatch.setattr(archive, "_copy", fail_second)
    with pytest.raises(archive.ArchiveError, match="No space left.*nothing of it was kept"):
        archive.extract(built[0])
    assert list(tmpdir_watch.iterdir()) == []


# -- SSP ------------------------------------------------------------------------------------

def _ssd(path: Path) -> str:
    with zipfile.ZipFile(path) as zf:
        return zf.read("SystemStructure.ssd").decode()


@pytest.mark.parametrize("kind", HOSTILE)
def test_a_hostile_ssp_entry_is_refused_and_leaves_nothing(built, tmp_path, tmpdir_watch, kind):
    name, data, link, why = HOSTILE[kind]
    ssp = _with_entry(built[1], tmp_path / "h.ssp", name, data, link)
    with pytest.raises(FmuError, match=why):
        import_ssp(ssp)
    assert list(tmpdir_watch.iterdir()) == []


@pytest.mark.parametrize("source", ["/abs/outside.fmu", "../../outside.fmu", "missing.fmu"])
def test_an_ssp_component_outside_the_archive_is_refused(built, tmp_path, tmpdir_watch, capsys,
                                                         source):
    outside = tmp_path / "outside.fmu"
    shutil.copyfile(built[0], outside)
    text = _ssd(built[1])
    start = text.index('source="') + len('source="')
    old = text[start:text.index('"', start)]
    ssp = _with_entry(built[1], tmp_path / "s.ssp", "",
                      replace={"SystemStructure.ssd": text.replace(old, source).encode()})
    assert source == "missing.fmu" or any("outside the archive" in p
                                          for p in validate_ssp(ssp))
    with pytest.raises(FmuError, match="component"):
        import_ssp(ssp, validate=False)
    assert list(tmpdir_watch.iterdir()) == []
    code = main(["ssp", "import", str(ssp), "--simulate", "0.1"])
    assert code in (1, 2) and "Traceback" not in capsys.readouterr().err


XML_BOMBS = {
    "xxe": '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY xxe SYSTEM "file:///etc/hostname">]>'
           '<r>&xxe;</r>',
    "laughs": '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">'
              + "".join(f'<!ENTITY {chr(98 + i)} "{("&" + chr(97 + i) + ";") * 10}">'
                        for i in range(8)) + "]><r>&i;</r>",
    "deep": "<r>" * 100_000 + "</r>" * 100_000,
}


@pytest.mark.parametrize("kind", XML_BOMBS)
def test_hostile_ssd_xml_is_an_fmu_error_without_validation(built, tmp_path, tmpdir_watch,
                                                            kind):
    ssp = _with_entry(built[1], tmp_path / "x.ssp", "",
                      replace={"SystemStructure.ssd": XML_BOMBS[kind].encode()})
    with pytest.raises(FmuError):
        import_ssp(ssp, validate=False)
    assert validate_ssp(ssp)  # and the validation names a problem
    assert list(tmpdir_watch.iterdir()) == []


def test_a_failed_ssp_import_leaves_no_folder(built, tmp_path, tmpdir_watch):
    text = _ssd(built[1]).replace('<ssd:Connection ', '<ssd:Connection bogus="1" ', 1)
    broken = text.replace("<ssd:Elements>", '<ssd:Elements><ssd:SignalDictionaryReference/>', 1)
    ssp = _with_entry(built[1], tmp_path / "f.ssp", "",
                      replace={"SystemStructure.ssd": broken.encode()})
    with pytest.raises(FmuError):
        import_ssp(ssp, validate=False)
    assert list(tmpdir_watch.iterdir()) == []


def test_a_good_archive_still_imports(built, tmpdir_watch):
    d = import_ssp(built[1])
    res = d.compile(dt=0.05).simulate(0.5, 0.05)
    assert np.all(np.isfinite(res["y"]))
