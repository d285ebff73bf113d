"""``cpg_exp_v`` (``fmus/runtime/cpg_math.h``), the exp of the native path's single runs and SIMD
lanes: within 4 ulp of numpy's exp, and a value's bits independent of its place in the wave and
of the wave's length, so batch members equal their single runs to the bit."""

from __future__ import annotations

import ctypes
import subprocess

import numpy as np
import pytest

from cpgblocks.lowering.c_compiler import find_compiler, vector_exp_flags
from cpgblocks.native.build import FLAG_SETS, lane_flags
from cpgblocks.paths import FMUS_DIR

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")

_WRAPPER = r"""
#include "cpg_math.h"
void exp_v(const double *x, double *y, int n);
void exp_v(const double *x, double *y, int n) { cpg_exp_v(x, y, n); }
"""


@pytest.fixture(scope="module")
def exp_v(tmp_path_factory):
    """``cpg_exp_v`` built as the native libraries are (flags, lanes, libmvec)."""
    tmp = tmp_path_factory.mktemp("exp_v")
    cc = find_compiler()
    (tmp / "w.c").write_text(_WRAPPER)
    vec, libs = vector_exp_flags(cc)
    out = tmp / "w.so"
    subprocess.run([cc, "-shared", "-fPIC", *FLAG_SETS[0], *lane_flags(cc), *vec, "-I",
                    str(FMUS_DIR / "runtime"), "-o", str(out), str(tmp / "w.c"), "-lm",
                    *(f"-l{lib}" for lib in libs)], check=True, capture_output=True)
    fn = ctypes.CDLL(str(out)).exp_v
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]

    def call(x):
        x = np.ascontiguousarray(x, dtype=float)
        y = np.empty_like(x)
        fn(x.ctypes.data, y.ctypes.data, len(x))
        return y

    return call


def _sample(n: int) -> np.ndarray:
    rng = np.random.default_rng(17)
    return np.concatenate([rng.uniform(-40, 40, n // 2), rng.uniform(-700, 700, n // 4),
                           rng.uniform(-1e-6, 1e-6, n - n // 2 - n // 4)])


def test_exp_v_within_a_few_ulp(exp_v):
    x = _sample(40_000)
    got, want = exp_v(x), np.exp(x)
    ulp = np.abs(got - want) / np.spacing(want)
    assert ulp.max() <= 4.0
    edge = exp_v([800.0, -800.0, np.nan])
    assert edge[0] == np.inf and edge[1] == 0.0 and np.isnan(edge[2])


def test_exp_v_bits_do_not_depend_on_place_or_length(exp_v):
    # whole waves of 8 and 4 (the lane groups), short tails and lone values: the same bits
    x = _sample(8_192)
    whole = exp_v(x)
    for n in (1, 2, 3, 5, 12, 25):
        parts = np.concatenate([exp_v(x[i:i + n]) for i in range(0, len(x), n)])
        np.testing.assert_array_equal(parts, whole, err_msg=f"waves of {n}")
