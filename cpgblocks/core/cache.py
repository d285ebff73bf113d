"""Build caches that verify what they load: one key-to-path mapping for every cached artefact.

The native libraries and their generated C, the FMU build's objects, packed FMUs, catalog FMUs
and generated specs are all kept here. An entry is a folder ``ROOT/NAME-KEY/`` holding the
payload ``NAME.SUFFIX`` and ``entry.json`` (the key, the payload's size and SHA-256). It is
filled under a private temporary name and published with one ``rename``: a reader sees a whole
entry or none, and of two concurrent writers of one key the first wins. Before use an entry is
checked (key, size, hash, and an optional check of the payload's bytes); an entry that fails, or
whose payload fails to load, is removed with one INFO line naming it and is rebuilt by the
caller. Temporary build folders (:func:`build_folder`) carry their owner's pid, and those of a
process that is gone are removed on the next start (:func:`clean_stale`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger(__name__)

META = "entry.json"
#: Marker of a temporary build folder: ``PREFIX-<pid>-<random>``.
_OWNED = re.compile(r"-(\d+)-[^-]+$")


def _digest(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


@dataclass(frozen=True)
class Entry:
    """One cache entry: ``folder/NAME-KEY/NAME.SUFFIX`` with its ``entry.json``."""

    folder: Path
    name: str
    key: str
    suffix: str

    @property
    def home(self) -> Path:
        return self.folder / f"{self.name}-{self.key}"

    @property
    def path(self) -> Path:
        """Where the payload is once the entry is published."""
        return self.home / f"{self.name}{self.suffix}"

    def problem(self, check: Callable[[Path], str | None] | None = None) -> str | None:
        """Why the published entry cannot be used (None: it can)."""
        try:
            meta = json.loads((self.home / META).read_text(encoding="utf-8"))
            size = self.path.stat().st_size
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            return f"unreadable ({type(exc).__name__})"
        if not isinstance(meta, dict) or meta.get("key") != self.key:
            return "recorded under another key"
        if meta.get("size") != size:
            return f"{size} bytes where {meta.get('size')} were written"
        if meta.get("sha256") != _digest(self.path):
            return "content differs from what was written"
        return check(self.path) if check else None

    def get(self, check: Callable[[Path], str | None] | None = None) -> Path | None:
        """The payload's path if the entry exists and passes its checks; a failing entry is
        removed (one INFO line) and None returned, so the caller rebuilds it."""
        if not self.home.exists():
            return None
        why = self.problem(check)
        if why is None:
            return self.path
        self.discard(why)
        return None

    def discard(self, why: str) -> None:
        """Remove the entry (renamed aside first: a concurrent reader sees it whole or gone)."""
        aside = self.folder / f".{self.home.name}.{os.getpid()}.discarded"
        try:
            os.replace(self.home, aside) if self.home.is_dir() else self.home.unlink()
        except FileNotFoundError:
            return
        except OSError as exc:
            log.info("cache: cannot remove %s (%s): %s", self.home, why, exc)
            return
        shutil.rmtree(aside, ignore_errors=True)
        log.info("cache: removed %s (%s); rebuilding it", self.path, why)

    def put(self, fill: Callable[[Path], None]) -> Path:
        """Publish the payload ``fill(path)`` writes; returns the payload's path."""
        self.folder.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{self.home.name}-{os.getpid()}-",
                                    dir=self.folder))
        try:
            payload = tmp / self.path.name
            fill(payload)
            meta = {"key": self.key, "size": payload.stat().st_size,
                    "sha256": _digest(payload)}
            (tmp / META).write_text(json.dumps(meta), encoding="utf-8")
            try:
                os.rename(tmp, self.home)
            except OSError:
                if not self.home.is_dir():  # not a concurrent writer's entry: a real failure
                    raise
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return self.path

    def put_file(self, src: Path) -> Path:
        return self.put(lambda p: shutil.copyfile(src, p))

    def put_bytes(self, data: bytes) -> Path:
        return self.put(lambda p: p.write_bytes(data))


def entry(folder: Path | str, name: str, key: str, suffix: str) -> Entry:
    """The entry of ``name`` under ``key`` in the cache folder ``folder``."""
    return Entry(Path(folder), name, key, suffix)


def _owner_gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # alive, another user's
        return False
    return False


def clean_stale(folder: Path | str, prefix: str) -> None:
    """Remove ``folder``'s temporary build folders ``PREFIX-<pid>-*`` (and the hidden ones of
    :meth:`Entry.put`) whose owner process is gone: left by a killed build."""
    folder = Path(folder)
    if not folder.is_dir():
        return
    for p in folder.iterdir():
        if not (p.name.startswith(prefix) or p.name.startswith(".")):
            continue
        m = _OWNED.search(p.name) or re.search(r"\.(\d+)\.discarded$", p.name)
        if m and p.is_dir() and _owner_gone(int(m.group(1))):
            shutil.rmtree(p, ignore_errors=True)
            log.info("cache: removed %s, left by a build that was stopped", p)


@contextlib.contextmanager
def build_folder(folder: Path | str, prefix: str) -> Iterator[Path]:
    """A temporary folder ``folder/PREFIX-<pid>-*`` for one build, removed afterwards; those
    of killed builds are removed first."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    clean_stale(folder, prefix)
    with tempfile.TemporaryDirectory(prefix=f"{prefix}-{os.getpid()}-", dir=folder) as tmp:
        yield Path(tmp)
