"""Shared fixtures: FMUs are built once per session (and cached across sessions by content)."""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

from cpgblocks.fmi.build import build_fmu
from cpgblocks.fmi.catalog import entry
from cpgblocks.fmi.export import diagram_spec
from cpgblocks.fmi.spec import FMUS_DIR
from cpgblocks.fmi.testmodels import oscillator

OUT = FMUS_DIR / "build" / "tests"


@functools.cache
def _compiled(name: str):
    return entry(name).make().compile(dt=1e-3)


@functools.cache
def _spec(name: str):
    if name == "Oscillator":
        return oscillator()
    c = _compiled(name)
    return diagram_spec(c.diagram, name, entry(name).step, compiled=c)


@functools.cache
def _fmu(name: str, version: int) -> Path:
    return build_fmu(_spec(name), version, OUT / f"fmi{version}" / f"{name}.fmu")


@pytest.fixture(scope="session")
def fmu():
    """``fmu(name, version)`` -> path of the built FMU (catalog names and ``Oscillator``)."""
    return _fmu


@pytest.fixture(scope="session")
def spec():
    return _spec


@pytest.fixture(scope="session")
def compiled():
    """``compiled(name)`` -> the catalog entry's CompiledDiagram at dt = 1 ms."""
    return _compiled
