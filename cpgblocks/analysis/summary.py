"""The few lines ``cpgblocks analyze`` prints on stderr beside its JSON: what was found (a
classification, the key numbers) and which files were written."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path


def _eig(pair) -> str:
    re, im = pair
    return f"{re:.4g}" if im == 0 else f"{re:.4g} {'+' if im > 0 else '-'} {abs(im):.4g}j"


def _equilibria(r: dict) -> list[str]:
    eqs = r.get("equilibria", [])
    lines = [f"{len(eqs)} equilibri{'um' if len(eqs) == 1 else 'a'}"]
    for k, e in enumerate(eqs):
        lam = max(e["eigenvalues"], key=lambda v: v[0]) if e["eigenvalues"] else None
        lines.append(f"  {k}: {e['classification']}"
                     + (f", least damped λ = {_eig(lam)} 1/s" if lam else ""))
    return lines


def _hopf(r: dict) -> list[str]:
    if r.get("value") is None:
        return [r.get("note", "no Hopf point")]
    return [f"Hopf point {r['param']} = {r['value']:.10g} (± {r['tolerance']:.1g}), "
            f"{r['direction']}",
            f"  crossing frequency {r['crossing_frequency_hz']:.6g} Hz "
            f"({r['crossing_frequency_rad_s']:.6g} rad/s)",
            f"  {r['criticality']}: {r['criticality_reason']}"]


def _limit_cycle(r: dict) -> list[str]:
    lines = [f"{'stable' if r['stable'] else 'unstable'} limit cycle, period "
             f"{r['period_s']:.8g} s ({r['frequency_hz']:.6g} Hz)",
             f"  trivial multiplier {_eig(r['trivial_multiplier'])}; the others: "
             + (", ".join(_eig(m) for m in r["nontrivial_multipliers"]) or "none")]
    lines += [f"  {n}: amplitude {a['amplitude']:.6g} (min {a['min']:.4g}, max {a['max']:.4g})"
              for n, a in r["outputs"].items()]
    return lines


def _bode(r: dict) -> list[str]:
    lines = [f"operating point {r.get('operating_point_class', '?')}; poles "
             + ", ".join(_eig(p) for p in r.get("poles", []))]
    dwell = r.get("sine_dwell")
    if dwell:
        lines.append(f"  sine dwell at {len(dwell['freqs_hz'])} frequencies: within "
                     f"{dwell['max_abs_gain_error_db']:.3g} dB and "
                     f"{dwell['max_abs_phase_error_deg']:.3g}° of the linear model")
    elif r.get("sine_dwell_note"):
        lines.append(f"  {r['sine_dwell_note']}")
    m = r.get("margins_unity_feedback", {})
    if m:
        gm, pm = m["gain_margin"], m["phase_margin_deg"]
        lines.append(f"  DC gain {m['dc_gain']:.6g}, unity-feedback gain margin "
                     f"{'∞' if gm is None else f'{gm:.4g}'}, phase margin "
                     f"{'∞' if pm is None else f'{pm:.4g}°'}")
    return lines


def _floquet(r: dict) -> list[str]:
    return [f"{'stable' if r.get('stable') else 'unstable'} forced orbit, period "
            f"{r.get('period_s', float('nan')):.6g} s; multiplier moduli "
            + ", ".join(f"{m:.4g}" for m in r.get("moduli", []))]


def _tongue(r: dict) -> list[str]:
    return [f"locked (PLV ≥ {r['threshold']}) at {r['locked_fraction']:.0%} of the "
            f"{len(r['freqs_hz'])} × {len(r['amplitudes'])} grid"]


_KIND: dict[str, Callable[[dict], list[str]]] = {
    "equilibria": _equilibria, "hopf": _hopf, "limit-cycle": _limit_cycle, "bode": _bode,
    "floquet": _floquet, "tongue": _tongue}


def _paper_equilibria(r: dict) -> list[str]:
    lines = []
    for key, what in (("rs_cell", "RS cell"), ("joint_cpg", "JointCPG, learning on")):
        eqs = r.get(key, {}).get("equilibria", [])
        classes = ", ".join(e["classification"] for e in eqs) or "none"
        lines.append(f"{what}: {len(eqs)} rest state(s), {classes}")
    return lines


def _paper_hopf(r: dict) -> list[str]:
    return [f"RS cell Hopf point σf* = {r['numeric']:.12g} (closed form 1 + τm/τs = "
            f"{r['analytic']:.12g}, error {r['error']:.2g}), crossing at "
            f"{r['crossing_frequency_rad_s']:.6g} rad/s"]


_PAPER: dict[str, Callable[[dict], list[str]]] = {
    "equilibria": _paper_equilibria, "hopf": _paper_hopf}


def summary(kind: str, result: dict, json_path: Path, out: Path, model: bool) -> str:
    """The human summary of one ``analyze`` run (the model analyses' results are read by key;
    the paper's analyses are summarised by the files they wrote)."""
    lines = [f"analyze {kind}:"]
    table = _KIND if model else _PAPER
    if kind in table:
        lines += table[kind](result)
    plots = [str(out / p) for p in result.get("plots", [])]
    lines.append(f"  wrote {json_path}" + (f" and {', '.join(plots)}" if plots else ""))
    return "\n".join(lines)
