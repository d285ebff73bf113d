"""Entrainment through the camera: the frequency-learning modes over noise × dropouts ×
frequency (docs/model.md §10, "Robustness").

One JointCPG (pos_mes = 0, eq. 6 unweighted: the weight of eq. 10 does not reach σs) is fed a
sine of frequency f seen by the scenarios' camera model (:func:`cpgblocks.scenarios.
camera_model`): frames at 10 fps with white noise of std ``noise`` on the normalised position,
clipped to [−1, 1], a fraction ``drop`` of the frames lost (the last detection held), held
between frames at the controller step and low-passed at 5 Hz (2nd-order Butterworth, as
``pepper_left_arm``'s conditioning, docs/model.md §2.9). The frame hold is done by the input
callable: frames fall on the step grid, so it equals the diagram's ``SampleHold`` exactly.
With ``detected`` wired, the CPG's ``detected`` input receives the held detection flag.

Every member of the grid (noise × drop × f × seeds) is one member of ONE batched simulation
per mode. Per member: cycles to lock (the first time after which |f0/f − 1| ≤ 5 % holds for 3
input cycles, times f; f0 = √((1+σs−σf)/(τm τs))/2π with σs the mean of the two cells), the PLV
of the true input and the output over [T − 10 s, T] (the simulation runs ``MARGIN_S`` past T and
the output is padded by its last input cycle, so that its Hilbert phase at the window's end is
valid), and the state invariants.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cpgblocks.analysis.figures import figure
from cpgblocks.blocks.basic import Constant
from cpgblocks.blocks.conditioning import LowPass
from cpgblocks.controllers.joint_cpg import SIGMA_RANGE, joint_cpg
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import ParameterError
from cpgblocks.experiments.metrics import f0_from_sigma_s, instantaneous_phase, sigma_s_for
from cpgblocks.scenarios import camera_model

MODES = ("paper", "fast", "robust")
NOISES = (0.0, 0.05, 0.1, 0.2)
DROPS = (0.0, 0.05, 0.1, 0.2)
FREQS = (0.3, 0.6, 1.0, 1.4)
DURATION_S = 60.0
#: Simulated past the end of the measured record, so its last Hilbert phases are valid.
MARGIN_S = 2.0
PLV_S = 10.0
FPS = 10.0
LOCK_TOL = 0.05
HOLD_CYCLES = 3.0
DT = 0.01
RECORD_EVERY = 2
#: A_f within this factor of its floor A_min = 1e-6 counts as on the floor.
FLOOR_FACTOR = 10.0
FLOOR_S = 1.0
RECORD = ("offset", "fl_E.sigma_s", "fl_F.sigma_s", "al_E.A_f", "al_F.A_f")


@dataclass(frozen=True)
class Member:
    noise: float
    drop: float
    f_hz: float
    seed: int


def members(seeds: int = 3, noises=NOISES, drops=DROPS, freqs=FREQS) -> list[Member]:
    """The grid, noise-major: noise × drop × f × seed."""
    if not (isinstance(seeds, int) and seeds >= 1):
        raise ParameterError(f"seeds = {seeds!r} must be an integer ≥ 1")
    return [Member(float(n), float(d), float(f), s) for n in noises for d in drops
            for f in freqs for s in range(seeds)]


def camera_frames(grid: Sequence[Member], t_end: float):
    """Frames (n, B) as the camera sees each member's sine, and their detection flags (n, B)."""
    t = np.arange(int(math.floor(t_end * FPS + 1e-9)) + 1) / FPS
    held, det = [], []
    for i, m in enumerate(grid):
        rng = np.random.default_rng([m.seed, i])
        (h,), d = camera_model((np.sin(2 * np.pi * m.f_hz * t),), m.noise, m.drop, rng)
        held.append(h)
        det.append(d)
    return t, np.stack(held, axis=1), np.stack(det, axis=1).astype(float)


def frame_hold(t_frames: np.ndarray, frames: np.ndarray):
    """A vectorised callable of time that holds each frame row until the next."""
    def f(t):
        i = np.searchsorted(t_frames, np.asarray(t, float) + 1e-9, side="right") - 1
        return frames[np.clip(i, 0, len(t_frames) - 1)]
    return f


def harness(mode: str, detected: bool = True, **cpg_options) -> Diagram:
    """Camera signal → 5 Hz low-pass → JointCPG (``mode``), pos_mes = 0.

    Inputs ``H`` (held frame value) and, with ``detected``, ``D`` (its detection flag)."""
    d = Diagram("robustness", "one JointCPG behind the camera model")
    cpg = joint_cpg("cpg", weighted=False, entrainment=mode, **cpg_options)
    d.add("cpg", cpg)
    d.add("lp", LowPass(order=2))
    d.add("p", Constant(), value=0.0)
    d.connect("p.y", "cpg.pos_mes", dimensionless=True)
    d.connect("lp.y", "cpg.F")
    d.expose_input("H", "lp.u", description="held camera frame")
    if detected and "detected" in cpg.inputs_exposed:
        d.expose_input("D", "cpg.detected", description="held detection flag")
    return d


def cycles_to_lock(t: np.ndarray, f0: np.ndarray, f: float, tol: float = LOCK_TOL,
                   hold_cycles: float = HOLD_CYCLES, t_end: float | None = None) -> float:
    """Cycles of the input until |f0/f − 1| ≤ tol holds for ``hold_cycles``; inf if never."""
    t_end = t[-1] if t_end is None else t_end
    ok = np.abs(f0 / f - 1.0) <= tol
    step = t[1] - t[0]
    n = int(math.ceil(hold_cycles / (f * step))) + 1
    bad = np.concatenate([[0], np.cumsum(~ok)])
    start = np.arange(len(t) - n + 1)
    good = (bad[start + n] - bad[start]) == 0
    good &= t[start + n - 1] <= t_end + 1e-9
    hits = np.nonzero(good)[0]
    return float(t[hits[0]] * f) if hits.size else math.inf


def invariants(t, sig_e, sig_f, af_e, af_f, f_hz, sigma_range=SIGMA_RANGE,
               a_min: float = 1e-6) -> dict:
    """The state invariants of one member: booleans (True: broken)."""
    sig = np.stack([sig_e, sig_f])
    af = np.stack([af_e, af_f])
    finite = bool(np.all(np.isfinite(sig)) and np.all(np.isfinite(af)))
    step = t[1] - t[0]
    on_floor = np.any(af <= FLOOR_FACTOR * a_min, axis=0)
    longest, run = 0, 0
    for v in on_floor:
        run = run + 1 if v else 0
        longest = max(longest, run)
    with np.errstate(invalid="ignore"):
        return {
            "non_finite": not finite,
            "sigma_below_zero": bool(np.nanmin(sig) < 0.0),
            "sigma_above_3x": bool(np.nanmax(sig) > 3.0 * sigma_s_for(f_hz)),
            "sigma_out_of_range": bool(np.nanmin(sig) < sigma_range[0]
                                       or np.nanmax(sig) > sigma_range[1]),
            "A_f_floor_1s": bool(longest * step > FLOOR_S),
        }


def run_mode(mode: str, grid: Sequence[Member], detected: bool = True,
             duration: float = DURATION_S, params: dict | None = None, **cpg_options) -> dict:
    """One batched simulation of ``grid`` in ``mode``: per-member lists (module docstring).

    ``params`` overrides parameters of the harness (``"cpg.fll.gamma"``…)."""
    t_end = duration + MARGIN_S
    tf, frames, det = camera_frames(grid, t_end)
    d = harness(mode, detected, **cpg_options)
    inputs = {"H": frame_hold(tf, frames)}
    if "D" in d.inputs_exposed:
        inputs["D"] = frame_hold(tf, det)
    res = d.compile().simulate(t_end, DT, inputs=inputs, batch=len(grid), params=params,
                               record=[f"cpg.{n}" for n in RECORD],
                               record_every=RECORD_EVERY)
    t = np.asarray(res.time)
    arr = {n: np.asarray(res[f"cpg.{n}"]).reshape(len(t), -1) for n in RECORD}
    keep = t <= duration + 1e-9
    tail = keep & (t >= duration - PLV_S - 1e-9)
    out = {"cycles_to_lock": [], "plv": [], "invariants": []}
    for b, m in enumerate(grid):
        f0 = f0_from_sigma_s(0.5 * (arr["fl_E.sigma_s"][:, b] + arr["fl_F.sigma_s"][:, b]))
        with np.errstate(invalid="ignore"):
            out["cycles_to_lock"].append(cycles_to_lock(t[keep], np.nan_to_num(f0[keep]),
                                                        m.f_hz))
        y = arr["offset"][:, b]
        if np.all(np.isfinite(y)) and np.ptp(y[tail]) > 0:
            ph_out = instantaneous_phase(y, period=int(round(1 / (m.f_hz * (t[1] - t[0])))))
            ph_in = 2 * np.pi * m.f_hz * t - np.pi / 2
            out["plv"].append(float(np.abs(np.mean(np.exp(1j * (ph_in - ph_out)[tail])))))
        else:
            out["plv"].append(math.nan)
        out["invariants"].append(invariants(
            t[keep], arr["fl_E.sigma_s"][keep, b], arr["fl_F.sigma_s"][keep, b],
            arr["al_E.A_f"][keep, b], arr["al_F.A_f"][keep, b], m.f_hz))
    return out


#: The runs of :func:`robustness`: name -> (mode, detected wired). Names are keys of
#: robustness.json (``fast`` is the fast mode without ``detected``, as first measured).
VARIANTS = {"paper": ("paper", False), "fast": ("fast", False),
            "fast_with_detected": ("fast", True), "robust": ("robust", True),
            "robust_without_detected": ("robust", False)}


def cell_means(grid: Sequence[Member], values: Sequence[float]) -> dict:
    """Per (noise, drop, f) cell: the mean over seeds and the count of non-finite values."""
    cells: dict[tuple, list[float]] = {}
    for m, v in zip(grid, values, strict=True):
        cells.setdefault((m.noise, m.drop, m.f_hz), []).append(v)
    out = {}
    for key, vals in cells.items():
        a = np.asarray(vals, float)
        fin = a[np.isfinite(a)]
        out[key] = (float(fin.mean()) if fin.size else math.inf, int(a.size - fin.size))
    return out


def robustness(seeds: int = 3, variants=tuple(VARIANTS)) -> dict:
    """Every variant over the whole grid (one batched simulation each): the JSON content."""
    grid = members(seeds)
    runs = {name: run_mode(VARIANTS[name][0], grid, detected=VARIANTS[name][1])
            for name in variants}
    table = []
    for key in sorted({(m.noise, m.drop, m.f_hz) for m in grid}):
        row = {"noise": key[0], "drop": key[1], "f_hz": key[2]}
        for name, r in runs.items():
            c, never = cell_means(grid, r["cycles_to_lock"])[key]
            p, _ = cell_means(grid, r["plv"])[key]
            row[name] = {"cycles_to_lock": c, "never": never, "plv_last_10s": p}
        table.append(row)
    counts = {name: {k: int(sum(inv[k] for inv in r["invariants"]))
                     for k in r["invariants"][0]} for name, r in runs.items()}
    return {"grid": {"noise": list(NOISES), "drop": list(DROPS), "f_hz": list(FREQS),
                     "seeds": seeds, "duration_s": DURATION_S, "margin_s": MARGIN_S,
                     "fps": FPS, "lock_tolerance": LOCK_TOL, "hold_cycles": HOLD_CYCLES,
                     "plv_window_s": PLV_S, "sigma_range": list(SIGMA_RANGE)},
            "cells": table, "invariant_counts": counts, "runs": len(grid),
            "_members": grid, "_runs": runs}


def heat_maps(result: dict):
    """Figure: cycles to lock and PLV per variant, rows noise × drop, columns f."""
    names = list(result["invariant_counts"])
    rows = [(n, d) for n in NOISES for d in DROPS]
    fig = figure(3.2 * len(names), 7.0)
    for j, name in enumerate(names):
        for i, (key, vmax, cmap) in enumerate((("cycles_to_lock", 20.0, "viridis_r"),
                                               ("plv_last_10s", 1.0, "viridis"))):
            grid = np.full((len(rows), len(FREQS)), np.nan)
            for cell in result["cells"]:
                r = rows.index((cell["noise"], cell["drop"]))
                v = cell[name][key]
                grid[r, FREQS.index(cell["f_hz"])] = v if v is not None and math.isfinite(v) \
                    else np.nan
            ax = fig.add_subplot(2, len(names), i * len(names) + j + 1)
            im = ax.imshow(grid, aspect="auto", cmap=cmap, vmin=0.0 if i == 0 else 0.9,
                           vmax=vmax)
            ax.set_xticks(range(len(FREQS)), [f"{f:g}" for f in FREQS])
            ax.set_yticks(range(len(rows)), [f"{n:g}/{d:.0%}" for n, d in rows], fontsize=6)
            ax.set_title(f"{name}: {'cycles to lock' if i == 0 else 'PLV last 10 s'}",
                         fontsize=8)
            ax.set_xlabel("f (Hz)", fontsize=7)
            fig.colorbar(im, ax=ax)
    fig.tight_layout()
    return fig


def markdown_tables(result: dict, command: str, variants=("paper", "robust")) -> list[str]:
    """docs/model.md §11's robustness tables of ``result`` (:func:`robustness`'s JSON content,
    as written by ``command``): the invariant counts of every variant and, per variant of
    ``variants``, the whole grid (cycles to lock / PLV over the last 10 s, mean over seeds)."""
    counts = result["invariant_counts"]
    names = list(counts)
    g = result["grid"]
    def values(xs, fmt="{:g}"):
        return "{" + ", ".join(fmt.format(x) for x in xs) + "}"

    out = [f"### Robustness through the camera (`{command}`)", "",
           f"{result['runs']} runs per variant, one batched simulation each: noise "
           f"{values(g['noise'])} × drop {values(g['drop'], '{:.0%}')} × f {values(g['f_hz'])} "
           f"Hz × seeds 0…{g['seeds'] - 1} (§10, *Robustness*), {g['duration_s']:g} s each. "
           "Invariants broken (runs):", "",
           "| invariant | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    out += [f"| {k} | " + " | ".join(str(counts[n][k]) for n in names) + " |"
            for k in counts[names[0]]]
    for name in variants:
        out += ["", f"**{name}**: cycles to lock (runs of the {g['seeds']} that never lock) / PLV "
                "over the last 10 s; means over the seeds that lock (cycles) and over all (PLV).",
                "",
                "| noise | drop | " + " | ".join(f"{f:g} Hz" for f in g["f_hz"]) + " |",
                "|---|---|" + "---|" * len(g["f_hz"])]
        rows: dict[tuple, list[str]] = {}
        for c in result["cells"]:
            v = c[name]
            cyc = v["cycles_to_lock"]
            text = "never" if cyc is None or not math.isfinite(cyc) else f"{cyc:.1f}"
            if v["never"] and text != "never":
                text += f" ({v['never']})"
            rows.setdefault((c["noise"], c["drop"]), []).append(
                f"{text} / {v['plv_last_10s']:.3f}")
        out += [f"| {n:g} | {d:.0%} | " + " | ".join(r) + " |" for (n, d), r in rows.items()]
    return out + [""]


def main(argv: list[str] | None = None) -> int:
    """``python -m cpgblocks.analysis.robustness DIR/robustness.json``: §11's tables."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m cpgblocks.analysis.robustness ROBUSTNESS_JSON", file=sys.stderr)
        return 2
    try:
        result = json.loads(Path(args[0]).read_text(encoding="utf-8"))
        command = f"cpgblocks analyze robustness --seeds {result['grid']['seeds']}"
        text = "\n".join(markdown_tables(result, command, tuple(result["invariant_counts"])))
    except (OSError, ValueError, KeyError, TypeError) as e:
        print(f"{args[0]}: not a robustness.json of `cpgblocks analyze robustness` ({e})",
              file=sys.stderr)
        return 2
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
