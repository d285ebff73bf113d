"""docs/blocks.md's walkthrough, run as written: its declaration becomes ``matsuoka.py``, each
``cpgblocks`` command of the section runs in a fresh folder, and the results it quotes are
checked (against closed forms and an independent scipy integration of the same equations)."""

import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cpgblocks.cli import main

DOC = Path(__file__).resolve().parents[2] / "docs" / "blocks.md"


def section() -> str:
    text = DOC.read_text(encoding="utf-8")
    start = text.index("## Walkthrough")
    return text[start:text.index("\n## ", start + 1)]


def declaration() -> str:
    (code,) = re.findall(r"```python\n(.*?)```", section(), re.S)
    return code


def commands() -> list[list[str]]:
    lines = [ln for block in re.findall(r"```sh\n(.*?)```", section(), re.S)
             for ln in block.replace("\\\n", " ").splitlines() if ln.strip()]
    assert all(ln.startswith("cpgblocks ") for ln in lines), lines
    return [shlex.split(ln)[1:] for ln in lines]


def matsuoka_period(tau=0.5, T=1.0, a=2.0, b=2.5, s=1.0) -> float:
    """The free-running period from scipy's integration of the equations, typed afresh."""
    def f(t, z):
        x1, v1, x2, v2 = z
        y1, y2 = max(x1, 0.0), max(x2, 0.0)
        return [(-x1 - b * v1 - a * y2 + s) / tau, (-v1 + y1) / T,
                (-x2 - b * v2 - a * y1 + s) / tau, (-v2 + y2) / T]
    sol = solve_ivp(f, (0, 80), [0.1, 0, 0, 0], method="DOP853", rtol=1e-11, atol=1e-12,
                    dense_output=True)
    t = np.linspace(40, 80, 400001)
    x = sol.sol(t)[0] - 0.2
    k = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    tc = t[k] - x[k] * (t[k + 1] - t[k]) / (x[k + 1] - x[k])
    return float(np.mean(np.diff(tc)))


@pytest.mark.slow
def test_the_walkthrough_runs_as_written(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "matsuoka.py").write_text(declaration())
    cmds = commands()
    assert [c[0] for c in cmds] == ["simulate", "analyze", "analyze", "analyze", "analyze",
                                    "sweep", "fmu", "fmu", "ssp", "ssp"]
    outputs = []
    for args in cmds:
        rc = main(args)
        out = capsys.readouterr()
        assert rc == 0, (args, out.err)
        outputs.append(out.out)
    text = section()
    hopf = json.loads((tmp_path / "out/hopf/hopf.json").read_text())
    assert abs(hopf["value"] - (1 + 0.5 / 1.0)) <= 1e-9 and "a = 1 + τ/T = 1.5" in text
    assert hopf["crossing_frequency_hz"] == pytest.approx(2 / (2 * np.pi), rel=1e-9)
    assert hopf["criticality"] == "undetermined"
    (eq,) = json.loads((tmp_path / "out/eq/equilibria.json").read_text())["equilibria"]
    assert eq["state"]["osc.x1"] == pytest.approx(1 / (1 + 1.2 + 2.5), abs=1e-14)
    cycle = json.loads((tmp_path / "out/cycle/limit_cycle.json").read_text())
    assert cycle["period_s"] == pytest.approx(matsuoka_period(), rel=1e-6)
    quoted = float(re.search(r"the period \((\S+) s\)", text).group(1))
    assert cycle["period_s"] == pytest.approx(quoted, abs=1e-4) and cycle["stable"]
    bode = json.loads((tmp_path / "out/bode/bode.json").read_text())
    assert bode["sine_dwell"]["max_abs_gain_error_db"] < 1e-3
    with np.load(tmp_path / "out/sweep.npz") as z:
        assert z["point_values"][:, 0] == pytest.approx(np.linspace(1.2, 2.0, 5))
        assert z["osc.y1"].shape[0] == 5
    assert "2/2 FMUs passed" in outputs[7]
    gap = float(re.search(r"max \|fmpy - cpgblocks\| = (\S+)", outputs[9]).group(1))
    assert gap <= 1e-12
