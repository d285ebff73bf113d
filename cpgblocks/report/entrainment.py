"""The fast entrainment mode beside the paper's rule, per interaction: lock time in cycles, PLV,
f0 wobble and the σs traces of both modes (docs/model.md, "Fast entrainment").

The paper-mode runs are the report's interactions; the fast mode runs on the same videos.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from cpgblocks.core.figure_style import legends_off_data
from cpgblocks.core.result_views import split_header
from cpgblocks.experiments.runner import build_controller, run_experiment
from cpgblocks.report.html import Section, number

JOINT_SHORT = {"LShoulderRoll": "SR", "LShoulderPitch": "SP", "LElbowYaw": "EY"}


def _cycles(x) -> str:
    return "never" if x is None else number(x)


def _read_sigma_s(path: Path) -> dict[str, np.ndarray]:
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        header = [split_header(h)[0] for h in next(reader)]  # with or without "[unit]"
        data = np.array([[float(v) for v in row] for row in reader])
    cols = {name: data[:, i] for i, name in enumerate(header)}
    out = {"time": cols["time"]}
    for joint in JOINT_SHORT:
        out[joint] = 0.5 * (cols[f"{joint}.sigma_s_E"] + cols[f"{joint}.sigma_s_F"])
    return out


def sigma_s_figure(name: str, paper_dir: Path, fast_dir: Path, png: Path) -> Path:
    """σs of the three joints in both modes, with σs*(f) of the scenario's input as a guide."""
    paper = _read_sigma_s(paper_dir / "traces.csv")
    fast = _read_sigma_s(fast_dir / "traces.csv")
    fig = Figure(figsize=(8, 6.5))
    axes = fig.subplots(3, 1, sharex=True)
    for ax, joint in zip(axes, JOINT_SHORT, strict=True):
        ax.plot(paper["time"], paper[joint], label="paper (eq. 7)", color="tab:blue")
        ax.plot(fast["time"], fast[joint], label="fast", color="tab:orange")
        ax.set_ylabel(f"σs {JOINT_SHORT[joint]}")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title(f"{name}: σs, paper rule and fast entrainment")
    axes[-1].set_xlabel("time (s)")
    legends_off_data(fig)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=90)
    return png


def comparison(sec: Section, paper: dict[str, dict], exp_dir: Path, out: Path, say) -> None:
    """Add the fast-versus-paper comparison to ``sec``.

    ``paper`` maps each interaction to its paper-mode metrics; the paper runs wrote their
    traces and videos in ``exp_dir/NAME``; the fast runs go to ``out/experiments_fast/NAME``.
    """
    fast_dir = out / "experiments_fast"
    controller, _ = build_controller("servo", entrainment="fast")
    compiled = controller.compile(0.01)
    rows = []
    sec.heading("Fast entrainment beside the paper's rule")
    sec.text("The same videos through the same tracker, with the fast entrainment mode "
             "(`--entrainment fast`: a frequency-locked loop on each CPG's input drives σs "
             "toward σs*(f̂) = τm τs (2πf̂)² − 1 + σf, eq. (7) kept at a tenth of its gain; "
             "docs/model.md). Lock: cycles of the input from the start of the half until f0, "
             "averaged over one input period, stays within 2 % of the input frequency. "
             "Wobble: (max − min) of f0 over the half's last 5 s, relative to the input "
             "frequency.")
    figures = []
    for name, pm in paper.items():
        say(f"    interaction {name}, fast entrainment")
        video = pm["input_source"].split(": ", 1)[-1]
        fm = run_experiment(name, fast_dir, video=video, video_from_scenario=True,
                            compiled=compiled, figures=False)
        for joint, pj in pm["joints"].items():
            fj = fm["joints"][joint]
            r = [name, JOINT_SHORT[joint]]
            for h in (0, 1):
                ph, fh = pj["halves"][h], fj["halves"][h]
                if not ph["f_input_hz"]:
                    r += ["still", "still"]
                    continue
                r += [_cycles(ph.get("time_to_lock_cycles")),
                      _cycles(fh.get("time_to_lock_cycles"))]
            r += [pj["plv_last_10s"], fj["plv_last_10s"],
                  pj["halves"][1].get("f0_wobble"), fj["halves"][1].get("f0_wobble")]
            rows.append([float("nan") if v is None else v for v in r])
        figures.append(sigma_s_figure(name, exp_dir / name, fast_dir / name,
                                      fast_dir / name / "sigma_s_modes.png"))
    sec.table(["interaction", "joint", "lock h1 paper (cycles)", "lock h1 fast",
               "lock h2 paper (cycles)", "lock h2 fast", "PLV last 10 s paper", "PLV fast",
               "f0 wobble h2 paper", "wobble fast"], rows,
              caption=f"From metrics.json of each mode: experiments/NAME/ and "
                      f"{fast_dir.name}/NAME/; lock in input cycles")
    for png in figures:
        sec.figure(png, f"The {png.parent.name} interaction: σs of each joint under the "
                        "paper's rule (eq. 7) and under fast entrainment.")
