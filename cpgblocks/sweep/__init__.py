"""Parameter and scenario sweeps: locally over processes, or on a Dask cluster.

A sweep is a list of points. Each point is a dict whose keys are

* parameter names (``"cpg1.E.tau_m"``): the value overrides that parameter;
* ``"x0:<state>"``: a start value;
* ``"scenario"`` and ``"scenario.<option>"``: the hand-motion scenario of
  :mod:`cpgblocks.scenarios` and its :class:`ScenarioOptions` fields, turned into the
  inputs ``F_H``/``F_V`` by :func:`scenario_inputs` (or any other input builder);
* ``"forcing.hz"``/``"forcing.amplitude"``: the sine forcing of :func:`forcing_inputs`.

The points are cut into chunks; each chunk runs as one vectorised batch (the native path where a
C compiler is present) in a worker process, or as a task on a Dask cluster. Every finished chunk
is written to the checkpoint folder at once (``chunk-NNNNN.npz``, atomically), so a killed sweep
resumes where it stopped and recomputes nothing. Each chunk file carries the sweep's key (a hash
of the model, options, points and chunking) and its range of points; on resume a torn file, a
chunk of another sweep or one holding another range is recomputed with a warning. Results do not
depend on where or how the chunks ran. Local workers ignore SIGINT (the parent stops them) and
die with the parent (:mod:`cpgblocks.core.workers`). The result's memory is estimated before
anything runs (:func:`check_memory`).

    >>> pts = grid({"cpg1.E.tau_m": [0.3, 0.35], "scenario": ["frequency", "amplitude"]})
    >>> res = run_sweep(ModelSpec("cpgblocks.controllers.pepper_left_arm:pepper_left_arm",
    ...                           {"servo_factory": "simple"}), pts, t_end=30, dt=0.01,
    ...                 record=["pos_LShoulderRoll"], record_every=10)  # doctest: +SKIP
    >>> res["pos_LShoulderRoll"].shape  # (points, samples)  # doctest: +SKIP

Modules, one job each: :mod:`~cpgblocks.sweep.points` (grid, random points),
:mod:`~cpgblocks.sweep.inputs` (input builders), :mod:`~cpgblocks.sweep.chunk` (a worker's
model and batch), :mod:`~cpgblocks.sweep.checkpoint` (manifest and chunk files),
:mod:`~cpgblocks.sweep.memory` (the estimate and its refusal), :mod:`~cpgblocks.sweep.run`
(the driver), :mod:`~cpgblocks.sweep.cli` (``cpgblocks sweep``). The names below are the public
API; input builders are named ``"cpgblocks.sweep:scenario_inputs"`` in a sweep's key.
"""

from cpgblocks.sweep.chunk import ModelSpec, run_chunk
from cpgblocks.sweep.inputs import forcing_inputs, scenario_inputs
from cpgblocks.sweep.memory import check_memory, estimate_bytes, recorded_values, samples_of
from cpgblocks.sweep.points import grid, random_points
from cpgblocks.sweep.run import SweepResult, run_sweep

__all__ = ["ModelSpec", "SweepResult", "check_memory", "estimate_bytes", "forcing_inputs", "grid",
           "random_points", "recorded_values", "run_chunk", "run_sweep", "samples_of",
           "scenario_inputs"]
