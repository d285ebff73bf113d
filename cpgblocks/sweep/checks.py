"""A sweep's names and ranges checked against its model before any point runs: the swept keys
(parameters, ``x0:STATE`` start values), their bounds and the inputs (the recorded signals are
checked by :func:`cpgblocks.simulation.cli.check_record`, as ``simulate`` checks them)."""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence

from cpgblocks.core.errors import UsageError
from cpgblocks.core.run import unknown_name
from cpgblocks.simulation.cli import check_record, coverage_warnings, parse_input


def _listed(names: Sequence[str], limit: int = 16) -> str:
    shown = ", ".join(list(names)[:limit])
    return shown + (f", … ({len(names)} in all)" if len(names) > limit else "")


def _unit(unit: str) -> str:
    return f" {unit}" if unit and unit != "1" else ""


def check_keys(compiled, specs: Mapping[str, list[float]], extra: Sequence[str] = ()) -> None:
    """Every ``--param`` key names a parameter, a start value ``x0:STATE`` or one of
    ``extra`` (a catalog model's own keys); a range stays within the parameter's bounds."""
    system = compiled.system
    params = {p.name: p.spec for p in system.params}
    starts = [f"x0:{s.name}" for s in system.states]
    for name, (lo, hi, *_) in specs.items():
        if name in starts or name in extra or any(name.startswith(e + ".") for e in extra):
            continue
        if name not in params:
            said = unknown_name("parameter", name, [*params, *starts])
            raise UsageError(
                f"--param {name}: {said} "
                f"(parameters: {_listed(list(params))}; start values: {_listed(starts, 6)})")
        b_lo, b_hi = params[name].range
        for end, value in (("LO", lo), ("HI", hi)):
            if not b_lo <= value <= b_hi:
                side = "below the lower" if value < b_lo else "above the upper"
                raise UsageError(
                    f"--param {name}: {end} = {value:g} is {side} bound "
                    f"{b_lo if value < b_lo else b_hi:g} of {name} (allowed: [{b_lo:g}, "
                    f"{b_hi:g}]{_unit(params[name].unit)})")


def input_expressions(diagram, items: Sequence[str], command: str,
                      t_end: float) -> dict[str, object]:
    """``--input NAME=EXPR`` items checked with ``simulate``'s grammar, as ``{name: EXPR}``;
    the inputs not given are held at 0 and CSV tables that do not cover [0, ``t_end``] are
    warned about, both said on stderr as ``simulate`` says them."""
    ports = {p.name: p for p in diagram.inputs}
    exprs: dict[str, object] = {}
    values: dict[str, object] = {}
    for item in items:
        name, values[name] = parse_input(item, ports)  # raises the usage error of simulate
        exprs[name] = item.partition("=")[2].strip()
    for note in coverage_warnings(items, values, t_end):
        print(f"cpgblocks {command}: {note}", file=sys.stderr)
    held = [n for n in ports if n not in exprs]
    if held:
        print(f"cpgblocks {command}: inputs held at 0: {', '.join(held)}", file=sys.stderr)
        exprs.update({n: 0.0 for n in held})
    return exprs


__all__ = ["check_keys", "check_record", "input_expressions"]
