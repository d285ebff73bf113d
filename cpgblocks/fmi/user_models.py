"""The user models exported into an FMU folder, so ``fmu check`` can compare them.

``cpgblocks fmu build --model MODEL --name NAME`` records, in ``DIR/models.json``, how NAME was
made (the model reference with its file made absolute, the working directory it was built from,
its ``--set`` settings and the step), so it names the same model from anywhere.

The record is data, never code to run: ``cpgblocks fmu check`` rebuilds a recorded model (and
compares the FMU with it, as it does for catalog entries) only when the user names it on the
command line (``--model MODEL``) or asks for every recorded one (``--rebuild-recorded``, for
folders one trusts). A file planted in an output folder thereby cannot make the check import and
call what it names.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None

from cpgblocks.core import atomic
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import UsageError
from cpgblocks.core.model_ref import absolute_ref, load_model

FILE = "models.json"


@dataclass(frozen=True)
class UserModel:
    model: str
    settings: tuple[str, ...]
    step: float
    cwd: str = ""

    def diagram(self) -> Diagram:
        """The recorded diagram: imports the model (call only for a model the user named)."""
        if self.cwd and self.cwd not in sys.path:  # where a module reference was found
            sys.path.append(self.cwd)
        return load_model(self.model, self.settings)

    def named_by(self, ref: str) -> bool:
        """Whether the user's reference ``ref`` names this record's model."""
        return absolute_ref(ref) == absolute_ref(self.model)


def read(folder: Path) -> dict[str, UserModel]:
    """The user models recorded in ``folder`` (none if there is no record)."""
    path = folder / FILE
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return {name: UserModel(str(e["model"]), tuple(map(str, e["set"])), float(e["step"]),
                                str(e.get("cwd", "")))
                for name, e in data.items()}
    except (ValueError, TypeError, KeyError, AttributeError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path} is not a record written by 'cpgblocks fmu build --model' "
                         f"({type(exc).__name__}: {exc}); delete it and build again") from None


def record(folder: Path, name: str, model: str, settings, step: float) -> Path:
    """Add or replace ``name`` in ``folder``'s record. Builds into one folder at once each
    add their own: the read and the write hold a lock on the folder."""
    with _locked(folder):
        entries = {n: {"model": m.model, "set": list(m.settings), "step": m.step, "cwd": m.cwd}
                   for n, m in read(folder).items()}
        entries[name] = {"model": absolute_ref(model), "set": list(settings), "step": step,
                         "cwd": str(Path.cwd().resolve())}
        return atomic.write_text(folder / FILE, json.dumps(entries, indent=1, sort_keys=True))


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """An exclusive ``flock`` on ``folder`` itself (no lock file left behind; the record is
    replaced by a rename, so locking the file would not hold). Where there is no ``fcntl``
    (Windows), nothing."""
    if fcntl is None:
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock
