"""Generate ``docs/model.md``: the model, every correction and default, equations from the blocks.

    python -m cpgblocks.experiments.model_doc [--out docs/model.md] [--no-metrics]

The prose is ``docs/templates/model.md``; the equations are printed by each block's
:meth:`~cpgblocks.core.declaration.SymbolicBlock.latex` and the parameter tables come from the
declarations, so the document cannot drift from the code. Unless ``--no-metrics``, the last
section runs the four interactions with the defaults
(:func:`cpgblocks.experiments.runner.run_experiment`, both entrainment modes) and quotes the
measured metrics.
"""

from __future__ import annotations

import argparse
import inspect
import math
import sys

from cpgblocks.blocks import (
    AmplitudeLearning,
    BlendedFrequencyLearning,
    FrequencyLearning,
    FrequencyLockedLoop,
    HarmonicFrequencyLockedLoop,
    HeldFrequencyLearning,
    InputNormalizer,
    InputWeightLearning,
    JointCommand,
    LearningGate,
    LowPass,
    Motoneuron,
    MotorOutput,
    PatternFormation,
    RSCell,
    SampleHold,
    SensoryNeuron,
    SimpleServo,
    TrackedFrequencyLearning,
    WindowRange,
)
from cpgblocks.blocks.joint_table import read_table_file
from cpgblocks.controllers.joint_cpg import DEFAULTS
from cpgblocks.controllers.pepper_left_arm import CPG3_SPAN_MIN, REST_POSTURE
from cpgblocks.core.atomic import write_text
from cpgblocks.experiments.runner import run_experiment
from cpgblocks.paths import DOCS_DIR

#: (title, block) in document order.
BLOCKS = (
    ("RS rhythm cell, eqs. (1)–(2)", RSCell()),
    ("Pattern formation, eq. (3)", PatternFormation()),
    ("Sensory neuron, eq. (4)", SensoryNeuron()),
    ("Motoneuron, eq. (5)", Motoneuron()),
    ("Motor output, eqs. (6) and (10)", MotorOutput()),
    ("Frequency learning, eq. (7), corrected", FrequencyLearning()),
    ("Amplitude learning, eq. (8)", AmplitudeLearning()),
    ("Input-weight learning, eq. (9)", InputWeightLearning()),
    ("Input normaliser (fixed)", InputNormalizer("fixed")),
    ("Input normaliser (window)", InputNormalizer("window")),
    ("Low-pass 5 Hz (2nd-order Butterworth)", LowPass(2)),
    ("Joint command (rest + offset, clipped)", JointCommand()),
    ("First-order rate-limited servo (fallback)", SimpleServo()),
    ("Frequency-locked loop (fast entrainment)", FrequencyLockedLoop()),
    ("Frequency learning, eq. (7) with the loop's drive (fast entrainment)",
     TrackedFrequencyLearning()),
    ("Learning gate (robust entrainment, paper-mode options)", LearningGate()),
    ("Multi-resonant frequency-locked loop (robust entrainment)", HarmonicFrequencyLockedLoop()),
    ("Frequency learning, blended and bounded (robust entrainment)",
     BlendedFrequencyLearning()),
    ("Frequency learning, eq. (7) notched and pending (paper mode's hold_when_still)",
     HeldFrequencyLearning()),
)
SAMPLED = (
    ("Sample and hold (camera)", SampleHold()),
    ("Window range, eq. (10)", WindowRange()),
)

#: The document's prose, with ``{name}`` where :func:`generate` fills in tables and sections.
TEMPLATE = DOCS_DIR / "templates" / "model.md"


def _fmt(x) -> str:
    if isinstance(x, float):
        if math.isinf(x):
            return "∞" if x > 0 else "−∞"
        return f"{x:.6g}"
    return str(x)


def block_section(title: str, block) -> list[str]:
    """Markdown for one block: docstring summary, parameter/state tables, equations."""
    doc = (inspect.getdoc(type(block)) or "").split("\n\n")[0].replace("\n", " ")
    out = [f"### {title}: `{type(block).__name__}`", "", doc, ""]
    if block.params:
        out += ["| parameter | default | unit | range | description |", "|---|---|---|---|---|"]
        for p in block.params:
            lo, hi = p.range
            out.append(f"| `{p.name}` | {_fmt(p.default)} | {p.unit} | "
                       f"[{_fmt(lo)}, {_fmt(hi)}] | {p.description} |")
        out.append("")
    states = getattr(block, "states", ())
    if states:
        out.append("States: " + ", ".join(f"`{s.name}` (start {_fmt(s.start)})" for s in states)
                   + ".")
        out.append("")
    out.append("Inputs: " + (", ".join(f"`{p.name}`" for p in block.inputs) or "none")
               + "; outputs: " + ", ".join(f"`{p.name}`" for p in block.outputs) + ".")
    out.append("")
    if hasattr(block, "latex"):
        out += ["$$", r" \\ ".join(block.latex()), "$$", ""]
        guards = block.eqs.guards
        if guards:
            out.append("Guards: " + ", ".join(f"`{g}`" for g in guards) + ".")
            out.append("")
    return out


def metrics_section() -> list[str]:
    """Run the four interactions and tabulate the measured metrics."""
    res = run_experiment("all", figures=False)["experiments"]
    out = ["## 11 Measured metrics", "",
           "`cpgblocks experiment all --out DIR` with the defaults (RK4, dt = 10 ms, servo "
           "model, scenario camera samples at 10 fps). Each half measured over its last 5 s; "
           "PLV between the CPG input and the joint's measured position.", "",
           "| interaction | joint | f_in h1/h2 (Hz) | f0 h1/h2 (Hz) | σs h1/h2 | amplitude "
           "h1/h2 (rad) | PLV h1/h2 | PLV last 10 s | time to lock (s) |",
           "|---|---|---|---|---|---|---|---|---|"]

    def f(v, d=3):
        return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) \
            else f"{v:.{d}f}"

    for name, m in res.items():
        for joint, jm in m["joints"].items():
            h1, h2 = jm["halves"]
            out.append(
                f"| {name} | {joint} | {f(h1['f_input_hz'], 2)}/{f(h2['f_input_hz'], 2)} | "
                f"{f(h1['f0_hz'])}/{f(h2['f0_hz'])} | {f(h1['sigma_s'], 2)}/"
                f"{f(h2['sigma_s'], 2)} | {f(h1['amplitude_rad'])}/{f(h2['amplitude_rad'])} | "
                f"{f(h1['plv'])}/{f(h2['plv'])} | {f(jm['plv_last_10s'])} | "
                f"{f(jm['time_to_lock_s'], 1)} |")
    amp = res["amplitude"]["joints"]
    mov = res["movement"]["joints"]["LShoulderPitch"]["halves"]
    inf = res["infinity"]["joints"]
    out += ["",
            f"* **Amplitude**: commanded amplitude ratio (second/first half, human 0.5): "
            f"SR {amp['LShoulderRoll']['amplitude_ratio']:.2f}, "
            f"SP {amp['LShoulderPitch']['amplitude_ratio']:.2f}, "
            f"EY {amp['LElbowYaw']['amplitude_ratio']:.2f}.",
            f"* **Movement**: SP amplitude {mov[0]['amplitude_rad']:.4f} rad during the "
            f"horizontal wave, {mov[1]['amplitude_rad']:.3f} rad during the circle.",
            f"* **Infinity**: PLV over the last 10 s SR {inf['LShoulderRoll']['plv_last_10s']:.3f}"
            f", SP {inf['LShoulderPitch']['plv_last_10s']:.3f}, "
            f"EY {inf['LElbowYaw']['plv_last_10s']:.3f}.",
            "* **Time to lock** is measured against the 2 % band; the learned f0 carries a "
            "steady bias of −1.1 … +2.7 % (the cell runs at V/A_f ≈ 1, where f0(σs) of the "
            "linearised cell is only approximate), so a joint whose bias exceeds 2 % never "
            "'locks' although it is within the 3 % acceptance (SR in the infinity interaction)."
            " The frequency interaction's EY PLV over the last 10 s includes its late lock.",
            "* **Guards** engaged: " + "; ".join(
                f"{n}: " + (", ".join(f"{k} {v}" for k, v in m["guards_engaged"].items())
                            or "none") for n, m in res.items()) + f" (of {m['guard_steps']} "
            "steps).", ""]
    out += modes_table(res)
    return out + robustness_tables()


def robustness_tables() -> list[str]:
    """§11's robustness tables: ``docs/templates/robustness.md``, written from a real run by
    ``cpgblocks analyze robustness --seeds 3 --out DIR`` then
    ``python -m cpgblocks.analysis.robustness DIR/robustness.json`` (its 20-odd s are not spent
    at every regeneration of this document)."""
    path = TEMPLATE.parent / "robustness.md"
    if not path.is_file():
        return []
    return path.read_text(encoding="utf-8").rstrip("\n").split("\n") + [""]


def modes_table(paper: dict) -> list[str]:
    """Lock time in cycles, PLV, f0 wobble and overshoot of the three entrainment modes per
    joint and interaction."""
    runs = [paper] + [run_experiment("all", figures=False, entrainment=mode)["experiments"]
                      for mode in ("fast", "robust")]

    def c(h):
        if not h["f_input_hz"]:
            return "still"
        v = h.get("time_to_lock_cycles")
        return "never" if v is None else f"{v:.1f}"

    def pct(v):
        return "–" if v is None or not math.isfinite(v) else f"{100 * v:.1f} %"

    out = ["### The entrainment modes (`--entrainment paper` / `fast` / `robust`)", "",
           "Same runs, and `cpgblocks experiment all --entrainment fast` and `--entrainment "
           "robust`. Lock: cycles of the input from the start of the half until the "
           "cycle-averaged f0 stays within 2 % (`time_to_lock_cycles`); wobble: (max − min) of "
           "f0 over the half's last 5 s relative to the input frequency (`f0_wobble`); "
           "overshoot: `f0_overshoot` of the second half.", "",
           "| interaction | joint | lock h1 (cycles) | lock h2 (cycles) | PLV last 10 s "
           "| wobble h2 | overshoot h2 |", "|---|---|---|---|---|---|---|"]
    for name, m in paper.items():
        for joint in m["joints"]:
            js = [r[name]["joints"][joint] for r in runs]
            h1 = "/".join(c(j["halves"][0]) for j in js)
            h2 = "/".join(c(j["halves"][1]) for j in js)
            plv = "/".join(f"{j['plv_last_10s']:.3f}" for j in js)
            wob = "/".join(pct(j["halves"][1].get("f0_wobble")) for j in js)
            ovs = "/".join(pct(j["halves"][1].get("f0_overshoot")) for j in js)
            out.append(f"| {name} | {joint} | {h1} | {h2} | {plv} | {wob} | {ovs} |")
    return out + ["", "Each cell: paper / fast / robust.", ""]


def template_text() -> str:
    """The template of ``docs/model.md`` (in the repository's ``docs/``, so from a checkout)."""
    if not TEMPLATE.is_file():
        raise FileNotFoundError(f"the template {TEMPLATE} is missing; docs/model.md is generated "
                                "in a checkout of the repository")
    return TEMPLATE.read_text(encoding="utf-8")


def fill_template(text: str, fill: dict[str, str]) -> str:
    """``text`` with each ``{name}`` of ``fill`` replaced (other braces, LaTeX's, kept)."""
    for name, value in fill.items():
        text = text.replace("{" + name + "}", value)
    return text


def generate(with_metrics: bool = True) -> str:
    """The text of ``docs/model.md``."""
    defaults = "\n".join(["| name | value |", "|---|---|"]
                         + [f"| `{k}` | {_fmt(v)} |" for k, v in DEFAULTS.items()])
    rest = ", ".join(f"{k} {v}" for k, v in REST_POSTURE.items())
    table = read_table_file()
    joints = "\n".join(
        ["| joint | limits (rad) | max velocity (rad/s) | max effort (N·m) | rest (rad) | driven |",
         "|---|---|---|---|---|---|"]
        + [f"| {n} | {_fmt(j['lower'])} … {_fmt(j['upper'])} | {_fmt(j['velocity'])} | "
           f"{_fmt(j['effort'])} | {_fmt(j['rest'])} | {'yes' if j['driven'] else 'no'} |"
           for n, j in table["joints"].items()])
    blocks = [line for title, blk in BLOCKS for line in block_section(title, blk)]
    sampled = []
    for title, blk in SAMPLED:
        doc = (inspect.getdoc(type(blk)) or "").replace("\n", " ")
        sampled += [f"### {title}: `{type(blk).__name__}`", "", doc, ""]
    fill = {"defaults": defaults, "rest": rest, "span_min": f"{CPG3_SPAN_MIN:g}",
            "joints": joints, "urdf_version": str(table["provenance"]["package_version"]),
            "blocks": "\n".join(blocks), "sampled": "\n".join(sampled)}
    lines = [fill_template(template_text(), fill)]
    if with_metrics:
        lines += metrics_section()
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="generate docs/model.md from the block library")
    ap.add_argument("--out", default="docs/model.md", help="output file ('-' for stdout)")
    ap.add_argument("--no-metrics", action="store_true", help="skip the measured metrics")
    args = ap.parse_args(argv)
    text = generate(not args.no_metrics)
    if args.out == "-":
        sys.stdout.write(text)
    else:
        write_text(args.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
