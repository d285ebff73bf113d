"""The catalog's fast path: a catalog FMU built before from the very same files is found by one
hash of those files, without compiling the diagram.

A catalog entry is defined by code: the package's Python modules, the C runtime and sampled
parts with the standard's headers, and the robot's data files. Their bytes, the versions of
Python, sympy and numpy, the compilers' identities and the C library's version key every
catalog FMU; an FMU built under that key is kept next to the content-keyed caches. Any edit to
any of those files (a comment too) changes the key, and the build falls back to the content
caches (generated spec, objects, packed FMU), which keep their entries across such edits.
"""

from __future__ import annotations

import hashlib
import platform
import shutil
import sys
from functools import lru_cache
from pathlib import Path

import numpy
import sympy

from cpgblocks import paths
from cpgblocks.core import cache
from cpgblocks.fmi.build import MINGW_CC
from cpgblocks.lowering.c_compiler import compiler_identity

_PACKAGE = Path(__file__).resolve().parents[1]
_C_FOLDERS = ("runtime", "sampled", "third_party")


def _files() -> list[Path]:
    files = sorted(_PACKAGE.rglob("*.py"))
    for folder in _C_FOLDERS:
        files += sorted(p for p in (paths.FMUS_DIR / folder).rglob("*") if p.is_file())
    return files + sorted(p for p in paths.MODELS_DIR.rglob("*") if p.is_file())


@lru_cache(maxsize=4)
def source_digest(cc: str = "gcc", windows: bool = False) -> str:
    """The hash of every file a catalog FMU is made from and of the tools that make it."""
    h = hashlib.sha256()
    tools = [sys.version, sympy.__version__, numpy.__version__, platform.machine(),
             repr(platform.libc_ver()), compiler_identity(cc) or cc]
    if windows:
        tools.append(compiler_identity(MINGW_CC) if shutil.which(MINGW_CC) else "")
    h.update(repr(tools).encode())
    for p in _files():
        h.update(p.as_posix().encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:20]


def prebuilt_entry(cache_dir: Path | str, name: str, fmi_version: int, step: float,
                   windows: bool = False) -> cache.Entry:
    """The cache entry of the catalog FMU ``name`` built from the current files."""
    key = hashlib.sha256(repr((source_digest(windows=windows), name, fmi_version, float(step),
                               windows)).encode()).hexdigest()[:20]
    return cache.entry(Path(cache_dir) / "catalog", f"{name}-fmi{fmi_version}", key, ".fmu")


def prebuilt_path(cache_dir: Path | str, name: str, fmi_version: int, step: float,
                  windows: bool = False) -> Path:
    """Where the catalog FMU ``name`` built from the current files is kept."""
    return prebuilt_entry(cache_dir, name, fmi_version, step, windows).path
