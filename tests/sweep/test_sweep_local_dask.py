"""Sweeps: grid/random points, local processes vs in-process vs a Dask LocalCluster."""

from __future__ import annotations

import numpy as np
import pytest

from cpgblocks.core.errors import ParameterError, UsageError
from cpgblocks.sweep import ModelSpec, grid, random_points, run_sweep

RS = ModelSpec("cpgblocks.controllers.reference:forced_rs_pair", {"sigma_s": 10.0})
T = np.linspace(0.0, 2.0, 401)
FORCING = {"F": (T, np.sin(2 * np.pi * 0.5 * T))}


def _run(points, **kw):
    opts = dict(t_end=2.0, dt=1e-3, inputs=FORCING, record=["VE", "VF"], record_every=10,
                progress=False)
    opts.update(kw)
    return run_sweep(RS, points, **opts)


def test_grid_and_random_points():
    pts = grid({"E.tau_m": [0.3, 0.4], "Fl.tau_m": [0.3, 0.35, 0.4]})
    assert len(pts) == 6
    assert pts[1] == {"E.tau_m": 0.3, "Fl.tau_m": 0.35}
    rnd = random_points(5, {"E.tau_m": (0.3, 0.4)}, seed=3, fixed={"scenario": "frequency"})
    assert len(rnd) == 5 and all(0.3 <= p["E.tau_m"] <= 0.4 for p in rnd)
    assert rnd == random_points(5, {"E.tau_m": (0.3, 0.4)}, seed=3,
                                fixed={"scenario": "frequency"})
    with pytest.raises(ParameterError, match="axis 'x' has no values"):
        grid({"x": []})
    with pytest.raises(ParameterError, match="positive integer"):
        random_points(0, {"E.tau_m": (0.3, 0.4)})


def test_points_equal_single_simulations():
    from cpgblocks.controllers.reference import forced_rs_pair

    pts = grid({"E.tau_m": [0.3, 0.45]})
    res = _run(pts, workers=1)
    assert res["VE"].shape == (2, 201)
    c = forced_rs_pair().compile()
    one = c.simulate(2.0, 1e-3, inputs=FORCING, params={"E.tau_m": 0.45}, record=["VE"],
                     record_every=10)
    np.testing.assert_allclose(res["VE"][1], one["VE"], rtol=0, atol=1e-13)
    np.testing.assert_array_equal(res.time, one.time)


def test_local_processes_and_dask_give_identical_results():
    distributed = pytest.importorskip("distributed")
    pts = random_points(24, {"E.tau_m": (0.25, 0.5), "Fl.tau_m": (0.25, 0.5)}, seed=1)
    serial = _run(pts, workers=1)
    local = _run(pts, workers=2, chunk_size=5)
    assert len(local.chunks) == 5
    np.testing.assert_array_equal(local["VE"], serial["VE"])
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        on_dask = _run(pts, scheduler=client, chunk_size=5)
        by_address = _run(pts, scheduler=cluster.scheduler_address, chunk_size=7)
    np.testing.assert_array_equal(on_dask["VE"], serial["VE"])
    np.testing.assert_array_equal(on_dask["VF"], serial["VF"])
    np.testing.assert_array_equal(by_address["VE"], serial["VE"])


def test_metrics_function_reduces_each_batch():
    pts = grid({"E.tau_m": [0.3, 0.35, 0.4]})
    res = _run(pts, workers=1, metrics="tests_sweep_metrics:peak_to_peak")
    assert set(res.values) == {"ptp"}
    full = _run(pts, workers=1)
    np.testing.assert_allclose(res["ptp"], np.ptp(full["VE"], axis=1))


def test_checkpoint_of_another_sweep_is_refused(tmp_path):
    _run(grid({"E.tau_m": [0.3]}), workers=1, checkpoint=tmp_path)
    with pytest.raises(ParameterError, match="holds another sweep"):
        _run(grid({"E.tau_m": [0.4]}), workers=1, checkpoint=tmp_path)


def test_bad_arguments():
    with pytest.raises(ParameterError, match="no points"):
        _run([])
    with pytest.raises(ParameterError, match="workers = 0"):
        _run(grid({"E.tau_m": [0.3]}), workers=0)
    with pytest.raises(UsageError, match="no module named 'nowhere'"):
        run_sweep("nowhere.module:f", [{}], t_end=1.0, dt=1e-3, inputs={}, workers=1,
                  progress=False)


def test_scenario_points_equal_single_runs_on_their_own_inputs():
    """A chunk's inputs are built at once (one array for F_H and F_V of the frequency scenario,
    every column gridded together); each point still equals its single run on inputs built
    point by point from ``hand_trajectory``."""
    from cpgblocks.controllers.pepper_left_arm import pepper_left_arm
    from cpgblocks.scenarios import ScenarioOptions, hand_trajectory

    spec = ModelSpec("cpgblocks.controllers.pepper_left_arm:pepper_left_arm", {})
    pts = random_points(6, {"cpg1.E.tau_m": (0.3, 0.4), "scenario.frequency_hz": (0.3, 0.6)},
                        seed=4, fixed={"scenario": "frequency"})
    pts[5]["scenario"] = "infinity"  # a chunk of two scenarios: F_V is not F_H
    res = run_sweep(spec, pts, t_end=3.0, dt=0.01, record=["pos_LShoulderRoll"],
                    record_every=10, workers=1, chunk_size=3, progress=False)
    c = pepper_left_arm().compile(dt=0.01)
    t = np.arange(302) * 0.01
    for b in (0, 4, 5):
        opts = ScenarioOptions(frequency_hz=pts[b]["scenario.frequency_hz"], duration=3.0)
        fh, fv = hand_trajectory(pts[b]["scenario"], t, opts)
        one = c.simulate(3.0, 0.01, inputs={"F_H": (t, fh), "F_V": (t, fv)},
                         params={"cpg1.E.tau_m": pts[b]["cpg1.E.tau_m"]},
                         record=["pos_LShoulderRoll"], record_every=10, progress=False)
        np.testing.assert_allclose(res["pos_LShoulderRoll"][b], one["pos_LShoulderRoll"],
                                   rtol=0, atol=1e-12)


def test_points_of_one_motion_share_one_input_and_equal_single_runs():
    from cpgblocks.controllers.pepper_left_arm import pepper_left_arm
    from cpgblocks.scenarios import ScenarioOptions, hand_trajectory
    from cpgblocks.sweep import scenario_inputs

    spec = ModelSpec("cpgblocks.controllers.pepper_left_arm:pepper_left_arm", {})
    pts = grid({"cpg1.E.tau_m": [0.3, 0.35, 0.4], "scenario": ["amplitude"]})
    assert scenario_inputs(pts, 3.0, 0.01)["F_H"][1].ndim == 1  # no batch axis
    res = run_sweep(spec, pts, t_end=3.0, dt=0.01, record=["pos_LShoulderRoll"],
                    record_every=10, workers=1, progress=False)
    t = np.arange(302) * 0.01
    fh, fv = hand_trajectory("amplitude", t, ScenarioOptions(duration=3.0))
    one = pepper_left_arm().compile(dt=0.01).simulate(
        3.0, 0.01, inputs={"F_H": (t, fh), "F_V": (t, fv)}, params={"cpg1.E.tau_m": 0.35},
        record=["pos_LShoulderRoll"], record_every=10, progress=False)
    np.testing.assert_allclose(res["pos_LShoulderRoll"][1], one["pos_LShoulderRoll"], rtol=0,
                               atol=1e-12)
