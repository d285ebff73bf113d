"""FMU build times: the whole catalog, FMI 2 and 3, cold (empty caches) and warm.

    .venv/bin/python benchmarks/fmu_build.py [--jobs 2] [--repeat 1]

Each run is a fresh process doing what ``cpgblocks fmu build --jobs N --out DIR`` does (the
command-line modules of ``fmu`` imported, then every catalog entry exported), with the FMU
caches in a temporary folder: cold with that folder empty, warm with it as the cold run left
it. Printed:
wall seconds and CPU seconds (the process and its children: workers and compilers), with the
load average before and after, since on a shared machine only the CPU seconds compare.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_RUN = """
import sys
import cpgblocks.cli, cpgblocks.fmi.cli  # what `cpgblocks fmu build` imports
from cpgblocks.fmi.catalog import catalog
from cpgblocks.fmi.export import export_catalog
built = export_catalog(list(catalog()), (2, 3), sys.argv[1], cache_dir=sys.argv[2],
                       jobs=int(sys.argv[3]))
print(len(built))
"""


def _timed(args: list[str]) -> tuple[float, float, str]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run(args, capture_output=True, text=True, check=True).stdout
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, out.strip()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2, help="models built at a time")
    ap.add_argument("--repeat", type=int, default=1, help="cold/warm pairs")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f}")
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory(prefix="fmu-build-bench-") as tmp:
            cmd = [sys.executable, "-c", _RUN, str(Path(tmp) / "out"), str(Path(tmp) / "cache"),
                   str(args.jobs)]
            for label in ("cold", "warm"):
                wall, cpu, n = _timed(cmd)
                print(f"{label}: {n} FMUs in {wall:.2f} s wall, {cpu:.2f} s CPU")
    print(f"load average {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
