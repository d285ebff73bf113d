"""Human-motion scenarios: the normalised hand position (F_H, F_V) of the paper's interactions.

Jouaiti & Hénaff 2019, section IV: each interaction lasts 30 s with a change at 15 s, and the
camera delivers the hand position at 10 fps. The four interactions are

``frequency``
    A diagonal wave (F_H = F_V), slow (0.45 Hz) until ``t_change``, then fast (2x, 0.9 Hz)
    (section IV.B).
``amplitude``
    A circle at 0.5 Hz; its amplitude drops to 0.5x at ``t_change`` (section IV.C).
``movement``
    A horizontal wave at 0.5 Hz (F_V constant at 0, no vertical motion), then a circle from
    ``t_change`` (section IV.D).
``infinity``
    A figure eight lying on its side (Gerono lemniscate): F_H = A sin(theta) at f = 0.4 Hz,
    F_V = A sin(2 theta) at 2f = 0.8 Hz, for the whole run (section IV.E).

Conventions. Positions are normalised to [-1, 1], F_H positive to the right and F_V positive
upwards (the camera image's x right, y up). ``amplitude`` is the peak value in those units.
The phase is ``phi(t) = 2 pi int_0^t f``, so a frequency change never makes the position jump;
changes of frequency and amplitude are linear/smooth ramps over ``RAMP_S`` seconds starting at
``t_change`` (a human cannot change instantly either). ``asymmetry`` a warps the phase,
``theta = phi + a sin(phi)``: the rising half of ``sin(theta)`` takes less time than the
falling half (with a = 0.9 the rise takes 28 % of the period); the fundamental frequency is
unchanged. The circle is ``(A sin theta, -A cos theta)``: it starts at the bottom and runs
anticlockwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cpgblocks.core.errors import ParameterError

__all__ = [
    "RAMP_S",
    "SCENARIOS",
    "ScenarioOptions",
    "camera_model",
    "camera_samples",
    "channel_frequencies",
    "hand_trajectories",
    "hand_trajectory",
    "input_frequencies",
]

SCENARIOS: tuple[str, ...] = ("frequency", "amplitude", "movement", "infinity")

#: Duration (s) of the ramp from the first-half to the second-half motion.
RAMP_S = 0.5

#: Default base frequency (Hz) of each scenario.
_BASE_HZ = {"frequency": 0.45, "amplitude": 0.5, "movement": 0.5, "infinity": 0.4}
#: Ratio second-half / first-half frequency.
_FREQ_RATIO = {"frequency": 2.0, "amplitude": 1.0, "movement": 1.0, "infinity": 1.0}
#: Amplitude ratio of the second half (amplitude scenario).
_AMPLITUDE_RATIO = 0.5
_MAX_HZ = 5.0
#: Elements per block of :func:`hand_trajectories` (its temporaries then fit in a core's cache).
BLOCK_ELEMENTS = 4096


def _check_range(
    name: str, value: object, lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False
) -> None:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if ok:
        v = float(value)
        ok = (
            math.isfinite(v)
            and (v > lo if lo_open else v >= lo)
            and (v < hi if hi_open else v <= hi)
        )
    if not ok:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        raise ParameterError(
            f"ScenarioOptions.{name}={value!r} is not allowed: expected a finite number in "
            f"{left}{lo:g}, {hi:g}{right}"
        )


@dataclass(frozen=True)
class ScenarioOptions:
    """Options shared by the four interactions; validated on construction (ParameterError)."""

    duration: float = 30.0
    t_change: float = 15.0
    frequency_hz: float | None = None  # base frequency override (Hz)
    amplitude: float = 1.0  # overall amplitude scale (normalised units, peak value)
    asymmetry: float = 0.0  # 0..0.9, skews the waveform (faster rise than fall)
    noise: float = 0.0  # std of additive Gaussian noise on positions
    dropout: float = 0.0  # fraction of camera frames with no detection (held)
    camera_fps: float = 10.0
    seed: int = 0

    def __post_init__(self) -> None:
        _check_range("duration", self.duration, 0.0, 3600.0, lo_open=True)
        _check_range("t_change", self.t_change, 0.0, math.inf, lo_open=True, hi_open=True)
        if self.frequency_hz is not None:
            _check_range("frequency_hz", self.frequency_hz, 0.0, _MAX_HZ, lo_open=True)
        _check_range("amplitude", self.amplitude, 0.0, 1.0, lo_open=True)
        _check_range("asymmetry", self.asymmetry, 0.0, 0.9)
        _check_range("noise", self.noise, 0.0, 1.0)
        _check_range("dropout", self.dropout, 0.0, 1.0, hi_open=True)
        _check_range("camera_fps", self.camera_fps, 0.0, 120.0, lo_open=True)
        if (
            not isinstance(self.seed, (int, np.integer))
            or isinstance(self.seed, bool)
            or self.seed < 0
        ):
            raise ParameterError(
                f"ScenarioOptions.seed={self.seed!r} is not allowed: expected an integer >= 0"
            )


def _check_name(name: object) -> str:
    if name not in SCENARIOS:
        raise ParameterError(
            f"scenario name={name!r} is not allowed: expected one of {', '.join(SCENARIOS)}"
        )
    return str(name)


def _check_options(options: object) -> ScenarioOptions:
    if not isinstance(options, ScenarioOptions):
        raise ParameterError(
            f"options={options!r} is not allowed: expected a ScenarioOptions instance"
        )
    return options


def _ramp(t: np.ndarray, t0: float) -> np.ndarray:
    """Smoothstep from 0 (t <= t0) to 1 (t >= t0 + RAMP_S)."""
    u = np.clip((t - t0) / RAMP_S, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _ramp_integral(t: np.ndarray, t0: float) -> np.ndarray:
    """Integral from 0 to t of a linear ramp 0 -> 1 over [t0, t0 + RAMP_S]."""
    s = t - t0
    inside = s * s / (2.0 * RAMP_S)
    after = RAMP_S / 2.0 + (s - RAMP_S)
    return np.where(s <= 0.0, 0.0, np.where(s < RAMP_S, inside, after))


def input_frequencies(
    name: str, options: ScenarioOptions = ScenarioOptions()
) -> tuple[float, float]:
    """Base input frequency (Hz) in the first and second half (before/after ``t_change``).

    This is the frequency of F_H (and of F_V, except for ``infinity`` whose F_V runs at twice
    the base frequency; see :func:`channel_frequencies`).
    """
    name = _check_name(name)
    options = _check_options(options)
    f1 = float(options.frequency_hz) if options.frequency_hz is not None else _BASE_HZ[name]
    return f1, f1 * _FREQ_RATIO[name]


def channel_frequencies(
    name: str, options: ScenarioOptions = ScenarioOptions()
) -> dict[str, tuple[float, float]]:
    """Frequency (Hz) of each channel in each half; 0.0 where the channel does not move."""
    f1, f2 = input_frequencies(name, options)
    if name == "movement":
        return {"F_H": (f1, f2), "F_V": (0.0, f2)}
    if name == "infinity":
        return {"F_H": (f1, f2), "F_V": (2.0 * f1, 2.0 * f2)}
    return {"F_H": (f1, f2), "F_V": (f1, f2)}


def hand_trajectory(
    name: str, t: np.ndarray, options: ScenarioOptions = ScenarioOptions()
) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ground-truth hand position ``(F_H(t), F_V(t))``, without noise or dropouts."""
    name = _check_name(name)
    options = _check_options(options)
    t = _check_times(t)
    f1, f2 = input_frequencies(name, options)
    return _trajectory(name, t, f1, f2, float(options.t_change), options.asymmetry,
                       float(options.amplitude))


def hand_trajectories(
    names: list[str], t: np.ndarray, options: list[ScenarioOptions]
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`hand_trajectory` of many runs at once: ``(F_H, F_V)`` of shape ``(len(t), B)``,
    column ``b`` equal (bit for bit) to ``hand_trajectory(names[b], t, options[b])``.

    The runs' options become rows of numbers broadcast against the time column, so the
    element-wise operations are those of one run; a sweep's chunk builds its inputs in one go.
    """
    if len(names) != len(options):
        raise ParameterError(f"hand_trajectories: {len(names)} names but {len(options)} options")
    names = [_check_name(n) for n in names]
    options = [_check_options(o) for o in options]
    t = _check_times(t)
    f_h = np.empty((t.shape[0], len(names)))
    f_v = np.empty_like(f_h)
    for name in dict.fromkeys(names):
        cols = [b for b, n in enumerate(names) if n == name]
        opts = [options[b] for b in cols]
        freqs = np.array([input_frequencies(name, o) for o in opts]).reshape(-1, 2)
        rows = (_row(freqs[:, 0]), _row(freqs[:, 1]), _row([o.t_change for o in opts]),
                _row([o.asymmetry for o in opts]), _row([o.amplitude for o in opts]))
        whole = len(cols) == len(names)
        step = max(1, BLOCK_ELEMENTS // len(cols))  # temporaries stay in the cache
        for r in range(0, t.shape[0], step):
            h, v = _trajectory(name, t[r:r + step, None], *rows)
            if whole:
                f_h[r:r + step], f_v[r:r + step] = h, v
            else:
                f_h[r:r + step, cols], f_v[r:r + step, cols] = h, v
    return f_h, f_v


def _row(values) -> np.ndarray:
    """Per-run numbers as a (1, runs) row, broadcast against a time column."""
    return np.array(values, dtype=float)[None, :]


def _check_times(t) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t)):
        raise ParameterError("hand_trajectory: t contains non-finite values: expected finite times")
    return t


def _trajectory(name: str, t, f1, f2, tc, asymmetry, a) -> tuple[np.ndarray, np.ndarray]:
    """The motion of ``name``: times ``t`` and options (floats, or rows broadcast against a
    time column) in the same element-wise operations either way."""
    phi = 2.0 * np.pi * (f1 * t + (f2 - f1) * _ramp_integral(t, tc))
    # with no asymmetry theta = phi + 0·sin(phi) is phi exactly (x + ±0 = x, and -0 + -0 = -0)
    theta = phi + asymmetry * np.sin(phi) if np.any(asymmetry) else phi
    s = np.sin(theta)
    if name == "frequency":
        f_h = a * s
        f_v = a * s
    elif name == "amplitude":
        amp = a * (1.0 + (_AMPLITUDE_RATIO - 1.0) * _ramp(t, tc))
        f_h = amp * s
        f_v = -amp * np.cos(theta)
    elif name == "movement":
        f_h = a * s
        f_v = -a * _ramp(t, tc) * np.cos(theta)
    else:  # infinity
        f_h = a * s
        f_v = a * np.sin(2.0 * theta)
    return f_h, f_v


def camera_samples(name: str, options: ScenarioOptions = ScenarioOptions()) -> dict:
    """What a camera-based tracker would deliver: frames at ``camera_fps`` over ``duration``.

    Returns ``{"time", "F_H", "F_V", "detected"}``. Positions carry Gaussian noise of std
    ``noise`` and are clipped to [-1, 1]. A fraction ``dropout`` of the frames (chosen at random
    with ``seed``) has ``detected = False`` and holds the last detected value (0.0 before the
    first detection).
    """
    name = _check_name(name)
    options = _check_options(options)
    n = max(1, int(math.floor(options.duration * options.camera_fps + 1e-9)))
    time = np.arange(n) / float(options.camera_fps)
    f_h, f_v = hand_trajectory(name, time, options)
    rng = np.random.default_rng(options.seed)
    (held_h, held_v), detected = camera_model((f_h, f_v), options.noise, options.dropout, rng)
    return {"time": time, "F_H": held_h, "F_V": held_v, "detected": detected}


def camera_model(channels, noise: float, dropout: float, rng: np.random.Generator):
    """The camera's view of the true positions ``channels`` (arrays of one value per frame).

    Each channel gets Gaussian noise of std ``noise`` (drawn channel after channel), is clipped
    to [-1, 1]; then a fraction ``dropout`` of the frames, chosen at random, is lost: ``detected``
    is False there and every channel holds its last detected value (0.0 before the first one).
    Returns ``(held channels, detected)``.
    """
    n = len(channels[0])
    seen = [np.asarray(c, dtype=float) for c in channels]
    if noise > 0.0:
        seen = [c + rng.normal(0.0, noise, n) for c in seen]
    seen = [np.clip(c, -1.0, 1.0) for c in seen]
    detected = np.ones(n, dtype=bool)
    n_drop = int(round(dropout * n))
    if n_drop:
        detected[rng.choice(n, size=n_drop, replace=False)] = False
    # hold the last detected value
    idx = np.maximum.accumulate(np.where(detected, np.arange(n), -1))
    held = [np.where(idx >= 0, c[np.maximum(idx, 0)], 0.0) for c in seen]
    return held, detected
