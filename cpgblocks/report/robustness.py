"""The report's robustness subsection: ``cpgblocks analyze robustness``'s result, if present.

The grid (5 variants × 192 runs of 60 s) takes minutes, more than the report's main job, so the
report shows a ``robustness.json`` already written into its ``analysis/`` folder and otherwise
says how to make one.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from cpgblocks.report.html import Section


def _cycles(v) -> str:
    return "never" if v is None or not math.isfinite(v) else f"{v:.1f}"


def robustness_subsection(sec: Section, a_dir: Path) -> None:
    """Add the heading, the invariant counts, the clean-cell locks and the heat maps."""
    sec.heading("Robustness through the camera")
    path = a_dir / "robustness.json"
    if not path.is_file():
        sec.text(f"Not run: `cpgblocks analyze robustness --out {a_dir}` writes it "
                 "(docs/model.md §10).")
        return
    res = json.loads(path.read_text())
    counts = res["invariant_counts"]
    names = list(counts)
    keys = list(next(iter(counts.values())))
    sec.table(["invariant broken (runs)", *names],
              [[k, *(counts[n][k] for n in names)] for k in keys],
              caption=f"{res['runs']} runs per variant (noise × drop × f × seeds)")
    rows = [[c["noise"], f"{c['drop']:.0%}", c["f_hz"],
             *(f"{_cycles(c[n]['cycles_to_lock'])} / {c[n]['plv_last_10s']:.3f}"
               for n in names)]
            for c in res["cells"] if c["noise"] <= 0.05 and c["drop"] <= 0.05]
    sec.table(["noise", "drop", "f (Hz)", *(f"{n}: cycles / PLV" for n in names)], rows,
              caption="cells with noise ≤ 0.05 and drop ≤ 5 %: mean over seeds")
    for png in res.get("plots", []):
        sec.figure(a_dir / png, "robustness: cycles to lock and PLV")
