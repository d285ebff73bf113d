"""Compile an :class:`FmuSpec` with the system C compiler and pack the ``.fmu``.

The archive holds ``modelDescription.xml``, the binary (``binaries/x86_64-linux/NAME.so`` for
FMI 3, ``binaries/linux64/NAME.so`` for FMI 2; on request also the Windows x86-64 DLL,
``binaries/x86_64-windows`` / ``binaries/win64``) and every C source under ``sources/`` (with
``buildDescription.xml`` for FMI 3). Builds are cached by a hash of everything that goes in;
this module keeps every cache of an FMU build: the objects, the packed FMUs, the generated
specs (:func:`kept_spec`, as JSON: data only, a cache entry cannot run code when it is read)
and the catalog's copies.

The catalog's fast path (:func:`prebuilt_entry`): a catalog FMU built before from the very same
files is found by one hash of those files, without compiling the diagram. A catalog entry is
defined by code: the package's Python modules, the C runtime and sampled parts with the
standard's headers, and the robot's data files. Their bytes, the versions of Python, sympy and
numpy, the compilers' identities and the C library's version key every catalog FMU; an FMU built
under that key is kept next to the content-keyed caches. Any edit to any of those files (a
comment too) changes the key, and the build falls back to the content caches (generated spec,
objects, packed FMU), which keep their entries across such edits.
"""

from __future__ import annotations

import hashlib
import logging
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from functools import lru_cache
from pathlib import Path

import numpy
import sympy

from cpgblocks.core import cache
from cpgblocks.core.errors import FmuError
from cpgblocks.fmi.build_description import LIBRARIES, build_description
from cpgblocks.fmi.config_h import config_h
from cpgblocks.fmi.model_description import model_description
from cpgblocks.fmi.spec import FMUS_DIR, FmuSpec, Layout, spec_from_json, spec_to_json
from cpgblocks.lowering.c_compiler import (
    compiler_env,
    compiler_identity,
    publish,
    vector_exp_flags,
)
from cpgblocks.paths import MODELS_DIR, build_dir, fmi_headers_dir

log = logging.getLogger(__name__)

CFLAGS = ("-std=c99", "-O2", "-fno-math-errno", "-fPIC", "-shared", "-fvisibility=hidden",
          "-Wall", "-Wextra", "-Wpedantic", "-Wshadow", "-Wmissing-prototypes")
PLATFORM = {2: "linux64", 3: "x86_64-linux"}
#: Windows x86-64 binaries, cross-compiled with mingw-w64 (``build_fmu(windows=True)``).
WINDOWS_PLATFORM = {2: "win64", 3: "x86_64-windows"}
MINGW_CC = "x86_64-w64-mingw32-gcc"
MINGW_CFLAGS = ("-std=c99", "-O2", "-fno-math-errno", "-Wall", "-Wextra", "-Wpedantic",
                "-Wshadow", "-Wmissing-prototypes")
DEFAULT_CACHE = build_dir("fmus/build/cache", "fmus")
#: Prefix of a build's own folder in the cache, ``fmu-build-<pid>-*`` (:func:`cache.build_folder`):
#: one build's sources, objects and compiler temporaries, removed after it and, when a killed
#: build left it, by the next.
BUILD_PREFIX = "fmu-build"


#: The primitives the sampled blocks' generated C calls (a header of inline functions), in every
#: generated FMU's sources.
SAMPLED_SOURCES = (FMUS_DIR / "sampled" / "sampled.h",)
#: The C files compiled once and linked into every FMU of an FMI version: the runtime reads the
#: model only through ``model_info`` (``fmus/runtime/model_info.h``).
SHARED_C = ("instance.c",)


def runtime_files(fmi_version: int) -> list[Path]:
    """The hand-written runtime and the standard's headers for one FMI version."""
    rt, inc = FMUS_DIR / "runtime", fmi_headers_dir(fmi_version)
    headers = sorted(inc.glob(f"fmi{fmi_version}*.h"))
    return [rt / "model.h", rt / "model_info.h", rt / "model_info.c", rt / "instance.h",
            rt / "instance.c", rt / "cpg_math.h", rt / "cpg_prefix.h", rt / "fmi_glue.h",
            rt / f"fmi{fmi_version}Functions.c", *headers]


def _compiler_id(cc: str) -> str:
    ident = compiler_identity(cc)
    if ident is None:
        raise FmuError(f"C compiler {cc!r} is not usable (``{cc} --version`` fails)")
    return ident


def _sources(spec: FmuSpec, fmi_version: int, layout: Layout) -> dict[str, bytes]:
    """File name in ``sources/`` -> content (``layout``: the spec's, :meth:`FmuSpec.layout`)."""
    files: dict[str, bytes] = {}
    for p in runtime_files(fmi_version) + [Path(s) for s in spec.sources]:
        if p.name in files:
            raise FmuError(f"FMU {spec.name}: two source files named {p.name}")
        files[p.name] = p.read_bytes()
    files["config.h"] = config_h(spec, layout).encode()
    files["model.c"] = spec.model_c.encode()
    return files


_INCLUDE = re.compile(rb'^\s*#\s*include\s+"([^"]+)"', re.M)


def _object_key(c_file: str, files: dict[str, bytes], flags: list[str], cc: str) -> str:
    """Hash of what compiling ``c_file`` reads: the flags, the compiler, the file and the
    local headers it includes (transitively). The runtime's objects are thereby shared by
    every FMU whose config.h is the same (FMI 2 and 3 of one model: instance.c, model.c)."""
    h = hashlib.sha256(repr((flags, _compiler_id(cc))).encode())
    todo, seen = [c_file], set()
    while todo:
        name = todo.pop()
        if name in seen or name not in files:
            continue  # a system header: the compiler's identity covers it
        seen.add(name)
        h.update(name.encode() + b"\0" + files[name] + b"\0")
        todo += [m.decode() for m in _INCLUDE.findall(files[name])]
    return h.hexdigest()[:24]


def write_sources(spec: FmuSpec, fmi_version: int, folder: Path | str) -> list[str]:
    """Write the FMU's ``sources/`` into ``folder``; returns the C files' names."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    files = _sources(spec, fmi_version, spec.layout())
    for name, data in files.items():
        (folder / name).write_bytes(data)
    return sorted(n for n in files if n.endswith(".c"))


def _compile_flags(cc: str) -> list[str]:
    return [f for f in CFLAGS if f != "-shared"] + list(vector_exp_flags(cc)[0])


def _compile_objects(what: str, cc: str, src: Path, c_files: list[str], obj_dir: Path,
                     strict: bool, files: dict[str, bytes], cache_dir: Path | None) -> None:
    """``obj_dir/C.o`` for every C file in ``src``: from the object cache, or compiled in
    parallel (one process each) and, if clean, published to the cache. The compiler's
    temporaries go beside ``src``, in the build's folder (:func:`compiler_env`)."""
    flags = _compile_flags(cc)
    env = compiler_env(src.parent)
    procs, cached = [], {}
    for c in c_files:
        obj = obj_dir / f"{c}.o"
        if cache_dir is not None:
            cached[c] = cache.entry(cache_dir / "objects", c, _object_key(c, files, flags, cc),
                                    ".o")
            found = cached[c].get()
            if found is not None:
                shutil.copyfile(found, obj)
                continue
        procs.append((c, subprocess.Popen([cc, *flags, "-I", str(src), "-c", "-o", str(obj),
                                           str(src / c)],
                                          stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                          text=True, env=env)))
    errors, warnings = [], []
    for c, proc in procs:
        _, err = proc.communicate()
        (errors if proc.returncode else warnings).append(err.strip())
        if not proc.returncode and not err.strip() and c in cached:  # only clean objects
            cached[c].put_file(obj_dir / f"{c}.o")
    if any(errors):
        raise FmuError(f"{what}: compilation failed:\n" + "\n".join(e for e in errors if e))
    if strict and any(warnings):
        raise FmuError(f"{what}: compiler warnings:\n" + "\n".join(w for w in warnings if w))


def shared_objects(fmi_versions, *, cc: str = "gcc",
                   cache_dir: Path | str | None = DEFAULT_CACHE) -> None:
    """Compile into the object cache the objects that every FMU of ``fmi_versions`` links and
    that the cache lacks (the runtime, the FMI glue), in parallel: a
    catalog build then compiles only each model's own ``model.c`` and ``model_info.c``."""
    if cache_dir is None:
        return
    with cache.build_folder(cache_dir, BUILD_PREFIX) as tmp:
        for v in fmi_versions:
            src = tmp / f"fmi{v}"
            src.mkdir()
            files = {p.name: p.read_bytes() for p in runtime_files(v) + list(SAMPLED_SOURCES)}
            for name, data in files.items():
                (src / name).write_bytes(data)
            _compile_objects(f"FMU runtime (FMI {v})", cc, src,
                             [*SHARED_C, f"fmi{v}Functions.c"], src, True, files,
                             Path(cache_dir))


def _compile(spec: FmuSpec, fmi_version: int, cc: str, src: Path, c_files: list[str], so: Path,
             strict: bool, files: dict[str, bytes], cache_dir: Path | None) -> None:
    """Compile every C file not in the object cache, then link ``so``."""
    _compile_objects(f"FMU {spec.name} (FMI {fmi_version})", cc, src, c_files, so.parent,
                     strict, files, cache_dir)
    res = subprocess.run([cc, "-shared", "-o", str(so),
                          *(str(so.with_name(c + ".o")) for c in c_files),
                          *(f"-l{lib}" for lib in LIBRARIES + vector_exp_flags(cc)[1])],
                         capture_output=True, text=True, env=compiler_env(so.parent))
    if res.returncode != 0:
        raise FmuError(f"FMU {spec.name} (FMI {fmi_version}): linking failed:\n"
                       f"{res.stderr.strip()}")


def compile_windows(name: str, fmi_version: int, src: Path, c_files: list[str], dll: Path, *,
                    cc: str = MINGW_CC, strict: bool = True) -> None:
    """Cross-compile the C files in ``src`` into the Windows x86-64 DLL ``dll`` (the FMI
    functions exported by the standard's headers; libgcc linked statically)."""
    if shutil.which(cc) is None:
        raise FmuError(f"FMU {name}: the Windows binary needs the mingw-w64 cross compiler "
                       f"{cc!r}, which is not installed (Debian: gcc-mingw-w64-x86-64)")
    res = subprocess.run([cc, *MINGW_CFLAGS, "-shared", "-static-libgcc", "-I", str(src),
                          "-o", str(dll), *(str(src / c) for c in c_files), "-lm"],
                         capture_output=True, text=True, env=compiler_env(dll.parent))
    if res.returncode != 0:
        raise FmuError(f"FMU {name} (FMI {fmi_version}, win64): compilation failed:\n"
                       f"{res.stderr.strip()}")
    if strict and res.stderr.strip():
        raise FmuError(f"FMU {name} (FMI {fmi_version}, win64): compiler warnings:\n"
                       f"{res.stderr.strip()}")


def build_fmu(spec: FmuSpec, fmi_version: int, out: Path | str, *, cc: str = "gcc",
              cache_dir: Path | str | None = DEFAULT_CACHE, strict: bool = True,
              windows: bool = False) -> Path:
    """Build ``spec`` as an FMI ``fmi_version`` FMU at ``out``; returns ``out``.

    ``strict`` turns compiler warnings into an :class:`FmuError`; ``windows`` adds the
    Windows x86-64 binary (cross-compiled with mingw-w64).
    """
    if fmi_version not in PLATFORM:
        raise FmuError(f"FMU {spec.name}: FMI version {fmi_version!r} is not 2 or 3")
    out = Path(out)
    layout = spec.layout()  # derived once, read by both writers
    files = _sources(spec, fmi_version, layout)
    c_files = sorted(n for n in files if n.endswith(".c"))
    md = model_description(spec, fmi_version, sorted(files), layout)
    extra = {}
    if fmi_version == 3:
        extra["sources/buildDescription.xml"] = build_description(spec.name, c_files).encode()

    h = hashlib.sha256()
    keys = [md, repr(CFLAGS), _compiler_id(cc), repr(LIBRARIES), repr(vector_exp_flags(cc)),
            str(strict)]
    if windows:
        keys += [repr(MINGW_CFLAGS), _compiler_id(MINGW_CC) if shutil.which(MINGW_CC) else ""]
    for key in keys:
        h.update(key.encode())
    for name in sorted(files):
        h.update(name.encode() + b"\0" + files[name])
    digest = h.hexdigest()[:20]
    cached = cache.entry(cache_dir, f"{spec.name}-fmi{fmi_version}", digest, ".fmu") \
        if cache_dir else None
    # without a cache, the build's folder is a folder of its own in the system's temporary one
    builds = Path(cache_dir) if cache_dir else Path(tempfile.gettempdir()) / "cpgblocks-builds"
    cache.clean_stale(builds, BUILD_PREFIX)  # also when this build is found in the cache
    found = cached.get() if cached is not None else None
    if found is not None:
        publish(found, out)  # whole or not at all, as a fresh build
        return out

    with cache.build_folder(builds, BUILD_PREFIX) as tmp:
        src = tmp / "sources"
        src.mkdir()
        for name, data in files.items():
            (src / name).write_bytes(data)
        so = tmp / f"{spec.name}.so"
        _compile(spec, fmi_version, cc, src, c_files, so, strict, files,
                 Path(cache_dir) if cache_dir else None)
        dll = tmp / f"{spec.name}.dll"
        if windows:
            compile_windows(spec.name, fmi_version, src, c_files, dll, strict=strict)
        packed = tmp / "out.fmu"
        with zipfile.ZipFile(packed, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", md)
            zf.write(so, f"binaries/{PLATFORM[fmi_version]}/{spec.name}.so")
            if windows:
                zf.write(dll, f"binaries/{WINDOWS_PLATFORM[fmi_version]}/{spec.name}.dll")
            for name in sorted(files):
                zf.writestr(f"sources/{name}", files[name])
            for name, data in extra.items():
                zf.writestr(name, data)
        if cached is not None:
            cached.put_file(packed)
        publish(packed, out)
    log.info("built %s", out)
    return out


# -- the catalog's fast path ---------------------------------------------------------------

_PACKAGE = Path(__file__).resolve().parents[1]
_C_FOLDERS = ("runtime", "sampled", "third_party")


def _files() -> list[Path]:
    files = sorted(_PACKAGE.rglob("*.py"))
    for folder in _C_FOLDERS:
        files += sorted(p for p in (FMUS_DIR / folder).rglob("*") if p.is_file())
    return files + sorted(p for p in MODELS_DIR.rglob("*") if p.is_file())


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


def prebuilt_copy(cache_dir: Path | str, name: str, fmi_version: int, step: float,
                  windows: bool = False) -> Path | None:
    """The catalog FMU ``name`` kept from a build of the current files, None if none is."""
    return prebuilt_entry(cache_dir, name, fmi_version, step, windows).get()


def keep_prebuilt(path: Path, cache_dir: Path | str, name: str, fmi_version: int, step: float,
                  windows: bool = False) -> None:
    """Keep the FMU ``path`` as the catalog FMU ``name`` built from the current files."""
    prebuilt_entry(cache_dir, name, fmi_version, step, windows).put_file(path)


# -- generated specs -------------------------------------------------------------------------

def _spec_entry(cache_dir: Path | str, name: str, key: str) -> cache.Entry:
    return cache.entry(cache_dir, f"spec-{name}", key, ".json")


def kept_spec(cache_dir: Path | str, name: str, key: str) -> FmuSpec | None:
    """The spec of FMU ``name`` kept under ``key``, None if none is (one this version does not
    read is discarded)."""
    kept = _spec_entry(cache_dir, name, key)
    found = kept.get()
    if found is None:
        return None
    spec = spec_from_json(found.read_bytes())
    if spec is None:
        kept.discard("not a spec this version reads")
    return spec


def keep_spec(cache_dir: Path | str, name: str, key: str, spec: FmuSpec) -> None:
    """Keep ``spec`` under ``key``, unless it does not read back exactly as it is."""
    data = spec_to_json(spec)
    if data is not None:
        _spec_entry(cache_dir, name, key).put_bytes(data)
