"""The FMU build's object cache and the parallel catalog build."""

import zipfile

import fmpy
import numpy as np
import pytest

from cpgblocks.fmi import build, export
from cpgblocks.fmi.export import export_catalog


def _objects(cache):
    return sorted(p.parent.name.split("-")[0] for p in (cache / "objects").glob("*/*.o"))


def test_runtime_objects_are_shared_and_fmus_run(tmp_path):
    cache = tmp_path / "cache"
    built = export_catalog(["Gain", "Sum"], (2, 3), tmp_path / "out", cache_dir=cache, jobs=2)
    assert sorted(built) == [("Gain", 2), ("Gain", 3), ("Sum", 2), ("Sum", 3)]
    # per model one model.c and one model_info.c object for both FMI versions (same
    # config.h); the runtime reads no config.h: one instance.c object for all, one
    # fmiNFunctions.c per version
    assert _objects(cache) == sorted(["fmi2Functions.c", "fmi3Functions.c", "instance.c"]
                                     + ["model.c", "model_info.c"] * 2)
    for (_name, v), path in built.items():
        with zipfile.ZipFile(path) as zf:
            assert any(n.startswith("binaries/") and n.endswith(".so") for n in zf.namelist())
        assert path.parent.name == f"fmi{v}"
    # an FMU linked from cached objects only (the packed FMUs dropped from the cache) behaves
    for fmu in [*cache.glob("*/*.fmu"), *cache.glob("catalog/*/*.fmu")]:
        fmu.unlink()
    before = {p: p.stat().st_mtime_ns for p in (cache / "objects").glob("*/*.o")}
    fresh = export_catalog(["Gain"], (3,), tmp_path / "again", cache_dir=cache, jobs=1)
    assert {p: p.stat().st_mtime_ns for p in (cache / "objects").glob("*/*.o")} == before
    sig = np.array([(0.0, 2.0), (1.0, 2.0)], dtype=[("time", float), ("u", float)])
    res = fmpy.simulate_fmu(str(fresh[("Gain", 3)]), stop_time=1.0, input=sig,
                            output=["y"], start_values={"Gain.k": 3.0})
    np.testing.assert_allclose(res["y"], 6.0)


def test_a_catalog_fmu_built_from_the_same_files_is_copied_without_compiling(tmp_path,
                                                                              monkeypatch):
    cache = tmp_path / "cache"
    first = export_catalog(["Gain"], (2, 3), tmp_path / "a", cache_dir=cache, jobs=1)

    def no_spec(*args, **kwargs):
        raise AssertionError("the diagram was compiled")

    monkeypatch.setattr(export, "diagram_spec", no_spec)
    again = export_catalog(["Gain"], (2, 3), tmp_path / "b", cache_dir=cache, jobs=1)
    for key, path in again.items():
        assert path.read_bytes() == first[key].read_bytes()
    # without the kept copy the build needs the diagram again
    for kept in cache.glob("catalog/*/*.fmu"):
        kept.unlink()
    with pytest.raises(AssertionError, match="compiled"):
        export_catalog(["Gain"], (3,), tmp_path / "c", cache_dir=cache, jobs=1)


def test_the_prebuilt_key_follows_every_byte_of_the_files(tmp_path, monkeypatch):
    src = tmp_path / "module.py"
    monkeypatch.setattr(build, "_files", lambda: [src])
    keys = []
    for text in ("x = 1\n", "x = 1  # a comment\n", "x = 1\n"):
        src.write_text(text)
        build.source_digest.cache_clear()
        keys.append(build.prebuilt_path(tmp_path, "Gain", 3, 1e-3))
    build.source_digest.cache_clear()
    assert keys[0] != keys[1] and keys[0] == keys[2]
    assert build.prebuilt_path(tmp_path, "Gain", 3, 1e-3) != \
        build.prebuilt_path(tmp_path, "Gain", 3, 5e-4) != \
        build.prebuilt_path(tmp_path, "Gain", 2, 5e-4)
