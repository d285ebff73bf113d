"""Random FMI calls against one FMU binary (run in a subprocess by test_fmi_fuzz.py).

usage: python fmi_fuzz_driver.py FMU_PATH VERSION N_CALLS SEED [LIBRARY]

Every call gets well-formed memory (arrays long enough) but arbitrary values, value references,
modes, order, FMU states (live, freed or foreign, serialized bytes flipped or overwritten with
out-of-range integers and doubles: forged ring-buffer heads and counts) and instance pointers
(live or freed). LIBRARY replaces the FMU's binary (a build with sanitizers). Prints
``calls=N bad_status=M messages=K deserialized=D refused=R`` and exits 0 if the process
survived.
"""

from __future__ import annotations

import ctypes as C
import random
import struct
import sys

import fmpy
from fmu_state_layout import StateLayout

VALUES = [0.0, 1.0, -1.0, 0.5, 1e3, -1e3, 1e-3, float("nan"), float("inf"), -float("inf"),
          1e300]
STEPS = [0.01, 0.001, 0.1, 0.0, -0.01, float("nan"), float("inf"), 0.0105]
# Integers written over a serialized state: around the ring-buffer sizes (50, 125) and limits.
FORGED_INTS = [-1, 0, 1, 49, 50, 51, 124, 125, 126, 1 << 16, 2**31 - 1, -2**31]


def forge(rng: random.Random, data: bytearray, int_fields, double_fields) -> bytearray:
    """One random corruption of serialized state bytes: a flipped byte anywhere, or an
    out-of-range value in one field of the sampled blocks' discrete state (a ring-buffer head
    or count, a held or buffered sample), or nothing."""
    kind = rng.randrange(4)
    if kind == 0 and data:
        data[rng.randrange(len(data))] ^= 0xFF
    elif kind == 1 and int_fields:
        _, at, n = rng.choice(int_fields)
        at += 4 * rng.randrange(n)
        data[at:at + 4] = struct.pack("<i", rng.choice(FORGED_INTS))
    elif kind == 2 and double_fields:
        _, at, n = rng.choice(double_fields)
        at += 8 * rng.randrange(n)
        data[at:at + 8] = struct.pack("<d", rng.choice(VALUES + [1e-300, -0.0]))
    return data


def main(path: str, version: int, n_calls: int, seed: int, library: str | None = None) -> int:
    rng = random.Random(seed)
    md = fmpy.read_model_description(path)
    unzip = fmpy.extract(path)
    ident = md.coSimulation.modelIdentifier
    plat = "linux64" if version == 2 else "x86_64-linux"
    lib = C.CDLL(library or f"{unzip}/binaries/{plat}/{ident}.so")
    layout = StateLayout.of_fmu(path)
    int_fields = layout.discrete_fields(C.c_int)
    double_fields = layout.discrete_fields(C.c_double)
    token = md.guid.encode()
    nvr = len(md.modelVariables)
    nx = md.numberOfContinuousStates
    messages = [0]
    vp = C.c_void_p
    dbl = C.POINTER(C.c_double)
    u32 = C.POINTER(C.c_uint32)

    def arr(values, ctype=C.c_double):
        return (ctype * max(1, len(values)))(*values)

    if version == 3:
        LOG = C.CFUNCTYPE(None, vp, C.c_int, C.c_char_p, C.c_char_p)
        logger = LOG(lambda env, st, cat, msg: messages.__setitem__(0, messages[0] + 1))
        f = {}
        for name, res, args in [
            ("fmi3InstantiateCoSimulation", vp, [C.c_char_p, C.c_char_p, C.c_char_p, C.c_bool,
                                                  C.c_bool, C.c_bool, C.c_bool, vp, C.c_size_t,
                                                  vp, LOG, vp]),
            ("fmi3InstantiateModelExchange", vp, [C.c_char_p, C.c_char_p, C.c_char_p, C.c_bool,
                                                   C.c_bool, vp, LOG]),
            ("fmi3FreeInstance", None, [vp]),
            ("fmi3EnterInitializationMode", C.c_int, [vp, C.c_bool, C.c_double, C.c_double,
                                                      C.c_bool, C.c_double]),
            ("fmi3ExitInitializationMode", C.c_int, [vp]),
            ("fmi3EnterEventMode", C.c_int, [vp]),
            ("fmi3EnterContinuousTimeMode", C.c_int, [vp]),
            ("fmi3Terminate", C.c_int, [vp]),
            ("fmi3Reset", C.c_int, [vp]),
            ("fmi3UpdateDiscreteStates", C.c_int, [vp] + [C.POINTER(C.c_bool)] * 5 + [dbl]),
            ("fmi3DoStep", C.c_int, [vp, C.c_double, C.c_double, C.c_bool,
                                     C.POINTER(C.c_bool), C.POINTER(C.c_bool),
                                     C.POINTER(C.c_bool), dbl]),
            ("fmi3GetFloat64", C.c_int, [vp, u32, C.c_size_t, dbl, C.c_size_t]),
            ("fmi3SetFloat64", C.c_int, [vp, u32, C.c_size_t, dbl, C.c_size_t]),
            ("fmi3GetInt32", C.c_int, [vp, u32, C.c_size_t, C.POINTER(C.c_int32), C.c_size_t]),
            ("fmi3SetTime", C.c_int, [vp, C.c_double]),
            ("fmi3SetContinuousStates", C.c_int, [vp, dbl, C.c_size_t]),
            ("fmi3GetContinuousStates", C.c_int, [vp, dbl, C.c_size_t]),
            ("fmi3GetContinuousStateDerivatives", C.c_int, [vp, dbl, C.c_size_t]),
            ("fmi3GetDirectionalDerivative", C.c_int, [vp, u32, C.c_size_t, u32, C.c_size_t,
                                                       dbl, C.c_size_t, dbl, C.c_size_t]),
            ("fmi3GetFMUState", C.c_int, [vp, C.POINTER(vp)]),
            ("fmi3SetFMUState", C.c_int, [vp, vp]),
            ("fmi3FreeFMUState", C.c_int, [vp, C.POINTER(vp)]),
            ("fmi3SerializedFMUStateSize", C.c_int, [vp, vp, C.POINTER(C.c_size_t)]),
            ("fmi3SerializeFMUState", C.c_int, [vp, vp, C.c_char_p, C.c_size_t]),
            ("fmi3DeserializeFMUState", C.c_int, [vp, C.c_char_p, C.c_size_t, C.POINTER(vp)]),
            ("fmi3SetDebugLogging", C.c_int, [vp, C.c_bool, C.c_size_t, vp]),
            ("fmi3CompletedIntegratorStep", C.c_int, [vp, C.c_bool, C.POINTER(C.c_bool),
                                                      C.POINTER(C.c_bool)]),
        ]:
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = res, args
            f[name[4:]] = fn
    else:
        LOG = C.CFUNCTYPE(None, vp, C.c_char_p, C.c_int, C.c_char_p, C.c_char_p)
        logger = LOG(lambda env, n, st, cat, msg: messages.__setitem__(0, messages[0] + 1))

        class Callbacks(C.Structure):
            _fields_ = [("logger", LOG), ("allocateMemory", vp), ("freeMemory", vp),
                        ("stepFinished", vp), ("componentEnvironment", vp)]

        callbacks = Callbacks(logger, None, None, None, None)
        f = {}
        for name, res, args in [
            ("fmi2Instantiate", vp, [C.c_char_p, C.c_int, C.c_char_p, C.c_char_p,
                                     C.POINTER(Callbacks), C.c_int, C.c_int]),
            ("fmi2FreeInstance", None, [vp]),
            ("fmi2SetupExperiment", C.c_int, [vp, C.c_int, C.c_double, C.c_double, C.c_int,
                                              C.c_double]),
            ("fmi2EnterInitializationMode", C.c_int, [vp]),
            ("fmi2ExitInitializationMode", C.c_int, [vp]),
            ("fmi2EnterEventMode", C.c_int, [vp]),
            ("fmi2EnterContinuousTimeMode", C.c_int, [vp]),
            ("fmi2Terminate", C.c_int, [vp]),
            ("fmi2Reset", C.c_int, [vp]),
            ("fmi2NewDiscreteStates", C.c_int, [vp, C.c_void_p]),
            ("fmi2DoStep", C.c_int, [vp, C.c_double, C.c_double, C.c_int]),
            ("fmi2GetReal", C.c_int, [vp, u32, C.c_size_t, dbl]),
            ("fmi2SetReal", C.c_int, [vp, u32, C.c_size_t, dbl]),
            ("fmi2GetInteger", C.c_int, [vp, u32, C.c_size_t, C.POINTER(C.c_int)]),
            ("fmi2SetTime", C.c_int, [vp, C.c_double]),
            ("fmi2SetContinuousStates", C.c_int, [vp, dbl, C.c_size_t]),
            ("fmi2GetContinuousStates", C.c_int, [vp, dbl, C.c_size_t]),
            ("fmi2GetDerivatives", C.c_int, [vp, dbl, C.c_size_t]),
            ("fmi2GetDirectionalDerivative", C.c_int, [vp, u32, C.c_size_t, u32, C.c_size_t,
                                                       dbl, dbl]),
            ("fmi2GetFMUstate", C.c_int, [vp, C.POINTER(vp)]),
            ("fmi2SetFMUstate", C.c_int, [vp, vp]),
            ("fmi2FreeFMUstate", C.c_int, [vp, C.POINTER(vp)]),
            ("fmi2SerializedFMUstateSize", C.c_int, [vp, vp, C.POINTER(C.c_size_t)]),
            ("fmi2SerializeFMUstate", C.c_int, [vp, vp, C.c_char_p, C.c_size_t]),
            ("fmi2DeSerializeFMUstate", C.c_int, [vp, C.c_char_p, C.c_size_t, C.POINTER(vp)]),
            ("fmi2SetDebugLogging", C.c_int, [vp, C.c_int, C.c_size_t, vp]),
            ("fmi2GetRealStatus", C.c_int, [vp, C.c_int, dbl]),
        ]:
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = res, args
            f[name[4:]] = fn

    live: list[int] = []
    dead: list[int] = []
    states: list[int] = []
    blobs: list[bytes] = []
    t = {"now": 0.0}
    bad = 0
    calls = 0
    deserialized = refused = 0

    def inst():
        pool = live * 4 + dead[-8:]  # freed pointers stay rare, however many there were
        return rng.choice(pool) if pool else None

    def vrs(n):
        return [rng.choice([rng.randrange(nvr), rng.randrange(nvr + 5), 999, 2**31])
                for _ in range(n)]

    def value():
        return rng.choice(VALUES) if rng.random() < 0.5 else rng.uniform(-2, 2)

    def do(name, *args):
        nonlocal bad, calls
        calls += 1
        st = f[name](*args)
        if st is not None and not 0 <= st <= 4:
            bad += 1
        return st

    b = [C.c_bool() for _ in range(5)]
    d1 = C.c_double()

    def step(c):
        # one step in twenty drawn log-uniformly from [1e-320, 1e300] (denormals to far beyond
        # the runtime's cap on internal steps per doStep), the others from STEPS (NaN included)
        h = 10.0 ** rng.uniform(-320, 300) if rng.random() < 0.05 else rng.choice(STEPS)
        tc = t["now"] if rng.random() < 0.9 else t["now"] + 1.0
        if version == 3:
            st = do("DoStep", c, tc, h, True, C.byref(b[0]), C.byref(b[1]), C.byref(b[2]),
                    C.byref(d1))
        else:
            st = do("DoStep", c, tc, h, 1)
        if st == 0:
            t["now"] = tc + h

    def restore(c, s):
        if do("SetFMUState" if version == 3 else "SetFMUstate", c, s) == 0:
            now = arr([0.0])  # the restored time, so that the next doStep runs from it
            if version == 3:
                do("GetFloat64", c, arr([0], C.c_uint32), 1, now, 1)
            else:
                do("GetReal", c, arr([0], C.c_uint32), 1, now)
            t["now"] = now[0]
    while calls < n_calls:
        c = inst()
        op = rng.randrange(24)
        if op == 0 or not live and op < 12:
            if len(live) < 4:
                if version == 3:
                    kind = rng.choice(["CoSimulation", "ModelExchange"])
                    tok = token if rng.random() < 0.9 else b"{bad}"
                    calls += 1
                    if kind == "CoSimulation":
                        p = f["InstantiateCoSimulation"](b"fz", tok, None, False,
                                                         rng.random() < 0.5, False, False,
                                                         None, 0, None, logger, None)
                    else:
                        p = f["InstantiateModelExchange"](b"fz", tok, None, False,
                                                          rng.random() < 0.5, None, logger)
                else:
                    tok = token if rng.random() < 0.9 else b"{bad}"
                    calls += 1
                    p = f["Instantiate"](b"fz", rng.choice([0, 1]), tok, None,
                                         C.byref(callbacks), 0, rng.random() < 0.5)
                if p:
                    live.append(p)
                    t["now"] = 0.0
            continue
        if c is None:
            continue
        if op == 1 and rng.random() < 0.3:
            calls += 1
            f["FreeInstance"](c)
            if c in live:
                live.remove(c)
                dead.append(c)
        elif op == 2:
            start = rng.choice([0.0, 0.0, 1.0, float("nan")])
            if version == 3:
                do("EnterInitializationMode", c, False, 0.0, start, False, 0.0)
            else:
                do("SetupExperiment", c, 0, 0.0, start, 0, 0.0)
                do("EnterInitializationMode", c)
            t["now"] = start if start == start else 0.0
        elif op == 3:
            do("ExitInitializationMode", c)
        elif op == 4:
            do("EnterEventMode", c)
        elif op == 5:
            do("EnterContinuousTimeMode", c)
        elif op == 6:
            if version == 3:
                do("UpdateDiscreteStates", c, *[C.byref(x) for x in b], C.byref(d1))
            else:
                info = (C.c_char * 64)()
                do("NewDiscreteStates", c, C.cast(info, C.c_void_p))
        elif op in (7, 8, 9):
            step(c)
        elif op in (10, 11):
            n = rng.randrange(4)
            refs = vrs(n)
            vals = [value() for _ in range(n)]
            if version == 3:
                do("SetFloat64", c, arr(refs, C.c_uint32), n, arr(vals), n)
            else:
                do("SetReal", c, arr(refs, C.c_uint32), n, arr(vals))
        elif op in (12, 13):
            n = rng.randrange(5)
            out = arr([0.0] * n)
            if version == 3:
                do("GetFloat64", c, arr(vrs(n), C.c_uint32), n, out, n)
            else:
                do("GetReal", c, arr(vrs(n), C.c_uint32), n, out)
        elif op == 14:
            do("SetTime", c, rng.choice([t["now"], t["now"] + 0.01, float("nan")]))
        elif op == 15:
            n = rng.choice([nx, nx, nx + 1, 0])
            do("SetContinuousStates", c, arr([value() for _ in range(n)]), n)
        elif op == 16:
            n = rng.choice([nx, nx, nx + 2])
            do("GetContinuousStates", c, arr([0.0] * n), n)
            name = "GetContinuousStateDerivatives" if version == 3 else "GetDerivatives"
            do(name, c, arr([0.0] * n), n)
        elif op == 17:
            nu, nk = rng.randrange(4), rng.randrange(4)
            seed = arr([value() for _ in range(nk)])
            sens = arr([0.0] * nu)
            if version == 3:
                do("GetDirectionalDerivative", c, arr(vrs(nu), C.c_uint32), nu,
                   arr(vrs(nk), C.c_uint32), nk, seed, nk, sens, nu)
            else:
                do("GetDirectionalDerivative", c, arr(vrs(nu), C.c_uint32), nu,
                   arr(vrs(nk), C.c_uint32), nk, seed, sens)
        elif op == 18:
            s = C.c_void_p(rng.choice(states) if states and rng.random() < 0.3 else None)
            do("GetFMUState" if version == 3 else "GetFMUstate", c, C.byref(s))
            if s.value and s.value not in states:
                states.append(s.value)
        elif op == 19 and states:
            restore(c, states[-1] if rng.random() < 0.5 else rng.choice(states))
        elif op == 20 and states:
            s = C.c_void_p(rng.choice(states))
            do("FreeFMUState" if version == 3 else "FreeFMUstate", c, C.byref(s))
            # a freed pointer stays in the pool: later calls must reject it
        elif op == 21:
            sfx = "FMUState" if version == 3 else "FMUstate"
            size = C.c_size_t()
            s = rng.choice(states) if states else None
            do(f"Serialized{sfx}Size", c, s, C.byref(size))
            if size.value and size.value < 1 << 20:
                buf = C.create_string_buffer(size.value)
                if do(f"Serialize{sfx}", c, s, buf, size.value) == 0:
                    blobs.append(buf.raw)
            if blobs:
                data = forge(rng, bytearray(rng.choice(blobs)), int_fields, double_fields)
                if rng.random() < 0.1:
                    data = data[:-1]
                out = C.c_void_p()
                name = "DeserializeFMUState" if version == 3 else "DeSerializeFMUstate"
                deserialized += 1
                refused += do(name, c, bytes(data), len(data), C.byref(out)) != 0
                if out.value and out.value not in states:
                    states.append(out.value)
                if out.value and rng.random() < 0.5:  # run on from the restored state at once
                    restore(c, out.value)
                    step(c)
        elif op == 22:
            do(rng.choice(["Terminate", "Reset"]), c)
        else:
            do("SetDebugLogging", c, rng.random() < 0.5, 0, None)
            if version == 3:
                do("CompletedIntegratorStep", c, True, C.byref(b[0]), C.byref(b[1]))
                do("GetInt32", c, arr(vrs(1), C.c_uint32), 1, arr([0], C.c_int32), 1)
            else:
                do("GetRealStatus", c, 2, C.byref(d1))
                do("GetInteger", c, arr(vrs(1), C.c_uint32), 1, arr([0], C.c_int))
    for c in live:
        f["FreeInstance"](c)
    print(f"calls={calls} bad_status={bad} messages={messages[0]} deserialized={deserialized} "
          f"refused={refused}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]),
                  sys.argv[5] if len(sys.argv) > 5 else None))
