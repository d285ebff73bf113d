"""An output folder that always holds one complete run.

A run writes its files into a private staging folder next to the target
(``.NAME.staging-<pid>``); :meth:`RunFolder.commit` writes the manifest ``run.json`` last (what
ran, when, with which options, which files) and swaps the staging folder in for the target in
one rename (Linux ``renameat2(RENAME_EXCHANGE)``; elsewhere two renames). The target is thus
either the previous complete run or the new one, never a mix: files of the older run that the
new one does not write are gone with it. An interrupted run leaves the target untouched and its
staging folder is removed (a killed run's staging folder is removed by the next run).

A previous folder that does not look like a run (no ``run.json`` and no ``metrics.json``, but
other files) is not deleted: it is moved aside to ``NAME.previous-<time>`` with a warning.
"""

from __future__ import annotations

import contextlib
import ctypes
import datetime as _dt
import json
import logging
import os
import shutil
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cpgblocks.core.atomic import DISK_ERRORS, make_folder, resolve_target, write_text
from cpgblocks.core.errors import CpgBlocksError, WriteError

log = logging.getLogger(__name__)

__all__ = ["MANIFEST", "RunFolder", "now", "public_options", "write_manifest"]

MANIFEST = "run.json"
#: Files that mark a folder as a run of this project (safe to replace).
RUN_MARKERS = (MANIFEST, "metrics.json")
#: Option names whose values never go into a manifest.
SECRET_WORDS = ("token", "password", "secret", "credential")


def public_options(options: Mapping[str, Any]) -> dict:
    """``options`` as JSON-able values, without anything that looks like a credential."""
    out = {}
    for k, v in options.items():
        if any(w in k.lower() for w in SECRET_WORDS) or callable(v):
            continue
        out[k] = v if isinstance(v, (str, int, float, bool, type(None))) else str(v)
    return out


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


class RunFolder:
    """``with RunFolder(path, "experiment frequency", options) as run:`` write files under
    ``run.staging`` (or ``run.file(name)``), then ``run.commit()``; leaving the block without a
    commit discards the staging folder."""

    def __init__(self, path: str | Path, command: str, options: Mapping[str, Any] | None = None):
        self.path = resolve_target(path)  # a link to a run folder: the run goes where it points
        self.command = command
        self.options = public_options(options or {})
        self.staging = self.path.with_name(f".{self.path.name}.staging-{os.getpid()}")
        self.started = _now()
        self.committed: Path | None = None

    def __enter__(self) -> RunFolder:
        if self.path.exists() and not self.path.is_dir():
            raise CpgBlocksError(f"output {self.path} is a file; the run needs a folder there "
                                 "(remove the file or choose another output folder)")
        make_folder(self.path.parent, self.path)
        self._remove_dead_stagings()
        try:
            if self.staging.exists():
                shutil.rmtree(self.staging)
            self.staging.mkdir()
        except OSError as exc:
            raise WriteError(f"cannot write the run into {self.path.parent}: "
                             f"{exc.strerror or exc}; {self._kept()}") from None
        return self

    def _kept(self) -> str:
        return (f"the previous run in {self.path} is kept" if self.path.exists()
                else "nothing was written")

    def __exit__(self, kind, exc, tb) -> bool:
        if self.staging.exists():
            shutil.rmtree(self.staging, ignore_errors=True)
        if isinstance(exc, OSError) and self.committed is None and (
                isinstance(exc, WriteError) or exc.errno in DISK_ERRORS):
            cause = exc.__cause__ if isinstance(exc, WriteError) else exc
            reason = getattr(cause, "strerror", None) or str(exc)
            raise WriteError(f"cannot write the run into {self.path}: {reason}; "
                             f"{self._kept()}") from exc
        return False

    def file(self, name: str) -> Path:
        """Where to write ``name`` of this run."""
        return self.staging / name

    def commit(self, extra: Mapping[str, Any] | None = None, partial: bool = False) -> Path:
        """Write ``run.json`` last and put the run in place; returns its folder.

        ``partial``: the run was cut short; it goes to ``NAME.partial`` (marked so in the
        manifest) and the target keeps the previous complete run.
        """
        write_manifest(self.staging, self.command, self.options, self.started,
                       {"complete": not partial, **dict(extra or {})})
        target = self.path.with_name(self.path.name + ".partial") if partial else self.path
        _swap_in(self.staging, target)
        self.committed = target
        return target

    def _remove_dead_stagings(self) -> None:
        for p in self.path.parent.glob(f".{self.path.name}.staging-*"):
            pid = p.name.rsplit("-", 1)[-1]
            if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
                shutil.rmtree(p, ignore_errors=True)


def write_manifest(folder: Path, command: str, options: Mapping[str, Any], started: str,
                   extra: Mapping[str, Any] | None = None) -> Path:
    """Write ``folder/run.json`` (atomically): the command, its start and end, its options
    (credentials left out) and every file under ``folder``; returns its path."""
    files = sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                   if p.is_file() and p.name != MANIFEST)
    manifest = {
        "command": command,
        "started": started,
        "finished": _now(),
        "options": public_options(options),
        "files": files,
        "python": sys.version.split()[0],
        **dict(extra or {}),
    }
    return write_text(folder / MANIFEST, json.dumps(manifest, indent=2) + "\n")


def now() -> str:
    """The current UTC time as ISO 8601 (the manifest's time stamps)."""
    return _now()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _swap_in(new: Path, target: Path) -> None:
    """Put folder ``new`` at ``target``; the folder that was there is removed (or kept aside)."""
    if not target.exists():
        os.rename(new, target)
        return
    if _exchange(new, target):
        old = new  # after the exchange ``new`` names the previous run
    else:
        old = target.with_name(f".{target.name}.old-{os.getpid()}")
        os.rename(target, old)
        os.rename(new, target)
    if any((old / m).exists() for m in RUN_MARKERS) or not any(old.iterdir()):
        shutil.rmtree(old, ignore_errors=True)
    else:
        aside = target.with_name(
            f"{target.name}.previous-{_dt.datetime.now():%Y%m%dT%H%M%S}")
        os.rename(old, aside)
        log.warning("output folder %s held files of no run; they were moved to %s", target,
                    aside)


def _exchange(a: Path, b: Path) -> bool:
    """Atomically exchange two paths (Linux renameat2 RENAME_EXCHANGE); False if unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        at_fdcwd, rename_exchange = -100, 2
        rc = libc.renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
        return rc == 0
    return False
