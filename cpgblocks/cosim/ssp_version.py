"""SSP 1.0 and 2.0 files read alike.

An SSD or SSV states its format version on its root element (``version="1.0"``, SSP 1.0
§5.1; OMSimulator writes ``version="2.0"``). SSP 2.0 keeps the 1.0 elements this project reads
(systems, components, connectors, connections, parameter bindings, units, default
experiment), so a 2.x file is read as 1.0: :func:`as_ssp1` maps its root's version to ``1.0``
(and an ``SSP2`` namespace, where a file uses one, to ``SSP1``) before the SSP 1.0 XSDs and the
reader see it. Anything the 1.0 schema does not know is then reported by validation, naming
the element.
"""

from __future__ import annotations

import re

from cpgblocks.core.errors import FmuError

#: the SSD/SSV format versions read
VERSIONS = ("1", "2")
_ROOT = re.compile(rb"<(?P<tag>[\w.-]+:)?(SystemStructureDescription|ParameterSet)\b[^>]*>",
                   re.S)
_VERSION = re.compile(rb'\bversion\s*=\s*"([^"]*)"')


def version(xml: bytes) -> str | None:
    """The ``version`` attribute of the SSD or SSV root element (None if absent)."""
    m = _ROOT.search(xml)
    v = _VERSION.search(m.group(0)) if m else None
    return v.group(1).decode("utf-8", "replace") if v else None


def as_ssp1(xml: bytes, where: str) -> bytes:
    """``xml`` (an SSD or SSV of SSP 1.x or 2.x) as SSP 1.0 text; other versions are an
    :class:`FmuError` naming the file and the version."""
    found = version(xml)
    if found is None or found.split(".")[0] == "1":
        return xml
    if found.split(".")[0] not in VERSIONS:
        raise FmuError(f"SSP import: {where} has version {found!r}; allowed: SSP 1.x or 2.x")
    m = _ROOT.search(xml)
    root = _VERSION.sub(b'version="1.0"', m.group(0), count=1)
    xml = xml[:m.start()] + root + xml[m.end():]
    return xml.replace(b"http://ssp-standard.org/SSP2/", b"http://ssp-standard.org/SSP1/")
