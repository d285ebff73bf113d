"""Where the package's non-Python files live, in a checkout and in an installed wheel.

A checkout (or an editable install) uses the repository's folders: ``fmus/`` (the FMUs' C
runtime, headers and sampled parts) and ``models/`` (the Pepper joint table and servo fit), and
keeps build caches next to them. A wheel carries copies of both as ``cpgblocks/_fmus`` and
``cpgblocks/_models`` (see ``pyproject.toml``) and keeps its caches in the user's cache folder
(``$CPGBLOCKS_CACHE``, default ``~/.cache/cpgblocks``), since site-packages may be read-only.
"""

from __future__ import annotations

import os
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
_REPO = _PACKAGE.parent


def _find(name: str, marker: str) -> tuple[Path, bool]:
    repo = _REPO / name
    if (repo / marker).is_file():
        return repo, True
    return _PACKAGE / f"_{name}", False


#: The FMUs' C: ``runtime/``, ``sampled/``, ``tests_models/`` and the standard's headers in
#: ``third_party/``.
FMUS_DIR, IN_CHECKOUT = _find("fmus", "runtime/instance.c")
#: The robot's data files (joint table from qibullet's URDF, identified servo fit).
MODELS_DIR = _find("models", "pepper_left_arm_joints.json")[0]
#: The repository's documentation (a checkout only): the templates of generated documents.
DOCS_DIR = _REPO / "docs"


def fmi_headers_dir(fmi_version: int) -> Path:
    """The FMI standard's C headers for ``fmi_version`` (2 or 3), vendored unmodified."""
    if fmi_version not in (2, 3):
        raise ValueError(f"FMI version {fmi_version!r} has no headers here; allowed: 2, 3")
    return FMUS_DIR / "third_party" / f"fmi{fmi_version}"


def cache_root() -> Path:
    """The user cache folder: ``$CPGBLOCKS_CACHE``, default ``~/.cache/cpgblocks``."""
    root = os.environ.get("CPGBLOCKS_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "cpgblocks"


def build_dir(checkout_path: str, name: str) -> Path:
    """``checkout_path`` (relative to the repository) in a checkout, else ``cache_root()/name``."""
    return _REPO / checkout_path if IN_CHECKOUT else cache_root() / name
