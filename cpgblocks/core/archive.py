"""Archives from elsewhere (FMUs, SSPs) extracted as hostile input.

:func:`extract` refuses, before writing anything, an entry with an absolute path, a drive or a
``..`` component, a link or any other special file, and an archive whose entries declare more
than the size or count limits; while writing, it counts the bytes actually inflated (a zip may
lie about its sizes) and stops at the limit. On any failure (a refused entry, a full disk, a
corrupt member, an interrupt) it removes everything it extracted and raises one
:class:`ArchiveError` naming the archive, the entry and the limit with how to raise it.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
import zipfile
from pathlib import Path, PurePosixPath

from cpgblocks.core.errors import FmuError

#: Default limits, overridable per call or by these environment variables.
MAX_BYTES_ENV, MAX_ENTRIES_ENV = "CPGBLOCKS_ARCHIVE_MAX_BYTES", "CPGBLOCKS_ARCHIVE_MAX_ENTRIES"
MAX_BYTES = 512 * 2 ** 20
MAX_ENTRIES = 10_000


class ArchiveError(FmuError):
    """An archive refused or failed while it was extracted (nothing of it is left)."""


def _limit(value: int | None, env: str, default: int) -> int:
    if value is not None:
        return int(value)
    text = os.environ.get(env)
    if text is None:
        return default
    try:
        return int(text)
    except ValueError:
        raise ArchiveError(f"{env} = {text!r} is not a whole number of "
                           f"{'bytes' if env == MAX_BYTES_ENV else 'entries'}") from None


def entry_problem(info: zipfile.ZipInfo) -> str | None:
    """Why an archive entry may not be extracted (None: it may)."""
    name = info.filename
    kind = stat.S_IFMT(info.external_attr >> 16)  # 0: no type recorded (permissions only)
    if kind not in (0, stat.S_IFREG, stat.S_IFDIR):
        return "is a link or a special file"
    if "\\" in name or name.startswith("/") or (len(name) > 1 and name[1] == ":"):
        return "has an absolute path"
    if ".." in PurePosixPath(name).parts:
        return "points outside the archive ('..')"
    return None


def _copy(zf: zipfile.ZipFile, info: zipfile.ZipInfo, dest: Path, budget: list[int],
          what: str, max_bytes: int) -> None:
    with zf.open(info) as src, open(dest, "wb") as out:
        while block := src.read(1 << 20):
            budget[0] -= len(block)
            if budget[0] < 0:
                raise ArchiveError(f"{what}: more than {max_bytes} bytes once extracted (at "
                                   f"{info.filename!r}); set {MAX_BYTES_ENV} to allow more")
            out.write(block)


def _check_all(zf: zipfile.ZipFile, what: str, max_bytes: int, max_entries: int) -> None:
    infos = zf.infolist()
    if len(infos) > max_entries:
        raise ArchiveError(f"{what}: {len(infos)} entries, more than {max_entries}; set "
                           f"{MAX_ENTRIES_ENV} to allow more")
    for info in infos:
        why = entry_problem(info)
        if why:
            raise ArchiveError(f"{what}: entry {info.filename!r} {why}; refused")
    declared = sum(i.file_size for i in infos)
    if declared > max_bytes:
        raise ArchiveError(f"{what}: {declared} bytes once extracted, more than {max_bytes}; "
                           f"set {MAX_BYTES_ENV} to allow more")


def extract(archive: str | Path, target: str | Path | None = None, *, what: str | None = None,
            prefix: str = "cpgblocks-", max_bytes: int | None = None,
            max_entries: int | None = None) -> Path:
    """Extract ``archive`` into ``target`` (default: a new temporary folder named ``PREFIX*``)
    and return the folder. Refused entries, limits and failures: see the module docstring."""
    what = what or str(archive)
    max_bytes = _limit(max_bytes, MAX_BYTES_ENV, MAX_BYTES)
    max_entries = _limit(max_entries, MAX_ENTRIES_ENV, MAX_ENTRIES)
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ArchiveError(f"{what}: not a readable zip archive ({exc})") from None
    with zf:
        _check_all(zf, what, max_bytes, max_entries)
        fresh = target is None or not Path(target).exists()
        root = Path(tempfile.mkdtemp(prefix=prefix)) if target is None else Path(target)
        root.mkdir(parents=True, exist_ok=True)
        written: list[Path] = []
        try:
            _extract_all(zf, root.resolve(), written, what, max_bytes)
        except BaseException as exc:
            _remove(root if fresh else None, written)
            if isinstance(exc, (OSError, zipfile.BadZipFile, EOFError, RuntimeError)):
                raise ArchiveError(f"{what}: extracting into {root} failed: {exc} (nothing "
                                   "of it was kept)") from None
            raise
    return root


def _extract_all(zf: zipfile.ZipFile, root: Path, written: list[Path], what: str,
                 max_bytes: int) -> None:
    budget = [max_bytes]
    for info in zf.infolist():
        dest = (root / info.filename).resolve()
        if root != dest and root not in dest.parents:
            raise ArchiveError(f"{what}: entry {info.filename!r} resolves outside the "
                               "target folder; refused")
        if info.is_dir():
            if not dest.exists():
                dest.mkdir(parents=True)
                written.append(dest)
            continue
        for parent in reversed(dest.parents):
            if root in parent.parents and not parent.exists():
                parent.mkdir()
                written.append(parent)
        written.append(dest)
        _copy(zf, info, dest, budget, what, max_bytes)


def _remove(root: Path | None, written: list[Path]) -> None:
    if root is not None:
        shutil.rmtree(root, ignore_errors=True)
        return
    for p in reversed(written):
        with contextlib.suppress(OSError):
            p.rmdir() if p.is_dir() and not p.is_symlink() else p.unlink()
