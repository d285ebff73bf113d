"""Probes of FMUs and SSPs made by someone else: links, absolute and ``..`` entries, an entry of
1 GiB, components outside the archive, hostile XML (in the SSD and in the model description), a
missing or foreign binary, a torn archive, many variables, names that look like code. Each is
refused with one line naming the entry (or the limit and how to raise it), nothing is written
outside the target, nothing extracted is left behind, and nothing runs."""

from __future__ import annotations

import gc
import os
import shutil
import stat
import subprocess
import sys
import tempfile
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from probes import cli_env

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


# -- a hostile or broken FMU of another tool ------------------------------------------------

def _md(fmu: Path) -> str:
    with zipfile.ZipFile(fmu) as zf:
        return zf.read("modelDescription.xml").decode()


def _hostile_md(md: str, kind: str) -> str:
    """``md`` with an XML bomb: an external entity, a billion laughs (10⁹ ``a``), or 100,000
    nested elements, each where a reader that expands or recurses would meet it."""
    root = md.index("<fmiModelDescription")
    head, body = md[:root], md[root:]
    if kind == "deep":
        close = body.rindex("</fmiModelDescription>")
        return head + body[:close] + "<x>" * 100_000 + "</x>" * 100_000 + body[close:]
    entities = {"xxe": '<!ENTITY xxe SYSTEM "file:///etc/hostname">',
                "laughs": '<!ENTITY a "aaaaaaaaaa">' + "".join(
                    f'<!ENTITY {chr(98 + i)} "{("&" + chr(97 + i) + ";") * 10}">'
                    for i in range(8))}[kind]
    ref = {"xxe": "&xxe;", "laughs": "&i;"}[kind]
    body = body.replace('description="y = k·u."', f'description="{ref}"', 1)
    return f"{head}<!DOCTYPE fmiModelDescription [{entities}]>{body}"


# VmHWM is this process's own peak: ru_maxrss would carry the forking pytest's peak over exec
PEAK_RSS = textwrap.dedent("""
    import re, sys, time
    from cpgblocks.core.errors import FmuError
    from cpgblocks.cosim.fmu_unit import FmuUnit
    t0 = time.monotonic()
    try:
        FmuUnit(sys.argv[1], period=0.01)
        print("loaded")
    except FmuError as exc:
        print("refused", exc)
    status = open("/proc/self/status").read()
    print(time.monotonic() - t0, int(re.search(r"VmHWM:\\s+(\\d+) kB", status).group(1)) // 1024)
""")


@pytest.mark.timeout_s(60)
@pytest.mark.parametrize("kind", ["xxe", "laughs", "deep"])
def test_an_xml_bomb_in_a_model_description_is_refused_quickly(built, tmp_path, capsys, kind):
    (tmp_path / "d" / "fmi2").mkdir(parents=True)
    fmu = _with_entry(built[0], tmp_path / "d" / "fmi2" / "Gain.fmu", "", replace={
        "modelDescription.xml": _hostile_md(_md(built[0]), kind).encode()})
    # in a process of its own: its peak memory and time are the reader's
    res = subprocess.run([sys.executable, "-c", PEAK_RSS, str(fmu)], env=cli_env(),
                         capture_output=True, text=True, timeout=50)
    assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr
    said, numbers = res.stdout.strip().splitlines()
    seconds, peak_mib = float(numbers.split()[0]), int(numbers.split()[1])
    assert said.startswith("refused FMU unit: cannot read the model description"), said
    assert "\n" not in said and seconds < 10 and peak_mib < 400, (seconds, peak_mib)
    hostname = Path("/etc/hostname").read_text().strip() if kind == "xxe" else ""
    assert not hostname or hostname not in said  # the file was not read into the message
    assert main(["fmu", "check", "--out", str(tmp_path / "d"), "--t-end", "0.1"]) == 1
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "FAIL" in out and "0/1 FMUs passed" in out


@pytest.mark.timeout_s(60)
def test_an_fmu_with_many_extra_variables_still_runs(built, tmp_path):
    n = 20_000  # the probe's 200,000 took 5.7 s: the reader is linear, a tenth shows it
    md = _md(built[0])
    extra = "".join(f'<ScalarVariable name="extra{i}" valueReference="{100_000 + i}" '
                    f'causality="local" variability="continuous"><Real/></ScalarVariable>'
                    for i in range(n))
    md = md.replace("</ModelVariables>", extra + "</ModelVariables>", 1)
    fmu = _with_entry(built[0], tmp_path / "Gain.fmu", "",
                      replace={"modelDescription.xml": md.encode()})
    unit = FmuUnit(fmu, period=0.01)
    assert len(unit.variables) > n and [p.name for p in unit.outputs] == ["y"]
    params = {p.name: np.asarray(p.default) for p in unit.params}
    state = unit.initial_state(params, 1)
    try:
        unit.update(state, {"u": np.array([[2.0]])}, 0.0, params)
        k = float(params["k"]) if "k" in params else float(unit.params[-1].default)
        assert state.y[0, 0] == pytest.approx(k * 2.0)  # y = k·u
    finally:
        state.close()


def _without(src: Path, dst: Path, drop: str, add: dict[str, bytes] | None = None) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if not info.filename.startswith(drop):
                zout.writestr(info, zin.read(info))
        for name, data in (add or {}).items():
            zout.writestr(name, data)
    return dst


@pytest.mark.timeout_s(60)
@pytest.mark.parametrize("kind,said", [
    ("no binary", "linux64"), ("win64 only", "linux64"), ("random bytes", "invalid ELF header"),
])
def test_an_fmu_without_a_usable_binary_is_one_line(built, tmp_path, tmpdir_watch, capsys, kind,
                                                    said):
    so = "binaries/linux64/Gain.so"
    with zipfile.ZipFile(built[0]) as zf:
        size = zf.getinfo(so).file_size
    add = {"no binary": {}, "win64 only": {"binaries/win64/Gain.dll": os.urandom(size)},
           "random bytes": {so: os.urandom(size)}}[kind]
    fmu = _without(built[0], tmp_path / "Gain.fmu", "binaries/", add)
    unit, cwd = FmuUnit(fmu, period=0.01), os.getcwd()
    with pytest.raises(FmuError) as e:
        unit.initial_state({p.name: np.asarray(p.default) for p in unit.params}, 1)
    msg = str(e.value)
    assert msg.startswith("FMU unit Gain") and said in msg and "\n" not in msg, msg
    assert os.getcwd() == cwd  # fmpy's failed load does not leave the process in the FMU
    del unit, e  # the traceback holds the unit, whose collection removes its extraction
    gc.collect()
    assert list(tmpdir_watch.iterdir()) == []
    good = FmuUnit(built[0], period=0.01)  # and the next FMU loads
    params = {p.name: np.asarray(p.default) for p in good.params}
    good.initial_state(params, 1).close()
    (tmp_path / "d" / "fmi2").mkdir(parents=True)
    shutil.copyfile(fmu, tmp_path / "d" / "fmi2" / "Gain.fmu")
    assert main(["fmu", "check", "--out", str(tmp_path / "d"), "--t-end", "0.1"]) == 1
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "0/1 FMUs passed" in out and os.getcwd() == cwd


@pytest.mark.timeout_s(60)
@pytest.mark.parametrize("kind", ["truncated", "not a zip"])
def test_a_truncated_or_non_zip_fmu_is_one_line(built, tmp_path, tmpdir_watch, capsys, kind):
    (tmp_path / "d" / "fmi2").mkdir(parents=True)
    fmu = tmp_path / "d" / "fmi2" / "Gain.fmu"
    data = built[0].read_bytes()
    fmu.write_bytes(data[: len(data) // 2] if kind == "truncated" else b"PK not a zip" * 100)
    with pytest.raises(FmuError, match="cannot read the model description"):
        FmuUnit(fmu, period=0.01)
    with pytest.raises(archive.ArchiveError) as e:
        archive.extract(fmu)
    assert str(fmu) in str(e.value) and "\n" not in str(e.value)
    assert main(["fmu", "check", "--out", str(tmp_path / "d"), "--t-end", "0.1"]) == 1
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "FAIL" in out and "0/1 FMUs passed" in out
    assert list(tmpdir_watch.iterdir()) == []


def test_an_ssd_connector_named_like_code_runs_nothing(built, tmp_path, capsys):
    marker = tmp_path / "ran"
    name = f"cmd\"); __import__('os').system('touch {marker}'); (\""
    quoted = name.replace("&", "&amp;").replace('"', "&quot;")
    text = _ssd(built[1]).replace('<ssd:Connector name="y" kind="output">',
                                  f'<ssd:Connector name="{quoted}" kind="output">', 1)
    text = text.replace('endConnector="y"', f'endConnector="{quoted}"')
    ssp = _with_entry(built[1], tmp_path / "c.ssp", "",
                      replace={"SystemStructure.ssd": text.encode()})
    try:
        d = import_ssp(ssp)
    except FmuError as exc:  # refusing the name is as clear as taking it
        assert "\n" not in str(exc)
    else:
        assert [p.name for p in d.outputs] == [name]
        res = d.compile(dt=0.05).simulate(0.2, 0.05)
        assert np.all(np.isfinite(res[name]))
    code = main(["ssp", "import", str(ssp), "--simulate", "0.2"])
    assert code in (0, 1, 2) and "Traceback" not in capsys.readouterr().err
    assert not marker.exists()


@pytest.mark.parametrize("kind", ["truncated", "no SSD"])
def test_a_truncated_ssp_or_one_without_an_ssd_is_one_line(built, tmp_path, tmpdir_watch, capsys,
                                                           kind):
    ssp = tmp_path / "t.ssp"
    if kind == "truncated":
        data = built[1].read_bytes()
        ssp.write_bytes(data[: len(data) // 2])
    else:
        _without(built[1], ssp, "SystemStructure.ssd")
    with pytest.raises(FmuError) as e:
        import_ssp(ssp)
    assert str(ssp) in str(e.value) and "\n" not in str(e.value)
    assert main(["ssp", "import", str(ssp)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert list(tmpdir_watch.iterdir()) == []
