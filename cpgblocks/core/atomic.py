"""Files written whole or not at all.

Every file the project writes goes through :func:`atomic_path`: the writer fills a temporary
name in the same folder (same file system), which is then renamed over the target
(``os.replace``, atomic on POSIX and Windows). An interrupt, a kill or an error while writing
leaves the previous file untouched and no half-written one; the temporary file is removed on
error. The temporary name keeps the target's suffix, so writers that pick a format from it
(``np.savez``, ``savefig``) behave as for the target.

A target that is a symbolic link is written where the link points (the link stays a link); a
target that is a folder, a parent that is a file, a full or read-only disk are one
:class:`~cpgblocks.core.errors.WriteError` naming the path and saying the previous file is kept.
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Iterator
from pathlib import Path

from cpgblocks.core.errors import WriteError

__all__ = ["atomic_path", "is_temporary", "resolve_target", "temporary_name", "write_bytes",
           "write_text"]

#: Errors of the destination itself (not of what the writer reads): reported as WriteError.
DISK_ERRORS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG, errno.EACCES, errno.EPERM)

#: Marker in the temporary names (``.NAME.<pid>.part.SUFFIX``).
PART = ".part"


def temporary_name(path: Path) -> Path:
    """The temporary sibling of ``path`` used while it is written."""
    return path.with_name(f".{path.stem}.{os.getpid()}{PART}{path.suffix}")


def is_temporary(path: Path) -> bool:
    """Whether ``path`` is a leftover temporary file of :func:`atomic_path`."""
    return path.name.startswith(".") and PART in path.name


def resolve_target(path: str | Path) -> Path:
    """``path``, or where it points if it is a symbolic link (written there, the link kept)."""
    path = Path(path)
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def _kept(path: Path) -> str:
    return f"the previous {path.name} is kept" if path.exists() else "nothing was written"


def make_folder(folder: Path, what: Path) -> None:
    """Create ``folder`` (for writing ``what``), or a WriteError naming the obstacle."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        blocker = next((p for p in [folder, *folder.parents] if p.exists() and not p.is_dir()),
                       folder)
        raise WriteError(f"cannot write {what}: {blocker} is a file, not a folder") from None
    except OSError as exc:
        raise WriteError(f"cannot write {what}: creating {folder} failed: "
                         f"{exc.strerror or exc}") from None


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write; on success it becomes ``path``, on error it is removed.

    The parent folder is created if needed.
    """
    path = resolve_target(path)
    make_folder(path.parent, path)
    if path.is_dir():
        raise WriteError(f"cannot write {path}: it is a folder")
    tmp = temporary_name(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, WriteError) or exc.errno not in DISK_ERRORS:
            raise
        raise WriteError(f"cannot write {path}: {exc.strerror}; {_kept(path)}") from exc
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically; returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding=encoding)
    return Path(path)


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)
