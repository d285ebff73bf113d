"""Figures in the style of the paper's Figs. 4–7 (PNG, matplotlib's object API: no pyplot state).

``<name>.png`` (2×2): top left, the phase portrait of the joint positions (LShoulderRoll
against LShoulderPitch, green before the change, blue after); top right, SR's input (red) and
output (blue); bottom left, σs per joint (red SR, blue SP, green EY), or the sliding PLV per
joint for the infinity interaction (as Fig. 7); bottom right, SP's input and output.
``sigma_s.png``: σs and f0 per joint against the input frequency. ``plv.png`` (infinity): the
sliding PLV per joint.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from cpgblocks.core.atomic import atomic_path
from cpgblocks.core.figure_style import legends_off_data

COLOURS = {"LShoulderRoll": "tab:red", "LShoulderPitch": "tab:blue", "LElbowYaw": "tab:green"}
SHORT = {"LShoulderRoll": "SR", "LShoulderPitch": "SP", "LElbowYaw": "EY"}


def _io(ax, t, traces, joint):
    ax.plot(t, traces[f"{joint}.input"], color="tab:red", lw=1.0, label=f"{SHORT[joint]} input")
    ax.set_ylabel("input (normalised)", color="tab:red")
    ax.set_ylim(-1.15, 1.15)
    ax2 = ax.twinx()
    ax2.plot(t, traces[f"{joint}.offset"], color="tab:blue", lw=1.0,
             label=f"{SHORT[joint]} output")
    ax2.set_ylabel("output offset (rad)", color="tab:blue")
    lim = max(1e-3, float(np.nanmax(np.abs(traces[f"{joint}.offset"])))) * 1.15
    ax2.set_ylim(-lim, lim)
    ax.set_xlabel("time (s)")
    ax.set_title(f"{SHORT[joint]}: input (red) and output (blue)")


def interaction_figures(out_dir: Path, name: str, traces: dict, metrics: dict) -> list[Path]:
    """Write the figures of one interaction into ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    t = np.asarray(traces["time"])
    tc = metrics["t_change_s"]
    joints = list(metrics["joints"])
    paths = []

    fig = Figure(figsize=(12, 8))
    axes = fig.subplots(2, 2)
    ax = axes[0, 0]
    first = t <= tc
    sr, sp = traces["LShoulderRoll.pos"], traces["LShoulderPitch.pos"]
    ax.plot(sr[first], sp[first], color="tab:green", lw=0.8, label=f"t < {tc:g} s")
    ax.plot(sr[~first], sp[~first], color="tab:blue", lw=0.8, label=f"t > {tc:g} s")
    ax.set_xlabel("LShoulderRoll (rad)")
    ax.set_ylabel("LShoulderPitch (rad)")
    ax.set_title("phase portrait of the joint positions")
    ax.legend(loc="best", fontsize=8)
    _io(axes[0, 1], t, traces, "LShoulderRoll")
    ax = axes[1, 0]
    if name == "infinity":
        for j in joints:
            ax.plot(t, traces[f"{j}.plv_sliding"], color=COLOURS[j], lw=1.0, label=SHORT[j])
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("PLV (2 s window)")
        ax.set_title("PLV per joint")
    else:
        for j in joints:
            s = 0.5 * (traces[f"{j}.sigma_s_E"] + traces[f"{j}.sigma_s_F"])
            ax.plot(t, s, color=COLOURS[j], lw=1.0, label=SHORT[j])
        ax.set_ylabel("σs")
        ax.set_title("σs per joint")
    ax.set_xlabel("time (s)")
    ax.legend(loc="best", fontsize=8)
    _io(axes[1, 1], t, traces, "LShoulderPitch")
    fig.suptitle(f"{name} interaction")
    fig.tight_layout()
    p = out_dir / f"{name}.png"
    _save(fig, p)
    paths.append(p)

    fig = Figure(figsize=(10, 7))
    axes = fig.subplots(2, 1, sharex=True)
    for j in joints:
        s = 0.5 * (traces[f"{j}.sigma_s_E"] + traces[f"{j}.sigma_s_F"])
        axes[0].plot(t, s, color=COLOURS[j], lw=1.0, label=SHORT[j])
        axes[1].plot(t, traces[f"{j}.f0_hz"], color=COLOURS[j], lw=1.0, label=f"{SHORT[j]} f0")
        for h in metrics["joints"][j]["halves"]:
            if h["f_input_hz"]:
                axes[1].hlines(h["f_input_hz"], h["t_start_s"], h["t_end_s"], color=COLOURS[j],
                               ls="--", lw=0.8)
    axes[0].set_ylabel("σs")
    axes[1].set_ylabel("f0(σs) (Hz); dashed: input")
    axes[1].set_xlabel("time (s)")
    axes[0].legend(loc="best", fontsize=8)
    axes[1].legend(loc="best", fontsize=8)
    fig.suptitle(f"{name}: learned frequency")
    fig.tight_layout()
    p = out_dir / "sigma_s.png"
    _save(fig, p)
    paths.append(p)

    if name == "infinity":
        fig = Figure(figsize=(10, 4))
        ax = fig.subplots()
        for j in joints:
            ax.plot(t, traces[f"{j}.plv_sliding"], color=COLOURS[j], lw=1.0, label=SHORT[j])
        ax.set_ylim(0, 1.05)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("PLV (2 s window)")
        ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        p = out_dir / "plv.png"
        _save(fig, p)
        paths.append(p)
    return paths


def _save(fig, path: Path) -> None:
    legends_off_data(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
