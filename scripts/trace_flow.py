"""Follow a flow call by call and count how far a reader travels through the package's files.

    python scripts/trace_flow.py simulate      # cpgblocks.simulation.simulate of the joint CPG
    python scripts/trace_flow.py fmu-build     # cpgblocks fmu build RSCell --fmi 2, to the zip
    python scripts/trace_flow.py all [--edges | --json]

Every Python call is seen through ``sys.setprofile``; a call is attributed to the nearest
``cpgblocks`` frame on each side (calls through numpy, sympy or the standard library count as
the package code that made them; what a module body does while it is imported is left out).
A call between two files of the package is an *edge*; each
distinct edge is counted once, in the order the flow first takes it (a loop over nine blocks
crosses its edge once). Counted over the distinct edges:

* files: the package files the flow passes through;
* climbs: edges from a module of a lower layer into one of a higher layer (the layer table
  of ``tests/test_layers.py``; a module of the same package or layer is no climb);
* re-entries: edges into a file the flow had already entered by another edge (a reader who
  left it has to come back);
* of those, the returns: re-entries into a file that had, since it was entered, called into
  another file (the flow left it to call elsewhere and comes back into it, rather than calling
  a second time into a file that only answers, such as ``core/functions.py``).

Both flows run with an empty build cache (a temporary ``CPGBLOCKS_CACHE``), so the code
generation and the C compiler's call are on the path, and each in a fresh interpreter of its
own: sympy's cache and the package's memos, warmed by one flow, would hide calls of the next
(the FMU build traced after the simulation misses the neurons' calls into ``core/functions.py``).
Threads the flow starts are followed too. The C loop itself is not Python: the simulation's
flow ends at the ``ctypes`` call into it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "cpgblocks"
sys.path.insert(0, str(ROOT))


def _levels() -> dict[str, int]:
    """Package -> layer index (0 = base), from the one layer table, ``tests/test_layers.py``."""
    sys.path.insert(0, str(ROOT / "tests"))
    from test_layers import LAYERS
    return {pkg: i for i, (_, pkgs) in enumerate(LAYERS) for pkg in pkgs}


LEVEL = _levels()


def layer_of(rel: str) -> int:
    """The layer index (0 = base) of a package file ``cpgblocks/...`` (relative path)."""
    parts = Path(rel).with_suffix("").parts
    pkg = parts[1] if len(parts) > 1 and parts[1] != "__init__" else "cpgblocks"
    return LEVEL[pkg]


@dataclass
class Trace:
    """The distinct edges of one flow, in the order first taken."""

    edges: list[tuple[str, str]] = field(default_factory=list)
    seen: set[tuple[str, str]] = field(default_factory=set)

    def add(self, caller: str, callee: str) -> None:
        if caller != callee and (caller, callee) not in self.seen:
            self.seen.add((caller, callee))
            self.edges.append((caller, callee))

    def files(self) -> list[str]:
        return list(dict.fromkeys(f for edge in self.edges for f in edge))

    def climbs(self) -> list[tuple[str, str]]:
        return [(a, b) for a, b in self.edges if layer_of(b) > layer_of(a)]

    def reentries(self) -> list[tuple[str, str]]:
        entered, out = set(), []
        if self.edges:
            entered.add(self.edges[0][0])
        for a, b in self.edges:
            if b in entered:
                out.append((a, b))
            entered.add(b)
        return out

    def returns(self) -> list[tuple[str, str]]:
        entered, called_out, out = set(), set(), []
        if self.edges:
            entered.add(self.edges[0][0])
        for a, b in self.edges:
            if b in entered and b in called_out:
                out.append((a, b))
            entered.add(b)
            called_out.add(a)
        return out


def _package_file(frame) -> str | None:
    while frame is not None:
        name = frame.f_code.co_filename
        if name.startswith(str(PACKAGE)):
            return str(Path(name).relative_to(ROOT))
        frame = frame.f_back
    return None


def trace(run: Callable[[], object]) -> Trace:
    """The edges ``run()`` takes between the package's files."""
    found = Trace()
    importing: list = []  # module bodies running: an import's work is not the flow's

    def profile(frame, event, arg):
        if frame.f_code.co_name == "<module>":
            if event == "call":
                importing.append(frame)
            elif event == "return" and importing and importing[-1] is frame:
                importing.pop()
            return
        if event != "call" or importing:
            return
        callee = frame.f_code.co_filename
        if not callee.startswith(str(PACKAGE)):
            return
        caller = _package_file(frame.f_back)
        if caller is not None:
            found.add(caller, str(Path(callee).relative_to(ROOT)))

    threading.setprofile(profile)
    sys.setprofile(profile)
    try:
        run()
    finally:
        sys.setprofile(None)
        threading.setprofile(None)
    return found


def simulate_flow() -> Callable[[], object]:
    """``cpgblocks.simulation.simulate`` of the paper's joint CPG, forced, on the native path."""
    import numpy as np

    from cpgblocks.controllers.joint_cpg import joint_cpg
    from cpgblocks.simulation import simulate

    compiled = joint_cpg("cpg").compile(dt=0.01)  # before the flow: a diagram is its input

    def run():
        return simulate(compiled, 1.0, 0.01, backend="native", progress=False,
                        inputs={"F": lambda t: np.sin(2 * np.pi * 0.5 * t), "pos_mes": 0.0})
    return run


def fmu_build_flow(out: Path, cache: Path) -> Callable[[], object]:
    """``cpgblocks fmu build RSCell --fmi 2`` from the command line to the zip.

    In a checkout the FMU caches sit in the repository (``fmus/build/cache``, bound as default
    arguments at import): every default argument holding that folder is pointed at ``cache``
    so that the build runs whole."""
    import importlib

    from cpgblocks.cli import main
    from cpgblocks.fmi import build

    old = build.DEFAULT_CACHE
    for name in [m for m in sys.modules if m.startswith("cpgblocks.fmi")] + [
            "cpgblocks.fmi.export"]:
        module = importlib.import_module(name)
        for fn in vars(module).values():
            if getattr(fn, "__kwdefaults__", None):
                fn.__kwdefaults__.update({k: cache for k, v in fn.__kwdefaults__.items()
                                          if v == old})
            if getattr(fn, "__defaults__", None):
                fn.__defaults__ = tuple(cache if v == old else v for v in fn.__defaults__)

    def run():
        return main(["fmu", "build", "RSCell", "--fmi", "2", "--jobs", "1", "--out", str(out)])
    return run


def counts(found: Trace) -> dict:
    """The flow's counts and its edges, as ``--json`` prints them."""
    return {"files": len(found.files()), "climbs": len(found.climbs()),
            "reentries": len(found.reentries()), "returns": len(found.returns()),
            "edges": found.edges,
            "climb_edges": found.climbs(), "reentry_edges": found.reentries()}


def report(name: str, found: Trace, edges: bool) -> None:
    print(f"{name}: {len(found.files())} files, {len(found.climbs())} climbs, "
          f"{len(found.reentries())} re-entries ({len(found.returns())} of them returns; "
          f"{len(found.edges)} distinct edges)")
    if edges:
        climbs, back, ret = set(found.climbs()), set(found.reentries()), set(found.returns())
        for a, b in found.edges:
            marks = ("climb " if (a, b) in climbs else "") + (
                "re-entry (return)" if (a, b) in ret else "re-entry" if (a, b) in back else "")
            print(f"    {a} -> {b}  {marks}".rstrip())


def measure(flow: str) -> dict:
    """:func:`counts` of ``flow`` ("simulate" or "fmu-build"), traced in a fresh interpreter."""
    out = subprocess.run([sys.executable, __file__, flow, "--json"], check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0])
    ap.add_argument("flow", choices=("simulate", "fmu-build", "all"))
    out = ap.add_mutually_exclusive_group()
    out.add_argument("--edges", action="store_true", help="list every edge, climbs marked")
    out.add_argument("--json", action="store_true", help="print the counts as one JSON line")
    args = ap.parse_args(argv)
    if args.flow == "all":  # each flow in an interpreter of its own
        for flow in ("simulate", "fmu-build"):
            cmd = [sys.executable, __file__, flow] + [f"--{o}" for o in ("edges", "json")
                                                      if getattr(args, o)]
            subprocess.run(cmd, check=True)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["CPGBLOCKS_CACHE"] = str(Path(tmp) / "cache")
        if args.flow == "simulate":
            name, found = "simulate", trace(simulate_flow())
        else:
            flow = fmu_build_flow(Path(tmp) / "fmus", Path(tmp) / "fmu-cache")
            name, found = "fmu build", trace(flow)
    if args.json:
        print(json.dumps({"flow": name, **counts(found)}))
    else:
        report(name, found, args.edges)
    return 0


if __name__ == "__main__":
    sys.exit(main())
