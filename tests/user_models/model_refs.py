"""What the user-model tests share: the models written here (``models/``, outside the package)
as ``file.py:factory`` references, and the command line run in-process."""

from __future__ import annotations

from pathlib import Path

from cpgblocks.cli import main

MODELS = Path(__file__).parent / "models"
MATSUOKA = f"{MODELS / 'matsuoka.py'}:matsuoka"
FHN = f"{MODELS / 'fhn.py'}:fhn"
VDP = f"{MODELS / 'vdp.py'}:vdp"
NORMAL_FORM = f"{MODELS / 'normal_form.py'}:normal_form"


def cli(args, capsys):
    """``cpgblocks ARGS`` in this process: its exit code, stdout and stderr."""
    rc = main(args)
    out = capsys.readouterr()
    return rc, out.out, out.err
