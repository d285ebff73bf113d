"""Build the generated C with the system compiler into a shared library, cached by content hash.

The cache lives in ``$CPGBLOCKS_CACHE/native`` (default ``~/.cache/cpgblocks/native``). A
library's key hashes the generated C, the headers it includes, the compiler's version, its
flags, the batch's SIMD lane count (:func:`lane_flags`) and the machine, so a library built with
``-march=native`` is never loaded on another CPU. The generated C itself is kept by what it is
generated from (:func:`kept_source`, :func:`keep_source`), so a fresh process with a built
library generates nothing.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import shutil
import subprocess
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path

from cpgblocks.core import cache
from cpgblocks.core.errors import SimulationError
from cpgblocks.lowering.c_compiler import (
    compiler_env,
    compiler_identity,
    find_compiler,
    native_target,
    vector_exp_flags,
)
from cpgblocks.paths import FMUS_DIR, cache_root

log = logging.getLogger(__name__)

#: Tried in order; the portable set is the fallback when the first is refused.
FLAG_SETS = (
    ("-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno", "-Wl,--no-undefined"),
    ("-O2", "-ffp-contract=off", "-Wl,--no-undefined"),
    ("-O2",),
)
COMMON = ("-std=c99", "-fPIC", "-shared", "-fvisibility=hidden")
#: The hand-written C the generated C includes: the native loop's fixed parts (``fmus/native``),
#: the sampled blocks' primitives and the inline math.
C_SOURCES = (FMUS_DIR / "native" / "loop.h", FMUS_DIR / "native" / "lanes.h",
             FMUS_DIR / "native" / "dispatch.h", FMUS_DIR / "sampled" / "sampled.h",
             FMUS_DIR / "runtime" / "cpg_math.h")


#: Lane count (``CPG_LANES``) by the widest vector the compiler targets here: (macro, lanes).
LANE_WIDTHS = (("__AVX512F__", 8), ("__AVX2__", 4))


@lru_cache(maxsize=4)
def lane_flags(cc: str) -> tuple[str, ...]:
    """The flags of the batch's SIMD lanes (:mod:`cpgblocks.native.lanes`) for ``-march=native``:
    eight members per group where the compiler targets AVX-512 (with 512-bit vectors preferred:
    a group is one register), four with AVX2; none (two lanes, SSE2) otherwise."""
    try:
        probe = subprocess.run([cc, "-march=native", "-dM", "-E", "-x", "c", "-"], input="",
                               capture_output=True, text=True, timeout=30)
        macros = set(probe.stdout.split()) if probe.returncode == 0 else set()
    except (OSError, subprocess.SubprocessError):
        macros = set()
    for macro, lanes in LANE_WIDTHS:
        if macro in macros:
            extra = ("-mprefer-vector-width=512",) if lanes == 8 else ()
            return (f"-DCPG_LANES={lanes}", *extra)
    return ()


def cache_dir() -> Path:
    """Where built libraries are kept."""
    return cache_root() / "native"


def compiler() -> str:
    """The C compiler the libraries are built with; :class:`SimulationError` if there is none."""
    cc = find_compiler()
    if cc is None:
        raise SimulationError("native: no C compiler found (looked for $CC, cc, gcc, clang)")
    return cc


def _toolchain(cc: str) -> str:
    ident = compiler_identity(cc)
    if ident is None:
        raise SimulationError(f"C compiler {cc!r} is not usable (``{cc} --version`` fails)")
    return f"{ident}|{native_target(cc)}"


def kept_source(key: str) -> str | None:
    """The generated C kept under source key ``key``, if the cache holds it whole."""
    found = cache.entry(cache_dir(), "src", key, ".c").get()
    if found is not None:
        try:
            return found.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            pass
    return None


def keep_source(key: str, text: str) -> None:
    """Keep the generated C ``text`` under source key ``key``."""
    cache.entry(cache_dir(), "src", key, ".c").put_bytes(text.encode())


#: The define that leaves the batch kernels out: the library of single runs.
SINGLE_DEFINE = "-DCPG_SINGLE"


def library_key(c_text: str, cc: str, single: bool = False) -> str:
    """The library's key: the generated C, the C it is built with, the compiler and flags
    (``single``: the library of single runs, :data:`SINGLE_DEFINE`)."""
    h = hashlib.sha256()
    h.update(c_text.encode())
    if single:
        h.update(SINGLE_DEFINE.encode())
    for p in C_SOURCES:
        h.update(p.read_bytes())
    h.update(repr((FLAG_SETS, COMMON, vector_exp_flags(cc), lane_flags(cc))).encode())
    h.update(_toolchain(cc).encode())
    return h.hexdigest()[:24]


#: The string every library carries before its own key (``key.c``): the loader finds its key in
#: the file before loading it, so a library copied under another key is never loaded.
KEY_MARK = b"cpg-library-key:"


def _library_entry(key: str) -> cache.Entry:
    return cache.entry(cache_dir(), "cpg", key, ".so")


def _carries_key(key: str) -> Callable[[Path], str | None]:
    def check(path: Path) -> str | None:
        return None if KEY_MARK + key.encode() + b"\0" in path.read_bytes() else \
            "a library built under another key"
    return check


def cached_library(key: str) -> Path | None:
    """The library of ``key`` if the cache holds it whole and built under this key."""
    return _library_entry(key).get(_carries_key(key))


def _key_source(key: str) -> str:
    return (f'__attribute__((visibility("default"))) const char cpg_library_key[] = '
            f'"{KEY_MARK.decode()}{key}";\n')


def _compile(tmp: Path, c_text: str, key: str, cc: str, single: bool) -> Path:
    src = tmp / "model.c"
    src.write_text(c_text)
    (tmp / "key.c").write_text(_key_source(key))
    for p in C_SOURCES:
        shutil.copyfile(p, tmp / p.name)
    so = tmp / "lib.so"
    errors = []
    vec_flags, vec_libs = vector_exp_flags(cc)
    fast = FLAG_SETS[0] + lane_flags(cc)
    attempts = [(fast + vec_flags, vec_libs)] if vec_flags else []
    attempts += [(fast, ())] if fast != FLAG_SETS[0] else []
    attempts += [(flags, ()) for flags in FLAG_SETS]
    for flags, libs in attempts:
        cmd = [cc, *COMMON, *flags, *([SINGLE_DEFINE] if single else []), "-I", str(tmp),
               "-o", str(so), str(src), str(tmp / "key.c"), "-lm",
               *(f"-l{lib}" for lib in libs)]
        res = subprocess.run(cmd, capture_output=True, text=True, env=compiler_env(tmp))
        if res.returncode == 0:
            return so
        errors.append(f"{' '.join(flags)}: {res.stderr.strip()[:2000]}")
        log.info("native build with %s failed; trying the next flags", " ".join(flags))
    raise SimulationError("native: the C compiler rejected the generated code:\n"
                          + "\n".join(errors))


def build_library(c_text: str, key: str, cc: str, single: bool = False) -> Path:
    """Compile ``c_text`` (with the headers of :data:`C_SOURCES` and the key's ``key.c``) into the
    cache entry of ``key``; ``single``: without the batch kernels (:data:`SINGLE_DEFINE`)."""
    found = cached_library(key)
    if found is not None:
        return found
    with cache.build_folder(cache_dir(), "cpg-native") as tmp:
        so = _compile(tmp, c_text, key, cc, single)
        out = _library_entry(key).put_file(so)
    log.info("native: built %s", out)
    return out


def loaded_library(c_text: str, key: str, cc: str, single: bool = False
                   ) -> tuple[ctypes.CDLL, Path]:
    """The library of ``key`` built (or found in the cache) and loaded; a cached library that
    fails to load is removed and built once more."""
    path = build_library(c_text, key, cc, single)
    try:
        return load(path), path
    except SimulationError as exc:
        _library_entry(key).discard(str(exc))
    path = build_library(c_text, key, cc, single)
    return load(path), path


def load(path: Path) -> ctypes.CDLL:
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise SimulationError(f"native: cannot load {path}: {exc}") from None
    P = ctypes.c_void_p
    L = ctypes.c_long
    I = ctypes.c_int
    D = ctypes.c_double
    lib.cpg_mem_size.restype = L
    lib.cpg_lanes.restype = I
    lib.cpg_sizes.argtypes = [P]
    lib.cpg_init.argtypes = [I, P, P, P]
    lib.cpg_init.restype = None
    lib.cpg_run.argtypes = [I, I, L, L, L, D, P, P, P, P, P, P, P, P, P, P, L, I, P, I, P, P]
    lib.cpg_run.restype = I
    lib.cpg_evaluate.argtypes = [I, L, D, P, P, P, P, P, P, P, P]
    lib.cpg_evaluate.restype = None
    return lib
