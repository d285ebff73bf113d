"""OMSimulator for the tests: the prebuilt copy in ``tests/third_party/omsimulator/`` unpacked
once into the cache (checked against its SHA-256 first), or the installation that
``$CPGBLOCKS_OMSIMULATOR`` names; :func:`run_ssp` runs an SSP in it, in a process of its own."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np

from cpgblocks.cosim.ssp_nested import NS
from cpgblocks.paths import cache_root

HERE = Path(__file__).resolve().parent
TARBALL = HERE.parent / "third_party" / "omsimulator" / "omsimulator-linux64.tar.xz"
SHA256 = "a9c3be97fc54730070931854d060c25868265977d484ebeb332114c8cc1cd4b9"
#: Where the Python package sits in an installation (``install/``).
PACKAGE = Path("lib") / "x86_64-linux-gnu"
ENV = "CPGBLOCKS_OMSIMULATOR"


def _sha256(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def installation() -> Path:
    """The folder holding the ``OMSimulator`` Python package (and ``libOMSimulator.so`` one
    level up): ``$CPGBLOCKS_OMSIMULATOR`` (an ``install/`` folder or that package folder), else
    the prebuilt copy, unpacked into ``<cache>/omsimulator/<hash>/`` on first use."""
    named = os.environ.get(ENV)
    if named:
        root = Path(named)
        for cand in (root / PACKAGE, root):
            if (cand / "OMSimulator" / "__init__.py").is_file():
                return cand
        raise FileNotFoundError(f"${ENV} = {named}: no OMSimulator/__init__.py in it or in "
                                f"its {PACKAGE}; allowed: an OMSimulator install/ folder")
    target = cache_root() / "omsimulator" / SHA256[:16]
    if (target / "install" / PACKAGE / "OMSimulator" / "__init__.py").is_file():
        return target / "install" / PACKAGE
    got = _sha256(TARBALL)
    if got != SHA256:
        raise RuntimeError(f"{TARBALL}: SHA-256 {got}, expected {SHA256}")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=".unpack-"))
    try:
        with tarfile.open(TARBALL) as tf:
            tf.extractall(tmp, filter="data")
        os.rename(tmp, target)  # atomic: the folder is there whole or not at all
    except OSError:
        if not (target / "install").is_dir():  # not another process winning the race
            raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return target / "install" / PACKAGE


def unique_names(ssp: Path, out: Path) -> Path:
    """A copy of ``ssp`` whose nested systems' components and connectors are named by their
    path (``cpg1`` › ``E`` → ``cpg1_E``, its connector ``F`` → ``cpg1_F``).

    This OMSimulator flattens nested systems into one by the names of their components and
    connectors, so two subsystems with an element or a connector of the same name collide
    (``model.root.E already exists in the scope``); the copy changes nothing else (the
    structure, the connections, the bindings)."""
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)
    with zipfile.ZipFile(ssp) as zf:
        root = ET.fromstring(zf.read("SystemStructure.ssd"))
        entries = {n: zf.read(n) for n in zf.namelist() if n != "SystemStructure.ssd"}
    _rename(root.find("ssd:System", NS), "")
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", ET.tostring(root, encoding="unicode"))
        for name, data in entries.items():
            zf.writestr(name, data)
    return out


def _children(el: ET.Element, tag: str) -> list[ET.Element]:
    holder = el.find(f"ssd:{tag}s", NS)
    return list(holder) if holder is not None else []


def _rename(system: ET.Element, path: str) -> None:
    """Rename inside ``system`` (at ``path``, "" for the top) and below."""
    elements = {}
    for child in _children(system, "Element"):
        old = child.get("name")
        if child.tag == f"{{{NS['ssd']}}}System":
            _rename(child, f"{path}{old}_")
        new = f"{path}{old}" if path else old
        elements[old] = (new, child.tag == f"{{{NS['ssd']}}}System", f"{path}{old}_")
        child.set("name", new)
    own = {}
    if path:
        for c in _children(system, "Connector"):
            own[c.get("name")] = f"{path}{c.get('name')}"
            c.set("name", own[c.get("name")])
    for c in _children(system, "Connection"):
        for end in ("start", "end"):
            element = c.get(f"{end}Element")
            if element is None:
                c.set(f"{end}Connector", own.get(c.get(f"{end}Connector"),
                                                 c.get(f"{end}Connector")))
                continue
            new, is_system, inner = elements[element]
            c.set(f"{end}Element", new)
            if is_system:
                c.set(f"{end}Connector", f"{inner}{c.get(f'{end}Connector')}")


def run_ssp(ssp: Path, system: str, step: float, t_end: float, inputs: dict, outputs,
            workdir: Path, options=()) -> dict[str, np.ndarray]:
    """``outputs`` of ``ssp`` at every communication point, simulated by OMSimulator with the
    system ``inputs`` (name -> callable of t or a constant) set at each point."""
    n = int(round(t_end / step))
    times = np.arange(n + 1) * step
    spec = {"ssp": str(ssp), "system": system, "step": step, "t_end": t_end,
            "outputs": list(outputs), "options": list(options),
            "inputs": {k: [float(v(t) if callable(v) else v) for t in times]
                       for k, v in inputs.items()}}
    spec_path, out_path = workdir / f"{ssp.stem}.spec.json", workdir / f"{ssp.stem}.out.json"
    spec_path.write_text(json.dumps(spec))
    env = {**os.environ, "PYTHONPATH": str(installation())}
    proc = subprocess.run([sys.executable, str(HERE / "oms_run.py"), str(spec_path),
                           str(out_path)], env=env, capture_output=True, text=True, cwd=workdir,
                          timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(f"OMSimulator on {ssp.name} failed ({proc.returncode}):\n"
                           f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return {k: np.asarray(v) for k, v in json.loads(out_path.read_text()).items()}
