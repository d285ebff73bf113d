"""The native cache: libraries keyed by the generated C, the C keyed by what it comes from."""

from __future__ import annotations

import types

import pytest

import cpgblocks.native.build as native_build
import cpgblocks.native.simulate as native_simulate
from cpgblocks.controllers.reference import forced_rs_pair
from cpgblocks.lowering.c_compiler import find_compiler
from cpgblocks.lowering.digest import generator_digest
from cpgblocks.native import compiler_available, native_model
from cpgblocks.native.build import library_key

GENERATOR = '''"""A generator."""


def emit(x):
    """Print x."""
    return f"y = {x};"  # one statement
'''


def _module(tmp_path, version, text):
    path = tmp_path / version / "generator.py"
    path.parent.mkdir()
    path.write_text(text)
    module = types.ModuleType("generator")
    module.__file__ = str(path)
    return module


def test_generator_digest_ignores_docstrings_and_comments(tmp_path):
    base = generator_digest(_module(tmp_path, "a", GENERATOR))
    reworded = GENERATOR.replace("Print x.", "Emit one C statement.").replace(
        "# one statement", "# why: the printer's form")
    assert generator_digest(_module(tmp_path, "b", reworded)) == base
    changed = GENERATOR.replace('"y = {x};"', '"y = ({x});"')
    assert generator_digest(_module(tmp_path, "c", changed)) != base


def test_library_key_follows_the_generated_code_and_the_compiler():
    if not compiler_available():
        pytest.skip("no C compiler")
    cc = find_compiler()
    assert library_key("int x;", cc) == library_key("int x;", cc)
    assert library_key("int x;", cc) != library_key("int y;", cc)


def test_library_key_follows_the_lane_count(monkeypatch):
    # a library of eight-member lanes is never taken for one of four
    if not compiler_available():
        pytest.skip("no C compiler")
    cc = find_compiler()
    here, flags = library_key("int x;", cc), native_build.lane_flags(cc)
    for other in {("-DCPG_LANES=4",), ("-DCPG_LANES=8",), ()} - {flags}:
        monkeypatch.setattr(native_build, "lane_flags", lambda cc, f=other: f)
        assert library_key("int x;", cc) != here


@pytest.mark.skipif(not compiler_available(), reason="no C compiler")
def test_a_built_diagram_is_loaded_without_generating_again(tmp_path, monkeypatch):
    monkeypatch.setenv("CPGBLOCKS_CACHE", str(tmp_path))
    first = native_model(forced_rs_pair().compile())

    def no_generation(*args, **kwargs):
        raise AssertionError("the C was generated again")

    monkeypatch.setattr(native_simulate, "generate_c", no_generation)
    again = native_model(forced_rs_pair(sigma_s=3.0).compile())  # a new process would see this
    assert again.path == first.path


@pytest.mark.skipif(not compiler_available(), reason="no C compiler")
def test_single_runs_build_the_library_without_the_batch_kernels(tmp_path, monkeypatch):
    import numpy as np

    monkeypatch.setenv("CPGBLOCKS_CACHE", str(tmp_path))
    c = forced_rs_pair().compile()
    kw = dict(inputs={"F": lambda t: np.sin(2 * np.pi * 0.5 * t)}, backend="native")
    one = c.simulate(2.0, 1e-3, **kw)["E.V"]
    libraries = sorted((tmp_path / "native").glob("cpg-*/cpg.so"))
    assert len(libraries) == 1 and native_model(c, batch=False).lib.cpg_lanes() == 1
    tau = np.full(11, 0.35)  # lane groups, a pair and one alone: each as the single run
    batch = c.simulate(2.0, 1e-3, params={"E.tau_m": tau}, **kw)["E.V"]
    assert len(list((tmp_path / "native").glob("cpg-*/cpg.so"))) == 2
    assert native_model(c, batch=False).lib.cpg_lanes() >= 2  # the batch library serves both
    for i in range(len(tau)):
        np.testing.assert_array_equal(batch[:, i], one)
    assert library_key("int x;", find_compiler(), single=True) != library_key("int x;",
                                                                              find_compiler())
