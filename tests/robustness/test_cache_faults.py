"""Probes of the build caches: every entry is checked before use, and a damaged, foreign or
unloadable one is removed, named on one INFO line and rebuilt; a killed build's temporary
folder is removed by the next build.

The native runs are subprocesses (a torn library loaded in-process could kill the test run)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from probes import cli_env

from cpgblocks.lowering.c_compiler import find_compiler

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


def simulate(cache: Path, out: Path, tau: float = 0.3, model: str = "user_lag:user_lag"
             ) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cpgblocks.cli", "-v", "simulate", model,
         "--set", f"tau={tau}", "--t-end", "1", "--dt", "0.01", "--input", "u=1",
         "--backend", "native", "--out", str(out)],
        env=cli_env(CPGBLOCKS_CACHE=str(cache)), capture_output=True, text=True, timeout=300)


def library(cache: Path) -> Path:
    (so,) = (cache / "native").glob("cpg-*/cpg.so")
    return so


def y_end(out: Path) -> float:
    return float(out.read_text().splitlines()[-1].split(",")[1])


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    out = cache / "ref.csv"
    res = simulate(cache, out)
    assert res.returncode == 0, res.stderr
    # closed form of the lag's step response y = 1 - exp(-t/tau), up to RK4's error
    assert abs(y_end(out) - (1 - 2.718281828459045 ** (-1 / 0.3))) < 1e-8
    return cache, out.read_bytes(), library(cache).read_bytes()


def _fresh(tmp_path, built) -> Path:
    cache, _, _ = built
    copy = tmp_path / "cache"
    subprocess.run(["cp", "-a", str(cache), str(copy)], check=True)
    return copy


DAMAGE = {
    # fractions of the file, not byte counts: the library's size depends on the model and compiler
    "truncated to 40 %": lambda p: p.write_bytes(p.read_bytes()[:p.stat().st_size * 2 // 5]),
    "truncated to 80 %": lambda p: p.write_bytes(p.read_bytes()[:p.stat().st_size * 4 // 5]),
    "zero length": lambda p: p.write_bytes(b""),
    "random bytes": lambda p: p.write_bytes(os.urandom(p.stat().st_size)),
}


@needs_cc
@pytest.mark.parametrize("how", DAMAGE)
def test_a_damaged_native_library_is_rebuilt(tmp_path, built, how):
    cache = _fresh(tmp_path, built)
    so = library(cache)
    DAMAGE[how](so)
    out = tmp_path / "r.csv"
    res = simulate(cache, out)
    assert res.returncode == 0, res.stderr
    assert out.read_bytes() == built[1]
    assert f"cache: removed {so}" in res.stderr
    again = simulate(cache, out)  # rebuilt once, then used as it is
    assert "cache: removed" not in again.stderr and "native: built" not in again.stderr


@needs_cc
@pytest.mark.parametrize("model", ["user_lag:user_decay", "user_lag:user_pair"],
                         ids=["same sizes", "other sizes"])
def test_another_models_library_under_this_key_is_not_loaded(tmp_path, built, model):
    cache = _fresh(tmp_path, built)
    other = tmp_path / "other"
    assert simulate(other, tmp_path / "o.csv", model=model).returncode == 0
    so = library(cache)
    so.write_bytes(library(other).read_bytes())  # other numbers (and maybe other sizes)
    (so.parent / "entry.json").write_text((library(other).parent / "entry.json").read_text())
    out = tmp_path / "r.csv"
    res = simulate(cache, out)
    assert res.returncode == 0 and out.read_bytes() == built[1], res.stderr
    assert "cache: removed" in res.stderr
    again = simulate(cache, out)  # rebuilt once, then used as it is
    assert again.returncode == 0 and out.read_bytes() == built[1], again.stderr
    assert "cache: removed" not in again.stderr and "native: built" not in again.stderr


@needs_cc
@pytest.mark.timeout_s(90)
def test_processes_compiling_one_model_into_an_empty_cache_agree(tmp_path, built):
    cache = tmp_path / "cache"  # empty: three processes compile the same library at once
    outs = [tmp_path / f"r{i}.csv" for i in range(3)]
    procs = [subprocess.Popen(
        [sys.executable, "-m", "cpgblocks.cli", "simulate", "user_lag:user_lag",
         "--set", "tau=0.3", "--t-end", "1", "--dt", "0.01", "--input", "u=1",
         "--backend", "native", "--out", str(out)],
        env=cli_env(CPGBLOCKS_CACHE=str(cache)), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True) for out in outs]
    for p in procs:
        _, err = p.communicate(timeout=60)
        assert p.returncode == 0 and "Traceback" not in err, err
    assert all(out.read_bytes() == built[1] for out in outs)  # built[1]: the closed form
    assert len(list((cache / "native").glob("cpg-*/cpg.so"))) == 1
    assert not [p for p in (cache / "native").iterdir() if "native-" in p.name
                or p.name.startswith(".")]


@needs_cc
@pytest.mark.timeout_s(60)
def test_threads_building_one_library_publish_one_valid_entry(tmp_path, monkeypatch):
    import threading

    from cpgblocks.lowering.c_compiler import find_compiler as cc_of
    from cpgblocks.native import build

    cc = cc_of()
    for round_ in range(4):
        monkeypatch.setenv("CPGBLOCKS_CACHE", str(tmp_path / f"cache{round_}"))
        text = f"int cpg_probe_{round_}(void) {{ return {round_}; }}\n"
        key = build.library_key(text, cc)
        paths, errors = [], []

        def one(text, key, paths, errors):
            try:
                paths.append(build.build_library(text, key, cc))
            except Exception as exc:  # reported below, with the thread's error
                errors.append(exc)

        threads = [threading.Thread(target=one, args=(text, key, paths, errors))
                   for _ in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(50)
        assert not errors and len(paths) == 3 and len(set(paths)) == 1, errors
        assert build.cached_library(key) == paths[0]  # size, hash and embedded key check
        folder = tmp_path / f"cache{round_}" / "native"
        assert [p.name for p in folder.iterdir()] == [paths[0].parent.name]


@needs_cc
def test_truncated_generated_c_is_regenerated(tmp_path, built):
    cache = _fresh(tmp_path, built)
    (src,) = (cache / "native").glob("src-*/src.c")
    src.write_text(src.read_text()[:300])
    for so in (cache / "native").glob("cpg-*"):
        subprocess.run(["rm", "-r", str(so)], check=True)
    out = tmp_path / "r.csv"
    res = simulate(cache, out)
    assert res.returncode == 0 and out.read_bytes() == built[1], res.stderr
    assert f"cache: removed {src}" in res.stderr


@needs_cc
def test_a_killed_builds_folder_is_removed_by_the_next_build(tmp_path, built):
    cache = _fresh(tmp_path, built)
    dead = subprocess.Popen(["true"])
    dead.wait()
    stale = cache / "native" / f"cpg-native-{dead.pid}-abcd1234"
    stale.mkdir()
    (stale / "model.c").write_text("int x;")
    alive = cache / "native" / f"cpg-native-{os.getpid()}-abcd1234"
    alive.mkdir()
    for so in (cache / "native").glob("cpg-*/cpg.so"):
        subprocess.run(["rm", "-r", str(so.parent)], check=True)
    res = simulate(cache, tmp_path / "r.csv")
    assert res.returncode == 0, res.stderr
    assert not stale.exists() and alive.exists()  # a live owner's folder is left alone


# -- the FMU build's caches (catalog FMUs, packed FMUs, objects, specs) ---------------------

def _catalog_build(cache: Path, out: Path) -> Path:
    from cpgblocks.fmi.export import export_catalog

    return export_catalog(["Gain"], (2,), out, cache_dir=cache, jobs=1)[("Gain", 2)]


def _valid_fmu(path: Path) -> None:
    import zipfile

    from cpgblocks.fmi.check import validate

    with zipfile.ZipFile(path) as zf:
        assert zf.testzip() is None
    assert validate(path) == []


@needs_cc
def test_a_truncated_catalog_fmu_is_rebuilt_not_copied(tmp_path, caplog):
    cache = tmp_path / "cache"
    first = _catalog_build(cache, tmp_path / "a")
    (kept,) = (cache / "catalog").glob("*/*.fmu")
    kept.write_bytes(kept.read_bytes()[: kept.stat().st_size // 2])
    for packed in cache.glob("Gain-*/*.fmu"):  # the content cache too
        packed.write_bytes(packed.read_bytes()[:1000])
    with caplog.at_level("INFO"):
        again = _catalog_build(cache, tmp_path / "b")
    _valid_fmu(again)
    assert again.stat().st_size > 0 and first.stat().st_size > 0
    assert f"cache: removed {kept}" in caplog.text


@needs_cc
def test_a_truncated_cached_object_is_recompiled(tmp_path, caplog):
    cache = tmp_path / "cache"
    _catalog_build(cache, tmp_path / "a")
    (obj,) = (cache / "objects").glob("model.c-*/*.o")
    obj.write_bytes(obj.read_bytes()[:200])
    for fmu in [*cache.glob("*/*.fmu"), *cache.glob("catalog/*/*.fmu")]:
        fmu.unlink()
    with caplog.at_level("INFO"):
        _valid_fmu(_catalog_build(cache, tmp_path / "b"))
    assert f"cache: removed {obj}" in caplog.text


class _Planted:
    """A pickle that would run a command when loaded."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.mark.parametrize("content", ["random", "a list", "a pickle"])
def test_a_damaged_or_planted_spec_is_regenerated_and_runs_nothing(tmp_path, content):
    import json
    import pickle

    from cpgblocks.fmi.catalog import entry
    from cpgblocks.fmi.export import diagram_spec

    cache, marker = tmp_path / "cache", tmp_path / "ran"
    e = entry("Gain")
    good = diagram_spec(e.make(), "Gain", e.step, cache_dir=cache)
    (payload,) = cache.glob("spec-Gain-*/spec-Gain.json")
    data = {"random": os.urandom(200), "a list": json.dumps([1, 2]).encode(),
            "a pickle": pickle.dumps(_Planted(marker))}[content]
    payload.write_bytes(data)
    # the cache's former format beside it, as a planted file would be
    (cache / f"{payload.parent.name}.pickle").write_bytes(pickle.dumps(_Planted(marker)))
    again = diagram_spec(e.make(), "Gain", e.step, cache_dir=cache)
    assert repr(again) == repr(good) and not marker.exists()
    # a valid entry of the wrong type: its hash recorded as if it had been written so
    payload.write_bytes(json.dumps([1, 2]).encode())
    meta = payload.parent / "entry.json"
    import hashlib
    m = json.loads(meta.read_text())
    m.update(size=payload.stat().st_size, sha256=hashlib.sha256(payload.read_bytes()).hexdigest())
    meta.write_text(json.dumps(m))
    assert repr(diagram_spec(e.make(), "Gain", e.step, cache_dir=cache)) == repr(good)


#: An assembler that sleeps when it assembles a C file's object (``-o NAME.c.o``), so that a
#: kill lands while gcc's own temporaries (cc1's ``ccXXXXXX.s``) exist; else the real one.
SLOW_AS = """#!/bin/sh
case "$*" in *.c.o*) touch "$MARK"; sleep 120;; esac
exec {real} "$@"
"""


@needs_cc
@pytest.mark.timeout_s(150)
def test_a_killed_fmu_build_leaves_no_compiler_temporaries(tmp_path):
    import shutil
    import signal
    import time
    import uuid

    from probes import alive

    from cpgblocks.fmi.build import BUILD_PREFIX, DEFAULT_CACHE
    real = shutil.which("as")
    probe = subprocess.run(["gcc", "-print-prog-name=as"], capture_output=True, text=True)
    if real is None or probe.stdout.strip() != "as":
        pytest.skip("gcc does not take its assembler from PATH here")
    bindir, tmpdir, mark = tmp_path / "bin", tmp_path / "TMPDIR", tmp_path / "assembling"
    bindir.mkdir()
    tmpdir.mkdir()
    (bindir / "as").write_text(SLOW_AS.format(real=real))
    (bindir / "as").chmod(0o755)
    name = f"Killed{uuid.uuid4().hex[:12]}"  # its own config.h: nothing comes from the cache
    args = [sys.executable, "-m", "cpgblocks.cli", "fmu", "build", "--model",
            "user_lag:user_lag", "--name", name, "--fmi", "2", "--out", str(tmp_path / "out")]
    env = cli_env(TMPDIR=str(tmpdir))
    proc = subprocess.Popen(args, env=dict(env, PATH=f"{bindir}:{env['PATH']}", MARK=str(mark)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not mark.exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the build never reached the assembler"
            time.sleep(0.02)
        owned = list(Path(DEFAULT_CACHE).glob(f"{BUILD_PREFIX}-{proc.pid}-*"))
        # gcc's temporaries are in the build's folder, none in $TMPDIR
        assert len(owned) == 1 and list(owned[0].glob("tmp/cc*")), owned
        assert list(tmpdir.iterdir()) == []
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    assert owned[0].is_dir()  # a kill runs no clean-up: the folder stays
    try:
        res = subprocess.run(args, env=env, capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        assert (tmp_path / "out" / "fmi2" / f"{name}.fmu").stat().st_size > 0
        assert not alive(proc.pid) and not owned[0].exists()
        assert not list(Path(DEFAULT_CACHE).glob(f"{BUILD_PREFIX}-{proc.pid}-*"))
        assert list(tmpdir.iterdir()) == []
    finally:
        for entry in Path(DEFAULT_CACHE).glob(f"{name}-fmi2-*"):
            shutil.rmtree(entry)
