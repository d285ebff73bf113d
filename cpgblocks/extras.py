"""The optional extras of ``pyproject.toml``, each checked here and nowhere else.

A module that needs an extra gets it from :func:`require` (or :func:`lazy`, which defers that
to the first use, so that the module and the CLI import without the extra), which imports it or
raises
:class:`~cpgblocks.core.errors.MissingExtraError` naming the extra to install, e.g.
``pip install 'cpgblocks[vision]'``. numpy, scipy, sympy, control, fmpy and matplotlib are
required dependencies and are imported plainly.
"""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType

from cpgblocks.core import results
from cpgblocks.core.errors import MissingExtraError

#: Extra name (as in ``pyproject.toml``) -> (what it provides, its importable modules).
EXTRAS: dict[str, tuple[str, tuple[str, ...]]] = {
    "vision": ("the hand tracker and video I/O (OpenCV)", ("cv2",)),
    "pybullet": ("the PyBullet simulation of Pepper's arm", ("pybullet",)),
    "naoqi": ("the NAOqi robot and camera connection", ("qi",)),
    "dask": ("sweeps on a Dask cluster", ("dask", "distributed")),
    "pandas": ("results as a pandas DataFrame (SimResult.to_pandas)", ("pandas",)),
}


def _modules(extra: str) -> tuple[str, tuple[str, ...]]:
    try:
        return EXTRAS[extra]
    except KeyError:
        raise ValueError(f"unknown extra {extra!r}; known: {', '.join(EXTRAS)}") from None


def require(extra: str, module: str | None = None) -> ModuleType:
    """Import ``module`` (default: the extra's first module) of ``extra``, or raise
    :class:`MissingExtraError` saying what to install."""
    what, modules = _modules(extra)
    name = module or modules[0]
    if name not in modules:
        raise ValueError(f"extra {extra!r} provides {', '.join(modules)}, not {name!r}")
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        raise MissingExtraError(
            f"{what} needs the '{extra}' extra, which is not installed ({exc}); "
            f"install it with: pip install 'cpgblocks[{extra}]'"
        ) from None


class LazyExtra(ModuleType):
    """A stand-in for a module of an extra that imports it (through :func:`require`) on first
    use, so that importing the module that holds it never needs the extra."""

    def __init__(self, extra: str, module: str | None = None):
        what, modules = _modules(extra)
        super().__init__(module or modules[0], what)
        self._extra, self._module = extra, module

    def __getattr__(self, attr: str):
        return getattr(require(self._extra, self._module), attr)


def lazy(extra: str, module: str | None = None) -> ModuleType:
    """``module`` of ``extra`` (default: its first), imported when first used."""
    return LazyExtra(extra, module)


def available(extra: str) -> bool:
    """Whether every module of ``extra`` can be found (none is imported)."""
    return all(importlib.util.find_spec(m) is not None for m in _modules(extra)[1])


# Core sits beside this module in the base layer and cannot import it (this module imports
# core's errors): SimResult.to_pandas gets pandas through the check installed here.
results.use_extras(require)
