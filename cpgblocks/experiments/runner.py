"""The paper's four interactions, end to end (Jouaiti & Hénaff 2019, §IV).

:func:`run_experiment` feeds a scenario's camera samples (or a video through the hand tracker)
to the Fig. 2 controller (:func:`cpgblocks.controllers.pepper_left_arm.pepper_left_arm`),
closed through the joint servo model (or PyBullet, or a NAOqi robot), and measures each joint
per half. With ``out_dir`` it writes ``out_dir/NAME/metrics.json``, ``traces.csv`` and the
figures. The metrics contract::

    {"joints": {"LShoulderRoll": {"halves": [{"f_input_hz", "f0_hz", "sigma_s", "plv",
                                              "amplitude_rad", ...}, {...}],
                                  "time_to_lock_s", ...}, "LShoulderPitch": ..., "LElbowYaw": ...},
     "guards": {...}, "parameters": {...}, ...}

``halves`` covers [0, t_change] and [t_change, duration] (0–15 s, 15–30 s), each measured over
its last 5 s. Per half: ``f_input_hz`` (the scenario's frequency of the joint's input channel;
for a video file not made from a scenario, the measured one), ``f_input_measured_hz`` (FFT of
the CPG input), ``f0_hz`` (f0(σs) averaged over the 5 s), ``f0_rel_error``, ``sigma_s`` (mean of
the E and F cells), ``plv`` (CPG input against the joint's measured position, eq. 11 over the 5
s; Hilbert phases of the record continued by its last input cycle, valid up to its end),
``phase_lag_rad`` (mean phase of the input minus that of the position: > 0 when the joint lags),
``amplitude_rad`` (commanded offset, (max − min)/2), ``amplitude_measured_rad``,
``time_to_lock_s`` (from the half's start), ``time_to_lock_cycles`` (the same in cycles of the
input, f_input_hz × time_to_lock_s; null if it never locks), ``f0_wobble`` ((max − min) of f0
over the 5 s, relative to f_input_hz), ``f0_overshoot`` (the largest excursion of f0 over the
half outside the band between the frequency before the change and f_input_hz, relative to
f_input_hz; :func:`f0_overshoot`). Per joint: ``time_to_lock_s`` (from t = 0, against the input
frequency of each instant; a still input, f = 0, has nothing to lock to and counts as locked),
``plv_last_10s``, ``amplitude_ratio`` (second half / first half; NaN if the first half is still,
below 1 mrad). NaN is written as null.

SR's input channel is F_H; SP's is F_V; EY's is CPG2's output, which follows F_V.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import tempfile
import time as _time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cpgblocks import vision
from cpgblocks.controllers.joint_cpg import DEFAULTS
from cpgblocks.controllers.pepper_left_arm import JOINTS, REST_POSTURE, pepper_left_arm
from cpgblocks.core.atomic import atomic_path, write_text
from cpgblocks.core.errors import ParameterError
from cpgblocks.core.run_folder import RunFolder
from cpgblocks.experiments import metrics as M
from cpgblocks.experiments.figures import interaction_figures
from cpgblocks.robot.backend import make_backend
from cpgblocks.scenarios import (
    SCENARIOS,
    ScenarioOptions,
    camera_samples,
    channel_frequencies,
)

log = logging.getLogger(__name__)

EXPERIMENTS = SCENARIOS
#: Each half is measured over its last MEASURE_S seconds.
MEASURE_S = 5.0
#: PLV window of the infinity acceptance (the last 10 s).
PLV_TAIL_S = 10.0
#: Trailing window (s) of the sliding PLV in the figures.
PLV_WINDOW_S = 2.0
LOCK_TOL = 0.02
#: A commanded amplitude below this (rad) counts as still (no amplitude ratio).
STILL_RAD = 1e-3
ROBOTS = ("servo", "pybullet", "naoqi")
CHANNEL = {"LShoulderRoll": "F_H", "LShoulderPitch": "F_V", "LElbowYaw": "F_V"}


def zero_order_hold(times: np.ndarray, values: np.ndarray):
    """A vectorised callable of time that holds ``values[k]`` on [times[k], times[k+1])."""
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)

    def f(t):
        i = np.searchsorted(times, np.asarray(t, dtype=float) + 1e-9, side="right") - 1
        return values[np.clip(i, 0, len(values) - 1)]

    return f


def _check_name(name: str) -> None:
    if name not in EXPERIMENTS and name != "all":
        raise ParameterError(
            f"experiment {name!r} is unknown (allowed: {', '.join(EXPERIMENTS)}, all)"
        )


def scenario_options(name: str, duration: float | None = None, **kw) -> ScenarioOptions:
    """Default :class:`ScenarioOptions`, with the change at half of ``duration`` if given."""
    if duration is None:
        return ScenarioOptions(**kw)
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration >= 2):
        raise ParameterError(f"duration = {duration!r} must be a number of seconds ≥ 2")
    return ScenarioOptions(duration=float(duration), t_change=float(duration) / 2, **kw)


def input_samples(name: str, options: ScenarioOptions, video=None,
                  work_dir: Path | None = None) -> tuple[dict, str]:
    """Camera-rate input ``{"time", "F_H", "F_V", "detected"}`` and a description of its source.

    ``video``: None (the scenario's camera samples), True (generate the scenario's synthetic
    video in ``work_dir`` and track it) or a path (track that video).
    """
    if video is None or video is False:
        return camera_samples(name, options), "scenario"

    if video is True:
        work_dir = Path(work_dir) if work_dir is not None else Path(tempfile.mkdtemp())
        work_dir.mkdir(parents=True, exist_ok=True)
        path, _ = vision.scenario_video(name, options, work_dir)
        source = f"video (generated): {path}"
    else:
        path = Path(video)
        if not path.is_file():
            raise FileNotFoundError(f"video file {path} not found")
        source = f"video: {path}"
    return vision.track_video(path), source


def build_controller(robot: str = "servo", naoqi_url: str | None = None,
                     naoqi_user: str | None = None, naoqi_token: str | None = None,
                     naoqi_options: dict | None = None, **controller_options):
    """The Fig. 2 diagram closed through ``robot``; returns ``(diagram, arm_unit_or_None)``.

    ``naoqi_options``: further options of the NAOqi backend (``token_file``, ``ca_file``,
    ``fingerprint``, ``tofu``, ``insecure``; see
    :class:`~cpgblocks.robot.naoqi_backend.NaoqiOptions`); None values are left out."""
    if robot not in ROBOTS:
        raise ParameterError(f"robot backend {robot!r} unknown (allowed: {', '.join(ROBOTS)})")
    arm = None
    if robot == "pybullet":
        arm = make_backend("pybullet")
    elif robot == "naoqi":
        extra = {k: v for k, v in (naoqi_options or {}).items() if v is not None}
        arm = make_backend("naoqi", **{"url": naoqi_url, "user": naoqi_user,
                                       "token": naoqi_token, **extra})
    return pepper_left_arm(arm=arm, **controller_options), arm


def run_experiment(name: str, out_dir: str | Path | None = None, *, dt: float = 0.01,
                   duration: float | None = None, video=None, robot: str = "servo",
                   naoqi_url: str | None = None, naoqi_user: str | None = None,
                   naoqi_token: str | None = None, naoqi_options: dict | None = None,
                   progress: bool = False,
                   method: str = "rk4", options: ScenarioOptions | None = None,
                   figures: bool = True, controller_options: dict | None = None,
                   compiled=None, entrainment: str | None = None,
                   video_from_scenario: bool = False) -> dict:
    """Run one interaction (or ``"all"``) and return its metrics (see the module docstring).

    ``options`` overrides the scenario (noise, dropouts, frequency…); ``controller_options`` go
    to :func:`pepper_left_arm`; ``compiled`` reuses an already compiled controller (servo
    backend). ``entrainment`` (``"paper"``, ``"fast"``) is the controller's frequency learning
    (:func:`pepper_left_arm`; None: ``controller_options``' or the default, ``"paper"``). For
    ``"all"`` the result is ``{"experiments": {name: metrics}}``. ``video_from_scenario``: the
    video file was made from this scenario (with these options), so its frequencies are the
    scenario's rather than measured.
    """
    _check_name(name)
    if entrainment is not None:
        controller_options = {**(controller_options or {}), "entrainment": entrainment}
    if name == "all":
        ctl, arm = (None, None)
        if compiled is None:
            fps = (options or ScenarioOptions()).camera_fps
            ctl, arm = build_controller(robot, naoqi_url, naoqi_user, naoqi_token, naoqi_options,
                                        **_with_camera(controller_options, 1.0 / fps, dt))
            compiled = ctl.compile(dt)
        names = list(EXPERIMENTS)
        bar = None
        if progress:
            bar = tqdm(names, desc="experiments", unit="run")
        out = {}
        try:
            for n in names:
                try:
                    out[n] = run_experiment(n, out_dir, dt=dt, duration=duration,
                                            video=video, robot=robot, progress=False,
                                            method=method, options=options, figures=figures,
                                            controller_options=controller_options,
                                            compiled=compiled)
                except KeyboardInterrupt as exc:
                    done = f"{', '.join(out)} complete; " if out else ""
                    exc.kept = done + f"{n}: {getattr(exc, 'kept', None) or 'nothing written'}"
                    raise
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
            _close(arm)
        return {"experiments": out}

    opts = options if options is not None else scenario_options(name, duration)
    if options is not None and duration is not None:
        opts = replace(options, duration=float(duration), t_change=float(duration) / 2)
    exp_dir = Path(out_dir) / name if out_dir is not None else None
    run = None
    if exp_dir is not None:
        run = RunFolder(exp_dir, f"experiment {name}", {
            "dt": dt, "duration": opts.duration, "video": video, "robot": robot,
            "naoqi_url": naoqi_url, "naoqi_user": naoqi_user, "method": method,
            "figures": figures, **{f"scenario.{k}": v for k, v in asdict(opts).items()},
            **{f"controller.{k}": v for k, v in (controller_options or {}).items()}})
    try:
        return _run_one(name, run, exp_dir, opts, dt=dt, video=video, robot=robot,
                        naoqi_url=naoqi_url, naoqi_user=naoqi_user, naoqi_token=naoqi_token,
                        naoqi_options=naoqi_options, progress=progress, method=method,
                        figures=figures, controller_options=controller_options,
                        compiled=compiled, video_from_scenario=video_from_scenario)
    except KeyboardInterrupt as exc:  # wherever it came: say what the folder holds
        if not getattr(exc, "kept", None):
            exc.kept = _kept_previous(exp_dir)
        raise


def _run_one(name, run, exp_dir, opts, *, dt, video, robot, naoqi_url, naoqi_user, naoqi_token,
             naoqi_options, progress, method, figures, controller_options, compiled,
             video_from_scenario) -> dict:
    with run if run is not None else contextlib.nullcontext():
        samples, source = input_samples(name, opts, video, run.staging if run else None)
        if run is not None:  # the generated video ends up in the run's folder
            source = source.replace(str(run.staging), str(exp_dir))
        arm = None
        if compiled is None:
            frame = (float(np.median(np.diff(samples["time"]))) if len(samples["time"]) > 1
                     else 0.1)
            ctl, arm = build_controller(robot, naoqi_url, naoqi_user, naoqi_token,
                                        naoqi_options,
                                        **_with_camera(controller_options, frame, dt))
            compiled = ctl.compile(dt)
        inputs = {ch: zero_order_hold(samples["time"], samples[ch]) for ch in ("F_H", "F_V")}
        if "detected" in compiled.flat.ext_inputs:  # the tracker's flag (docs/model.md §10)
            inputs["detected"] = zero_order_hold(samples["time"],
                                                 np.asarray(samples["detected"], float))
        t0 = _time.perf_counter()
        try:
            result = compiled.simulate(opts.duration, dt, inputs=inputs, method=method,
                                       progress=progress)
        except KeyboardInterrupt as exc:
            exc.kept = _keep_partial(exc, run, name, robot)
            raise
        finally:
            _close(arm)
        elapsed = _time.perf_counter() - t0
        measured_only = video not in (None, False, True) and not video_from_scenario
        nominal = None if measured_only else channel_frequencies(name, opts)
        metrics, traces = measure(result, opts, nominal, compiled)
        metrics["experiment"] = name
        metrics["input_source"] = source
        metrics["simulation_s"] = elapsed
        if "diverged" in result.meta:
            d = result.meta["diverged"]
            metrics["diverged"] = d
            metrics.setdefault("warnings", []).append(
                f"state {d['state']} diverged by t = {d['t_s']:.3g} s ({method} at dt = {dt} s): "
                "use a smaller dt or another method (rk4)")
        quality = input_quality(samples, opts.duration)
        metrics["warnings"] = metrics.get("warnings", []) + quality.pop("warnings")
        metrics.update(quality)
        metrics["parameters"] = parameters(compiled, dt, method, robot, opts, controller_options)
        if run is not None:
            write_outputs(run.staging, name, metrics, traces, figures)
            run.commit({"experiment": name, "warnings": metrics.get("warnings", [])})
    return metrics


def f0_overshoot(t: np.ndarray, f0: np.ndarray, a: float, b: float, f_in: float) -> float:
    """Largest excursion of f0 over [a, b] outside the band between the frequency before the
    change (f0 over the cycle before ``a``; at a = 0 its start value) and the input's ``f_in``,
    relative to ``f_in``; 0 inside the band, NaN for a still input."""
    if not f_in > 0:
        return float("nan")
    before_k = (t >= a - 1.0 / f_in - 1e-9) & (t < a - 1e-9)
    before = float(np.mean(f0[before_k])) if np.any(before_k) else float(f0[0])
    k = (t >= a - 1e-9) & (t <= b + 1e-9)
    lo, hi = min(before, f_in), max(before, f_in)
    excursion = max(float(np.max(f0[k])) - hi, lo - float(np.min(f0[k])), 0.0)
    return excursion / f_in


def input_quality(samples: dict, duration: float) -> dict:
    """How well the camera input covers the run: metrics keys and warnings.

    ``detected_fraction`` counts the camera frames of the whole run, so the part of a run past
    the end of a video (driven by the last held value) counts as not detected.
    """
    t = np.asarray(samples["time"], dtype=float)
    det = np.asarray(samples["detected"], dtype=bool)
    frame = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    covered = float(t[-1] + frame) if len(t) else 0.0
    frames_run = max(len(t), int(round(duration / frame)) if frame > 0 else len(t))
    fraction = float(np.count_nonzero(det)) / frames_run if frames_run else 0.0
    warnings = []
    if not np.any(det):
        warnings.append("no hand detected in the input: the controller ran on a still input")
    if covered + 1e-6 < duration:
        warnings.append(f"the input covers {covered:.3g} s of the {duration:.3g} s run: the "
                        "rest ran on the last value held")
    return {"detected_fraction": fraction, "input_covered_s": covered,
            "warnings": warnings}


def _kept_previous(exp_dir: Path | None) -> str:
    if exp_dir is None:
        return "nothing written"
    if exp_dir.exists():
        return f"{exp_dir} left as it was (the previous complete run)"
    return f"nothing written to {exp_dir}"


def _keep_partial(exc: BaseException, run: RunFolder | None, name: str, robot: str) -> str:
    """On an interrupt of a robot run: save the traces recorded so far, marked partial."""
    partial = getattr(exc, "partial", None)
    if run is None or robot == "servo" or partial is None or len(partial.time) == 0:
        return _kept_previous(run.path if run is not None else None)
    recorded = float(partial.time[-1])
    partial.to_csv(run.file("traces.csv"), units=False)  # as the complete traces.csv
    reason = f"interrupted at t = {recorded:.3g} s"
    write_text(run.file("metrics.json"), json.dumps(
        {"experiment": name, "partial": True, "reason": reason, "recorded_s": recorded,
         "robot": robot}, indent=2) + "\n")
    where = run.commit({"experiment": name, "partial": True, "reason": reason}, partial=True)
    return (f"the {recorded:.3g} s recorded so far saved in {where} (marked partial); "
            f"{_kept_previous(run.path)}")


def _with_camera(controller_options: dict | None, frame: float, dt: float) -> dict:
    """Controller options with the camera hold at the frame period, if it fits the step.

    A frame period that is not a whole number of steps (30 fps at dt = 10 ms) gets no hold in
    the diagram: the input callable already holds each frame (:func:`zero_order_hold`).
    """
    co = dict(controller_options or {})
    if "camera_period" not in co:
        n = round(frame / dt)
        co["camera_period"] = n * dt if n >= 1 and abs(n * dt - frame) < 1e-6 else None
    return co


def _close(arm) -> None:
    if arm is not None and hasattr(arm, "close"):
        with contextlib.suppress(TypeError):  # a close(state) signature: states are freed
            arm.close()


def parameters(compiled, dt, method, robot, opts, controller_options) -> dict:
    """The parameters of a run, for metrics.json."""
    values = {p.name: p.value.tolist() for p in compiled.system.params}
    return {
        "entrainment": (controller_options or {}).get("entrainment", "paper"),
        "cpg_defaults": dict(DEFAULTS),
        "controller_options": dict(controller_options or {}),
        "dt_s": dt,
        "method": method,
        "robot": robot,
        "rest_posture_rad": {j: REST_POSTURE[j] for j in JOINTS},
        "scenario": asdict(opts),
        "sample_periods_s": {s.path: float(s.block.period) for s in compiled.system.sampled},
        "diagram": values,
    }


def _sigma_s(result, i: int) -> np.ndarray:
    return 0.5 * (result[f"cpg{i}.fl_E.sigma_s"] + result[f"cpg{i}.fl_F.sigma_s"])


def _cell_constants(compiled, i: int) -> tuple[float, float, float]:
    vals = {p.name: float(p.value) for p in compiled.system.params}
    return (vals[f"cpg{i}.Fl.tau_m"], vals[f"cpg{i}.Fl.tau_s"], vals[f"cpg{i}.Fl.sigma_f"])


def _nan_to_none(x):
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_nan_to_none(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    return x


@dataclass(frozen=True)
class _Grid:
    """What the measurement of every joint shares: the time grid and the windows."""

    t: np.ndarray
    fs: float
    halves: tuple[tuple[float, float], tuple[float, float]]
    window: float  # each half is measured over its last `window` seconds
    plv_tail: float  # the PLV over the run's last `plv_tail` seconds
    duration: float


def measure(result, opts: ScenarioOptions, nominal: dict | None, compiled) -> tuple[dict, dict]:
    """Metrics (module docstring) and the traces (name → array) of one run."""
    t = result.time
    tc, T = float(opts.t_change), float(opts.duration)
    # A run shorter than the windows measures over what it has, and says so.
    grid = _Grid(t, 1.0 / float(t[1] - t[0]), ((0.0, tc), (tc, T)), min(MEASURE_S, tc, T - tc),
                 min(PLV_TAIL_S, T), T)
    shrunk = bool(grid.window < MEASURE_S or grid.plv_tail < PLV_TAIL_S)
    warnings = []
    if shrunk:
        warnings.append(f"the run ({T:.3g} s, change at {tc:.3g} s) is shorter than the "
                        f"measurement windows: each half is measured over its last "
                        f"{grid.window:.3g} s (not {MEASURE_S:g} s), the PLV over the last "
                        f"{grid.plv_tail:.3g} s (not {PLV_TAIL_S:g} s); at least "
                        f"{max(2 * MEASURE_S, PLV_TAIL_S):g} s gives the full windows")
    traces: dict[str, np.ndarray] = {"time": t, "F_H": result["F_H"], "F_V": result["F_V"]}
    joints = {}
    for i, joint in enumerate(JOINTS, start=1):
        joints[joint] = _measure_joint(result, i, joint, grid, nominal, compiled, traces)
    all_traces_finite = bool(all(np.all(np.isfinite(v)) for k, v in result.columns.items()))
    metrics = {
        "joints": joints,
        "guards": dict(result.guards),
        "guards_engaged": result.guards_engaged,
        "guards_first_s": result.guards_first,  # each engaged guard's first step, as a time
        "guard_steps": int(len(t) - 1),
        "all_finite": all_traces_finite,
        "duration_s": T,
        "t_change_s": tc,
        "windows_shrunk": shrunk,
        "warnings": warnings,
    }
    return metrics, traces


def _phase_stat(g: _Grid, inp, ph_in, ph_pos, a: float, b: float, stat) -> float:
    """``stat(ph_in, ph_pos)`` over [a, b], NaN where the input or the motion is still."""
    k = (g.t >= a - 1e-9) & (g.t <= b + 1e-9)
    if ph_in is None or ph_pos is None or np.ptp(inp[k]) < 1e-6:
        return float("nan")
    return stat(ph_in[k], ph_pos[k])


def _plv(ph_in, ph_pos) -> float:
    return M.plv(ph_in, ph_pos, phases=True)


def _lag(ph_in, ph_pos) -> float:
    return float(np.angle(np.mean(np.exp(1j * (ph_in - ph_pos)))))


def _end_period(g: _Grid, inp, f_nominal: float | None) -> int | None:
    """Samples in one cycle of the last half's input (nominal, else measured); None if still."""
    k = g.t >= g.halves[-1][1] - g.window - 1e-9
    f = f_nominal if f_nominal is not None else (
        M.dominant_frequency(inp[k], g.fs) if np.ptp(inp[k]) > 1e-6 else 0.0)
    n = int(round(g.fs / f)) if f and math.isfinite(f) and f > 0 else 0
    return n if n >= 2 else None


def _measure_joint(result, i: int, joint: str, g: _Grid, nominal: dict | None, compiled,
                   traces: dict) -> dict:
    """One joint's metrics; its traces are added to ``traces``."""
    t, fs = g.t, g.fs
    rest = REST_POSTURE[joint]
    inp = result[f"input_{joint}"]
    pos = result[f"pos_{joint}"] - rest
    cmd = result[f"cmd_{joint}"] - rest
    sig = _sigma_s(result, i)
    tau_m, tau_s, sigma_f = _cell_constants(compiled, i)
    f0 = M.f0_from_sigma_s(sig, tau_m, tau_s, sigma_f)
    # The record continued by its last input cycle: valid phases up to its end (§3.6).
    period = _end_period(g, inp, nominal[CHANNEL[joint]][-1] if nominal is not None else None)
    ph_in = M.instantaneous_phase(inp, period=period) if np.ptp(inp) > 1e-9 else None
    ph_pos = M.instantaneous_phase(pos, period=period) if np.ptp(pos) > 1e-9 else None
    f_in_t = np.zeros_like(t)
    hs = []
    for h, (a, b) in enumerate(g.halves):
        k = (t >= b - g.window - 1e-9) & (t <= b + 1e-9)
        f_meas = M.dominant_frequency(inp[k], fs) if np.ptp(inp[k]) > 1e-6 else 0.0
        f_nom = nominal[CHANNEL[joint]][h] if nominal is not None else f_meas
        f_in_t[(t >= a - 1e-9) & (t <= b + 1e-9)] = f_nom
        phase = (_phase_stat(g, inp, ph_in, ph_pos, b - g.window, b, _plv),
                 _phase_stat(g, inp, ph_in, ph_pos, b - g.window, b, _lag))
        hs.append(_measure_half(g, a, b, f_nom, f_meas, k, phase, (inp, pos, cmd, sig, f0)))
    n_period = int(round(fs / max(np.max(f_in_t), 1e-3)))
    f0_smooth = M.moving_average(f0, n_period)
    with np.errstate(invalid="ignore", divide="ignore"):
        ok_t = np.where(f_in_t > 0, f0_smooth, np.nan)
    lock_all = M.time_to_lock(t, np.where(f_in_t > 0, ok_t, 1.0),
                              np.where(f_in_t > 0, f_in_t, 1.0), LOCK_TOL)
    a1, a2 = hs[0]["amplitude_rad"], hs[1]["amplitude_rad"]
    pre = f"{joint}."
    traces.update({
        pre + "input": inp, pre + "offset": result[f"offset_{joint}"],
        pre + "cmd": result[f"cmd_{joint}"], pre + "pos": result[f"pos_{joint}"],
        pre + "sigma_s_E": result[f"cpg{i}.fl_E.sigma_s"],
        pre + "sigma_s_F": result[f"cpg{i}.fl_F.sigma_s"], pre + "f0_hz": f0,
        pre + "eps_F": result[f"cpg{i}.wl_F.eps"], pre + "A_f_F": result[f"cpg{i}.al_F.A_f"],
        pre + "V_E": result[f"cpg{i}.E.V"], pre + "V_F": result[f"cpg{i}.Fl.V"],
        pre + "plv_sliding": (M.sliding_plv(inp, pos, fs, PLV_WINDOW_S)
                              if np.ptp(inp) > 1e-9 and np.ptp(pos) > 1e-9
                              else np.full(t.shape, np.nan)),
    })
    return {
        "halves": hs,
        "time_to_lock_s": lock_all,
        "plv_last_10s": _phase_stat(g, inp, ph_in, ph_pos, g.duration - g.plv_tail,
                                    g.duration, _plv),
        "plv_window_s": g.plv_tail,
        "amplitude_ratio": a2 / a1 if a1 > STILL_RAD else float("nan"),
        "input_channel": CHANNEL[joint] if joint != "LElbowYaw" else "CPG2 output",
    }


def _measure_half(g: _Grid, a, b, f_nom, f_meas, k, phase, signals) -> dict:
    """The metrics of one half [a, b] over its last window ``k``; ``phase``: its PLV and phase
    lag; ``signals``: input, position, command, σs and f0 of the joint."""
    t, fs = g.t, g.fs
    inp, pos, cmd, sig, f0 = signals
    f0_mean = float(np.nanmean(f0[k]))
    n_period = int(round(fs / f_nom)) if f_nom > 0 else int(round(fs))
    f0_smooth = M.moving_average(f0, n_period)
    kh = (t >= a - 1e-9) & (t <= b + 1e-9)
    lock = M.time_to_lock(t[kh], f0_smooth[kh], f_nom, LOCK_TOL) if f_nom > 0 else None
    return {
        "t_start_s": a, "t_end_s": b, "measured_from_s": b - g.window,
        "measure_window_s": g.window,
        "f_input_hz": f_nom,
        "f_input_measured_hz": f_meas,
        "f0_hz": f0_mean,
        "f0_rel_error": (f0_mean / f_nom - 1.0) if f_nom > 0 else float("nan"),
        "sigma_s": float(np.mean(sig[k])),
        "plv": phase[0],
        "phase_lag_rad": phase[1],
        "amplitude_rad": M.amplitude(cmd[k]),
        "amplitude_measured_rad": M.amplitude(pos[k]),
        "input_amplitude": M.amplitude(inp[k]),
        "time_to_lock_s": None if lock is None else lock - a,
        "time_to_lock_cycles": None if lock is None else (lock - a) * f_nom,
        "f0_wobble": (float(np.ptp(f0[k])) / f_nom) if f_nom > 0 else float("nan"),
        "f0_overshoot": f0_overshoot(t, f0, a, b, f_nom),
    }


def write_outputs(exp_dir: Path, name: str, metrics: dict, traces: dict, figures: bool) -> None:
    """traces.csv, (``figures``) the PNGs, then metrics.json in ``exp_dir``, each atomically."""
    exp_dir.mkdir(parents=True, exist_ok=True)
    cols = list(traces)
    arr = np.column_stack([np.asarray(traces[c], dtype=float) for c in cols])
    with atomic_path(exp_dir / "traces.csv") as tmp:
        np.savetxt(tmp, arr, delimiter=",", header=",".join(cols), comments="", fmt="%.9g")
    if figures:
        metrics["figures"] = [str(p.name) for p in interaction_figures(exp_dir, name, traces,
                                                                      metrics)]
    write_text(exp_dir / "metrics.json", json.dumps(_nan_to_none(metrics), indent=2) + "\n")


def summary(metrics: dict) -> dict[str, Any]:
    """The acceptance numbers of one interaction, flat (for logs and the README)."""
    out = {}
    for joint, m in metrics["joints"].items():
        s = joint.replace("LShoulder", "S").replace("LElbow", "E")
        for h, half in enumerate(m["halves"], start=1):
            out[f"{s}.f0_h{h}"] = half["f0_hz"]
            out[f"{s}.f_in_h{h}"] = half["f_input_hz"]
            out[f"{s}.amp_h{h}"] = half["amplitude_rad"]
            out[f"{s}.plv_h{h}"] = half["plv"]
        out[f"{s}.plv_last_10s"] = m["plv_last_10s"]
        out[f"{s}.time_to_lock_s"] = m["time_to_lock_s"]
    return out
