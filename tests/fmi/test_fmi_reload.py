"""An importer that unloads and reloads an FMU's shared library between two live instances (as
ecos does) keeps both working: the runtime checks an instance by its magic number and its
pointer to itself, with no process-wide registry the reload would wipe."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

VERSIONS = [2, 3]

_RELOAD = textwrap.dedent(r"""
    import ctypes as C, _ctypes, sys, fmpy
    path, version = sys.argv[1], int(sys.argv[2])
    md = fmpy.read_model_description(path)
    d = fmpy.extract(path)
    so = f"{d}/binaries/{'linux64' if version == 2 else 'x86_64-linux'}/Oscillator.so"
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    out = [vrs[n] for n in ("x", "v")]
    p = "fmi2" if version == 2 else "fmi3"

    def load():
        lib = C.CDLL(so, mode=C.RTLD_LOCAL)
        for name in ("Instantiate", "InstantiateCoSimulation"):
            f = getattr(lib, p + name, None)
            if f is not None:
                f.restype = C.c_void_p
        return lib

    def instantiate(lib, name):
        if version == 2:
            f = lib.fmi2Instantiate
            f.argtypes = [C.c_char_p, C.c_int, C.c_char_p, C.c_char_p, C.c_void_p, C.c_int,
                          C.c_int]
            c = f(name, 1, md.guid.encode(), None, None, 0, 0)
            lib.fmi2SetupExperiment.argtypes = [C.c_void_p, C.c_int, C.c_double, C.c_double,
                                                C.c_int, C.c_double]
            assert lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == 0
            for fn in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode"):
                getattr(lib, fn).argtypes = [C.c_void_p]
                assert getattr(lib, fn)(c) == 0
        else:
            f = lib.fmi3InstantiateCoSimulation
            f.argtypes = [C.c_char_p, C.c_char_p] + [C.c_void_p] * 10
            c = f(name, md.guid.encode(), *([None] * 10))
            lib.fmi3EnterInitializationMode.argtypes = [C.c_void_p, C.c_int, C.c_double,
                                                        C.c_double, C.c_int, C.c_double]
            assert lib.fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0) == 0
            lib.fmi3ExitInitializationMode.argtypes = [C.c_void_p]
            assert lib.fmi3ExitInitializationMode(c) == 0
        assert c, "instantiate failed"
        return c

    def step(lib, c, t, h=0.01):
        if version == 2:
            lib.fmi2DoStep.argtypes = [C.c_void_p, C.c_double, C.c_double, C.c_int]
            return lib.fmi2DoStep(c, t, h, 1)
        f = lib.fmi3DoStep
        f.argtypes = [C.c_void_p, C.c_double, C.c_double, C.c_int] + [C.c_void_p] * 4
        flags = [C.c_int() for _ in range(3)]
        last = C.c_double()
        return f(c, t, h, 1, C.byref(flags[0]), C.byref(flags[1]), C.byref(flags[2]),
                 C.byref(last))

    def values(lib, c):
        vals = (C.c_double * 2)()
        vr = (C.c_uint * 2)(*out)
        if version == 2:
            lib.fmi2GetReal.argtypes = [C.c_void_p, C.c_void_p, C.c_size_t, C.c_void_p]
            status = lib.fmi2GetReal(c, vr, 2, vals)
        else:
            lib.fmi3GetFloat64.argtypes = [C.c_void_p, C.c_void_p, C.c_size_t, C.c_void_p,
                                           C.c_size_t]
            status = lib.fmi3GetFloat64(c, vr, 2, vals, 2)
        return status, list(vals)

    def mapped():
        return so in open("/proc/self/maps").read()

    lib = load()
    a = instantiate(lib, b"a")
    for k in range(10):
        assert step(lib, a, k * 0.01) == 0
    _ctypes.dlclose(lib._handle)
    del lib
    unloaded = not mapped()
    lib = load()              # a fresh copy of the library: its static data starts anew
    b = instantiate(lib, b"b")
    steps_a = [step(lib, a, (10 + k) * 0.01) for k in range(10)]
    steps_b = [step(lib, b, k * 0.01) for k in range(20)]
    ref = instantiate(lib, b"ref")
    steps_r = [step(lib, ref, k * 0.01) for k in range(20)]
    sa, va = values(lib, a)
    sb, vb = values(lib, b)
    sr, vr_ = values(lib, ref)
    # an error on the first instance is logged through this copy of the library (the runtime
    # keeps no pointer into the copy that was unloaded)
    out[0] = 2**31
    bad, _ = values(lib, a)
    free = getattr(lib, p + "FreeInstance")
    free.argtypes = [C.c_void_p]
    for c in (a, b, ref):
        free(c)
    print(unloaded, set(steps_a), set(steps_b), set(steps_r), sa, sb, sr, va == vr_, vb == vr_,
          va != [0.0, 0.0], bad)
""")


@pytest.mark.parametrize("version", VERSIONS)
def test_two_live_instances_survive_an_unload_and_reload_of_the_library(fmu, version):
    res = subprocess.run([sys.executable, "-c", _RELOAD, str(fmu("Oscillator", version)),
                          str(version)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    unloaded, *rest = res.stdout.split(" ", 1)
    assert unloaded == "True", "the library stayed mapped: the test would not reload it"
    # every call on the instance made before the reload succeeds, and it ends where an
    # instance stepped 20 times without a reload ends, exactly
    assert rest[0].split() == ["{0}", "{0}", "{0}", "0", "0", "0", "True", "True", "True", "3"]
