"""The system C compiler: finding it, naming it (for build caches) and probing libmvec.

Both C back ends build with it: the native loop (a shared library loaded through ctypes) and
the FMUs (a binary inside the archive). A build cache keys on :func:`compiler_identity`.
"""

from __future__ import annotations

import os
import platform
import shutil
import subprocess
import tempfile
from functools import lru_cache
from pathlib import Path

from cpgblocks.core.atomic import atomic_path
from cpgblocks.paths import FMUS_DIR


def find_compiler() -> str | None:
    """``$CC``, else the first of cc, gcc, clang on the PATH; None if there is none."""
    cands = [os.environ["CC"]] if os.environ.get("CC") else ["cc", "gcc", "clang"]
    for c in cands:
        path = shutil.which(c)
        if path:
            return path
    return None


@lru_cache(maxsize=8)
def compiler_identity(cc: str) -> str | None:
    """The first line of ``cc --version`` (None if ``cc`` does not run)."""
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30,
                             check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.splitlines()[0] if out.stdout else cc


@lru_cache(maxsize=8)
def native_target(cc: str) -> str:
    """What ``-march=native`` resolves to here, with the machine and OS: a library built for
    this CPU must never be loaded on another."""
    try:
        probe = subprocess.run([cc, "-march=native", "-Q", "--help=target"],
                               capture_output=True, text=True, timeout=30)
        march = [ln.strip() for ln in probe.stdout.splitlines()
                 if ln.strip().startswith("-march=")]
    except (OSError, subprocess.SubprocessError):
        march = []
    return f"{' '.join(march)}|{platform.machine()}|{platform.system()}"


#: A C file that links only where libmvec's vector exp does.
MVEC_PROBE = FMUS_DIR / "native" / "mvec_probe.c"


def compiler_env(folder: Path | str) -> dict[str, str]:
    """The environment of a compiler run inside a build's own ``folder``: gcc and its
    assembler and linker put their temporaries (``ccXXXXXX.s``, ``.o``, ``.res``) in
    ``$TMPDIR``, here ``folder/tmp``, so a killed build leaves them in its folder, which the
    build removes and the next one removes if the owner is gone
    (:func:`cpgblocks.core.cache.clean_stale`), never in the system's temporary folder."""
    tmp = Path(folder) / "tmp"
    tmp.mkdir(exist_ok=True)
    return dict(os.environ, TMPDIR=str(tmp))


@lru_cache(maxsize=4)
def vector_exp_flags(cc: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(compile flags, libraries) for libmvec's vector exp in the shipped binary (x86-64 glibc),
    or ((), ()) where it does not link. Sources rebuilt from ``buildDescription.xml`` use scalar
    exp (no CPG_LIBMVEC), so they need nothing beyond libm."""
    if platform.machine() not in ("x86_64", "AMD64"):
        return (), ()
    with tempfile.TemporaryDirectory(prefix="mvec-") as tmp:
        src = Path(tmp) / "probe.c"
        src.write_text(MVEC_PROBE.read_text())
        try:
            res = subprocess.run([cc, "-shared", "-fPIC", "-o", str(Path(tmp) / "p.so"), str(src),
                                  "-Wl,--no-undefined", "-lmvec"], capture_output=True, timeout=60,
                                 env=compiler_env(tmp))
        except (OSError, subprocess.SubprocessError):
            return (), ()
    return (("-DCPG_LIBMVEC",), ("mvec",)) if res.returncode == 0 else ((), ())


def publish(built: Path, cached: Path) -> None:
    """Copy ``built`` to ``cached`` atomically: a reader sees the old file or the whole new one,
    never a part (concurrent builds of the same key race harmlessly)."""
    with atomic_path(cached) as part:
        shutil.copyfile(built, part)
