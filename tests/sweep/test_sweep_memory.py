"""The sweep's memory estimate counts every element of a vector-valued recorded signal."""

from __future__ import annotations

import pytest

from cpgblocks.cli import main
from cpgblocks.core.errors import ParameterError
from cpgblocks.sweep import (
    ModelSpec,
    estimate_bytes,
    memory,
    recorded_values,
    run_sweep,
    samples_of,
)

VECTOR = ModelSpec("tests_sweep_models:three_outputs")


def test_a_vector_signal_counts_its_elements():
    assert recorded_values(VECTOR, 1e-3, ["s.y"]) == 3  # s.y[0], s.y[1], s.y[2]
    assert recorded_values(VECTOR, 1e-3, ["s.y", "s.x0"]) == 4
    assert recorded_values(VECTOR, 1e-3, []) == 6  # both states, the constant, s.y


def test_a_sweep_of_a_vector_signal_too_large_for_its_memory_is_refused(monkeypatch):
    n, samples = 200, samples_of(1.0, 1e-3, 1)
    # room for one value per sample, not for three
    room = int(estimate_bytes(n, 1, 2, samples) / 0.8)
    monkeypatch.setattr(memory, "available_memory", lambda: room)
    points = [{"one.value": 1.0 + i / n} for i in range(n)]
    with pytest.raises(ParameterError, match="200 points × 3 recorded values"):
        run_sweep(VECTOR, points, t_end=1.0, dt=1e-3, inputs={}, record=["s.y"], workers=1,
                  progress=False)
    small = run_sweep(VECTOR, points[:2], t_end=1.0, dt=1e-3, inputs={}, record=["s.y"],
                      workers=1, progress=False)
    assert small["s.y"].shape == (2, samples, 3)  # what the estimate counted


def test_the_command_line_counts_the_elements_before_building_the_points(monkeypatch, capsys,
                                                                         tmp_path):
    samples = samples_of(1.0, 1e-3, 1)
    monkeypatch.setattr(memory, "available_memory",
                        lambda: int(estimate_bytes(100, 1, 2, samples) / 0.8))
    code = main(["sweep", "--model", "tests_sweep_models:three_outputs", "--param",
                 "one.value=1:2:100", "--record", "s.y", "--t-end", "1", "--dt", "0.001",
                 "--record-every", "1", "--workers", "1", "--out", str(tmp_path / "s.npz"),
                 "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1 and "100 points × 3 recorded values" in err
    assert not (tmp_path / "s.npz").exists()
