"""The main job: simulate the reference diagram and write a plot (grows into the full report)."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)


def run_demo(out_dir: str | Path = "out", progress: bool = True) -> dict:
    """Simulate the forced RS pair (eqs. 1–2) for 30 s and write ``forced_rs_pair.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cpgblocks.controllers.reference import forced_rs_pair

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = forced_rs_pair().compile().simulate(
        30.0, 1e-3, inputs={"F": lambda t: np.sin(2 * np.pi * 0.5 * t)}, progress=progress
    )
    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(res.time, res["F"], label="F (input)")
    ax.plot(res.time, res["VF"] - res["VE"], label="V_F − V_E")
    ax.set_xlabel("time (s)")
    ax.legend()
    fig.tight_layout()
    png = out / "forced_rs_pair.png"
    fig.savefig(png, dpi=100)
    plt.close(fig)
    elapsed = time.perf_counter() - t0
    log.info("demo written to %s in %.2f s", png, elapsed)
    return {"figure": str(png), "seconds": elapsed}
