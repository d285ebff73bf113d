"""The shared C emitter (``cpgblocks.lowering.c_emitter``) in both back ends' styles, on a body
written here: where each style places its statements and temporaries, and the compiled C
against the same formulas evaluated with Python's ``math``."""

from __future__ import annotations

import ctypes
import math
import subprocess

import numpy as np
import pytest
import sympy as sp

from cpgblocks.core.functions import fmax2
from cpgblocks.fmi.codegen_c import FMU_STYLE
from cpgblocks.lowering.c_compiler import find_compiler, vector_exp_flags
from cpgblocks.lowering.c_emitter import Assign, emit_body, invariants
from cpgblocks.lowering.c_printer import CPrinter, c_lines
from cpgblocks.lowering.hoisting import ParameterHoist
from cpgblocks.lowering.statements import ExpArrays, ExpWave, Statement
from cpgblocks.native.codegen import NATIVE_STYLE
from cpgblocks.paths import FMUS_DIR

X, Y, K = sp.symbols("x y k", real=True)
A, B = sp.symbols("a b", real=True)
#: a = e^(−kx), b = tanh(a y) + max(a, y); two outputs reading both, one a second exp wave
ASSIGNED = [(A, sp.exp(-K * X)), (B, sp.tanh(A * Y) + fmax2(A, Y))]
OUTPUTS = [1 / (1 + sp.exp(-B)) + A * B, sp.exp(A) - sp.exp(-K * X) * Y]


def reference(x: float, y: float, k: float) -> list[float]:
    a = math.exp(-k * x)
    b = math.tanh(a * y) + max(a, y)
    return [1 / (1 + math.exp(-b)) + a * b, math.exp(a) - math.exp(-k * x) * y]


def fmu_body():
    assigns = [Assign(f"s{i}", e, sym, f"c{i}") for i, (sym, e) in enumerate(ASSIGNED)]
    assigns += [Assign(f"out[{j}]", e, tag=f"o{j}") for j, e in enumerate(OUTPUTS)]
    hoist = ParameterHoist({K}, prefix="_k", constants=False)
    return emit_body(assigns, FMU_STYLE, hoist=hoist), hoist


def native_body():
    # as the native loop's: expressions expanded and written over their C locations
    expanded = {}
    for sym, e in ASSIGNED:
        expanded[sym] = e.xreplace(expanded)
    loc = {X: sp.Symbol("in[0]", real=True), Y: sp.Symbol("in[1]", real=True),
           K: sp.Symbol("in[2]", real=True)}
    finals = [Assign(f"out[{j}]", e.xreplace(expanded).xreplace(loc))
              for j, e in enumerate(OUTPUTS)]
    return emit_body(finals, NATIVE_STYLE, "0")


def kinds(items) -> list[str]:
    return [type(it).__name__ if not isinstance(it, Statement) else it.target for it in items]


def test_fmu_style_places_each_statement_after_the_wave_it_needs():
    body, hoist = fmu_body()
    order = kinds(body.items)
    assert order[0] == "ExpArrays"
    waves = [i for i, k in enumerate(order) if k == "ExpWave"]
    # a needs wave 1 (e^(−kx)); e^(a), e^(−b) and b need a: wave 2 runs after s0, before s1
    assert len(waves) == 3 and waves[0] < order.index("s0") < waves[1] < order.index("s1")
    # each statement its own CSE temporaries, named by its tag
    temps = [it.target for it in body.items if isinstance(it, Statement) and it.temporary]
    assert all(t.split("_")[0] in {"c0", "c1", "o0", "o1", "e0", "e1", "e2", "e3"}
               for t in temps)
    # −k, parameter-only, hoisted once for both of its uses
    assert list(hoist.defs) == [-K]
    assert body.names[A] == "s0" and body.names[B] == "s1"


def test_native_style_puts_every_statement_after_the_last_wave():
    body = native_body()
    order = kinds(body.items)
    last = max(i for i, k in enumerate(order) if k == "ExpWave")
    assert order.index("out[0]") > last and order.index("out[1]") > last
    # the waves' arguments and the statements: one CSE per block, temporaries c{tag}_N
    temps = {it.target.rsplit("_", 1)[0] for it in body.items
             if isinstance(it, Statement) and it.temporary}
    assert temps <= {"c0w0", "c0w1", "c0w2", "c0"}
    assert isinstance(body.items[0], ExpArrays) and body.items[0].tag == "0"
    assert all(it.tag == "0" for it in body.items if isinstance(it, ExpWave))


_HEAD = '#include <math.h>\n#include "cpg_math.h"\n'


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    """Both styles' bodies as C functions ``f(in, out)``, built with the FMUs' vector exp."""
    cc = find_compiler()
    if cc is None:
        pytest.skip("no C compiler")
    fbody, hoist = fmu_body()
    printer = CPrinter()
    printer.names = {X: "in[0]", Y: "in[1]", K: "in[2]",
                     **{s: f"c[{i}]" for i, s in enumerate(hoist.defs.values())}, **fbody.names}
    fmu = ["void fmu(const double *in, double *out) {", "    double c[1], s0, s1;",
           *c_lines(invariants(hoist, "c"), printer, FMU_STYLE.exp_call),
           *c_lines(fbody.items, printer, FMU_STYLE.exp_call), "}"]
    native = ["void native(const double *in, double *out) {",
              *c_lines(native_body().items, CPrinter(), NATIVE_STYLE.exp_call), "}"]
    tmp = tmp_path_factory.mktemp("c_emitter")
    src = tmp / "body.c"
    src.write_text(_HEAD + "\n".join(fmu + native) + "\n")
    vec, libs = vector_exp_flags(cc)
    out = tmp / "body.so"
    subprocess.run([cc, "-shared", "-fPIC", "-O2", "-ffp-contract=off", "-std=c99", *vec,
                    "-I", str(FMUS_DIR / "runtime"), "-o", str(out), str(src), "-lm",
                    *(f"-l{lib}" for lib in libs)], check=True, capture_output=True)
    return ctypes.CDLL(str(out))


@pytest.mark.parametrize("style", ["fmu", "native"])
def test_compiled_body_computes_the_formulas(compiled, style):
    fn = getattr(compiled, style)
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    rng = np.random.default_rng(5)
    for x, y, k in rng.uniform([-3, -3, 0.1], [3, 3, 2], (50, 3)):
        inp = np.array([x, y, k])
        got = np.zeros(2)
        fn(inp.ctypes.data, got.ctypes.data)
        np.testing.assert_allclose(got, reference(x, y, k), rtol=1e-13, atol=1e-13)
