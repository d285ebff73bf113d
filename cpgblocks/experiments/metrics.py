"""Metrics of the interactions: PLV (eq. 11), learned frequency, time to lock, amplitude.

Conventions
    * **Phase.** The instantaneous phase of a signal is the angle of its analytic signal
      (Hilbert transform, :func:`scipy.signal.hilbert`) after removing the mean. The signal is
      padded by ``pad`` samples at both ends before the transform and the padding is cut
      afterwards, which keeps the FFT's wrap-around out of the ends of the record. Mirrored
      (the default), the pad has a kink at each end and the phase errs within about two
      periods of it: by up to 140° at the last sample of a clean sine, so that a constant lag
      gives a PLV of 0.995 rather than 1 over a 20 s record (> 0.999 two periods away from the
      ends). Given the ``period`` of a periodic record, each end is continued by repeating the
      cycle next to it, the record as it would go on: the phase of a clean sine then errs by
      < 2.5° up to the last sample. The interactions' metrics pad so (docs/model.md §3.6).
    * **PLV (eq. 11).** PLV = |(1/N) Σ e^{j(φ1 − φ2)}| over N samples. :func:`plv` takes one
      window (the whole arrays); :func:`sliding_plv` evaluates eq. (11) over a trailing window of
      ``window_s`` seconds (default 2 s, about one period of the slowest motion) at each sample
      (NaN until the window is full). The per-half metric is the PLV of the half's last 5 s.
    * **Learned frequency.** f0(σs) = √((1 + σs − σf)/(τm τs)) / 2π, the linearised cell's
      intrinsic frequency; averaged over a period of the input (moving average).
    * **Time to lock.** The first time after which f0 stays within ``tol`` (2 %) of the input
      frequency until the end of the interval.
    * **Amplitude.** Half the peak-to-peak value, (max − min)/2, over the interval.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import hilbert

from cpgblocks.core.errors import ParameterError


def f0_from_sigma_s(sigma_s, tau_m: float = 0.35, tau_s: float = 3.5, sigma_f: float = 1.0):
    """Intrinsic frequency (Hz) of the linearised RS cell for σs (NaN where 1 + σs − σf < 0)."""
    q = 1.0 + np.asarray(sigma_s, dtype=float) - sigma_f
    with np.errstate(invalid="ignore"):
        return np.where(q >= 0, np.sqrt(np.maximum(q, 0.0) / (tau_m * tau_s)), np.nan) / (
            2 * math.pi)


def sigma_s_for(f_hz: float, tau_m: float = 0.35, tau_s: float = 3.5, sigma_f: float = 1.0):
    """The σs whose f0 is ``f_hz`` (inverse of :func:`f0_from_sigma_s`)."""
    return (2 * math.pi * f_hz) ** 2 * tau_m * tau_s - 1.0 + sigma_f


def instantaneous_phase(x, pad: int | None = None, period: int | None = None) -> np.ndarray:
    """Instantaneous phase (rad) of ``x`` from the Hilbert transform (see module docstring).

    ``period`` (samples, ≥ 2): pad each end with the record's cycle next to it repeated, not a
    mirror image; a period longer than the record falls back to the mirror."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 4:
        raise ParameterError(f"instantaneous_phase: need a 1-D signal of ≥ 4 samples, got "
                             f"shape {x.shape}")
    if period is not None and not (isinstance(period, (int, np.integer)) and period >= 2):
        raise ParameterError(f"instantaneous_phase: period = {period!r} must be an integer "
                             "number of samples ≥ 2")
    x = x - x.mean()
    n = x.size
    pad = min(n - 1, n // 4 if pad is None else int(pad))
    if pad > 0 and period is not None and period <= n:
        i = np.arange(pad)
        x = np.concatenate([x[(i - pad) % period], x, x[n - period + i % period]])
    elif pad > 0:
        x = np.concatenate([x[pad:0:-1], x, x[-2:-pad - 2:-1]])
    phase = np.angle(hilbert(x))
    return phase[pad:pad + n]


def plv(x1, x2, *, phases: bool = False) -> float:
    """Phase-locking value, eq. (11), over the whole arrays (one window).

    ``phases=True``: ``x1``, ``x2`` are already phases. A still signal (no phase) gives NaN.
    """
    x1, x2 = np.asarray(x1, dtype=float), np.asarray(x2, dtype=float)
    if x1.shape != x2.shape:
        raise ParameterError(f"plv: signals of different shapes {x1.shape} and {x2.shape}")
    if not phases:
        if np.ptp(x1) < 1e-9 or np.ptp(x2) < 1e-9:
            return float("nan")
        x1, x2 = instantaneous_phase(x1), instantaneous_phase(x2)
    return float(np.abs(np.mean(np.exp(1j * (x1 - x2)))))


def sliding_plv(x1, x2, fs: float, window_s: float = 2.0) -> np.ndarray:
    """Eq. (11) over a trailing window of ``window_s`` s at each sample (NaN before it fills).

    Phases come from the Hilbert transform of the whole records (``fs`` samples per second).
    """
    n = int(round(window_s * fs))
    x1, x2 = np.asarray(x1, dtype=float), np.asarray(x2, dtype=float)
    if n < 2 or n > x1.size:
        raise ParameterError(
            f"sliding_plv: window {window_s} s = {n} samples must be between 2 and the record "
            f"length {x1.size}"
        )
    out = np.full(x1.size, np.nan)
    if np.ptp(x1) < 1e-9 or np.ptp(x2) < 1e-9:
        return out
    z = np.exp(1j * (instantaneous_phase(x1) - instantaneous_phase(x2)))
    c = np.concatenate([[0], np.cumsum(z)])
    out[n - 1:] = np.abs(c[n:] - c[:-n]) / n
    return out


def moving_average(x, n: int) -> np.ndarray:
    """Trailing moving average over ``n`` samples (shorter at the start)."""
    x = np.asarray(x, dtype=float)
    n = max(1, int(n))
    c = np.concatenate([[0.0], np.cumsum(x)])
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(idx - n, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def time_to_lock(t, f0, f_input, tol: float = 0.02, start: float | None = None) -> float | None:
    """First time (s) after which |f0/f_input − 1| ≤ ``tol`` holds to the end of ``t``.

    ``f_input`` is a number or an array like ``t``. ``start`` restricts the search to
    ``t ≥ start`` (returns a time relative to ``t[0]``, not to ``start``). None if it never locks.
    """
    t = np.asarray(t, dtype=float)
    f0 = np.asarray(f0, dtype=float)
    fin = np.broadcast_to(np.asarray(f_input, dtype=float), t.shape)
    k = np.ones(t.shape, bool) if start is None else t >= start
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = np.abs(f0 / fin - 1.0) <= tol
    ok = ok[k]
    tk = t[k]
    if ok.size == 0 or not ok[-1]:
        return None
    bad = np.where(~ok)[0]
    i = 0 if bad.size == 0 else bad[-1] + 1
    return float(tk[i])


def amplitude(x) -> float:
    """Half the peak-to-peak value of ``x``."""
    x = np.asarray(x, dtype=float)
    return float((x.max() - x.min()) / 2) if x.size else float("nan")


def dominant_frequency(x, fs: float) -> float:
    """Frequency (Hz) of the largest FFT peak of ``x`` (mean removed, Hann window, parabolic
    interpolation between bins); NaN for a still signal."""
    x = np.asarray(x, dtype=float)
    if x.size < 8 or np.ptp(x) < 1e-9:
        return float("nan")
    n = 8 * x.size
    spec = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size), n))
    k = int(np.argmax(spec[1:]) + 1)
    if 1 <= k < spec.size - 1:
        a, b, c = spec[k - 1], spec[k], spec[k + 1]
        den = a - 2 * b + c
        k = k + (0.5 * (a - c) / den if den != 0 else 0.0)
    return float(k * fs / n)
