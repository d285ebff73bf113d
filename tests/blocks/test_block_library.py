"""The block library to browse: ``cpgblocks.blocks`` re-exports, ``cpgblocks blocks [NAME]``."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest
import sympy as sp

import cpgblocks.blocks
from cpgblocks.cli import main
from cpgblocks.core.declaration import Block, Equations, Param, Port, State, SymbolicBlock
from cpgblocks.core.discrete import Discrete, DiscreteBlock, Invariant, Step, Store
from cpgblocks.library.catalog import equations, library


def _declared_in_package() -> set[str]:
    """Every block class declared in a module of cpgblocks.blocks, found by walking them."""
    out = set()
    for info in pkgutil.iter_modules(cpgblocks.blocks.__path__):
        mod = importlib.import_module(f"cpgblocks.blocks.{info.name}")
        out |= {n for n, c in vars(mod).items() if inspect.isclass(c) and issubclass(c, Block)
                and c.__module__ == mod.__name__}
    return out


def test_the_package_re_exports_every_block():
    from cpgblocks.blocks import JointCommand, Lag  # the documented import
    assert Lag.__module__ == "cpgblocks.blocks.basic"
    assert JointCommand.__module__ == "cpgblocks.blocks.output"
    assert set(cpgblocks.blocks.__all__) == _declared_in_package()
    assert set(dir(cpgblocks.blocks)) >= set(cpgblocks.blocks.__all__)


def test_the_library_holds_the_package_and_the_robot_servo():
    lib = library()
    assert set(lib) == _declared_in_package() | {"PepperJointServo", "CommandHold"}
    assert lib["PepperJointServo"].ref == "cpgblocks.robot.servo:PepperJointServo"


def run(args, capsys):
    rc = main(args)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_list_shows_every_block_with_ports_and_parameters(capsys):
    rc, out, _ = run(["blocks"], capsys)
    assert rc == 0
    heads = [line for line in out.splitlines() if not line.startswith(" ")]
    assert [h.split(" — ")[0] for h in heads] == [i.ref for i in library().values()]
    assert "cpgblocks.blocks.basic:Lag — First-order lag: τ dy/dt = k·u − y." in heads
    lag = out.split("cpgblocks.blocks.basic:Lag")[1].split("\ncpgblocks.")[0]
    assert "    in    u [1]" in lag
    assert "    param tau = 0.1 s (range 1e-09 … 1e+06) — time constant" in lag
    assert "    state y [1], starts at 0 — lag output" in lag
    assert "    needs arguments: LinearSystem(A, B, C, D, x0=None)" in out
    assert "    sampled every 0.02 s (default)" in out.split(":CommandHold")[1]


def test_one_block_shows_its_equations(capsys):
    rc, out, _ = run(["blocks", "lag"], capsys)
    assert rc == 0 and "equations:" in out
    line = next(x for x in out.splitlines() if x.strip().startswith("dy/dt = "))
    k, u, y, tau = sp.symbols("k u y tau")
    assert sp.simplify(sp.sympify(line.split("=", 1)[1]) - (k * u - y) / tau) == 0
    rc, out, _ = run(["blocks", "cpgblocks.blocks.neurons:RSCell", "--latex"], capsys)
    assert rc == 0 and r"\dot{V} = " in out and r"\mathrm{guard}_{A_f_floor}" in out


def test_unknown_block_exits_2_with_the_closest_names(capsys):
    rc, _, err = run(["blocks", "Lagg"], capsys)
    assert rc == 2
    assert err.strip() == ("cpgblocks: error: unknown block 'Lagg'; did you mean Lag? "
                           "(list them: cpgblocks blocks)")


class Pendulum(SymbolicBlock):
    """A pendulum of length l: θ'' = −(g/l) sin θ + u."""

    params = (Param("l", 1.0, "m", (1e-3, 1e2), "length"),)
    states = (State("th", 0.1, "rad"), State("w", 0.0, "rad/s"))
    inputs = (Port("u", unit="rad/s^2"),)
    outputs = (Port("th", unit="rad"),)

    def equations(self, s):
        return Equations(der={"th": s.x.w, "w": -9.81 / s.p.l * sp.sin(s.x.th) + s.u.u},
                         out={"th": s.x.th}, guards={"upright": sp.cos(s.x.th) < 0})


def test_equations_of_a_block_the_library_does_not_ship():
    lines = equations(Pendulum())
    assert lines[0] == "dth/dt = w"
    assert lines[1] == "dw/dt = u - 9.81*sin(th)/l"
    assert lines[-1] == "guard upright: engaged while cos(th) < 0"


class Delay2(DiscreteBlock):
    """Two samples of delay in a ring of 2: y = u two hits ago."""

    inputs = (Port("u"),)
    outputs = (Port("y"),)
    discrete = (Discrete("buf", 2), Discrete("head", integer=True, range=(0, 1)))

    def step(self, s):
        d = s.d
        return Step(update={"buf": Store(d.head, s.u.u), "head": 1 - d.head},
                    out={"y": d.buf[d.head]},
                    invariants=[Invariant(sp.Ge(d.head, 0), "the head indexes the ring")])


def test_equations_of_a_declared_sampled_block_the_library_does_not_ship():
    lines = equations(Delay2(period=0.1))
    assert lines == ["at each hit, from the state before it:", "  buf[head] ← u",
                     "  head ← 1 - head", "then, from the new state:", "  y = buf[head]",
                     "invariant: head >= 0 (the head indexes the ring)"]


def test_a_diagram_name_says_what_builds_it(capsys):
    rc, out, _ = run(["blocks", "PepperJointHoldServo"], capsys)
    assert rc == 0 and out.startswith("PepperJointHoldServo is a diagram, not a block: "
                                      "cpgblocks.robot.servo:pepper_joint_hold_servo()")
    assert "    block hold: CommandHold\n    block servo: PepperJointServo\n" in out


@pytest.mark.parametrize("name", ["Lag", "PepperJointServo", "CommandHold", "RSCell"])
def test_every_shown_block_prints(name, capsys):
    rc, out, _ = run(["blocks", name], capsys)
    assert rc == 0 and out.startswith(library()[name].ref)


DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_docs_show_the_current_catalog_and_pictures():
    """Every block has its row (the rows' text follows the docstrings: regenerated, not
    pinned, so editing a docstring does not fail here)."""
    page = (DOCS / "blocks.md").read_text()
    rows = re.findall(r"^\| `([\w.]+:\w+)` \|", page, re.M)
    assert rows == [i.ref for i in library().values()], \
        "stale catalog: run python docs/make_images.py"
    for name in ("readme_plot.png", "pepper_left_arm.svg", "joint_cpg.svg"):
        assert (DOCS / "img" / name).stat().st_size > 1000
        assert f"img/{name}" in page
    readme = (DOCS.parent / "README.md").read_text()
    assert "docs/img/readme_plot.png" in readme and "docs/img/pepper_left_arm.svg" in readme


def test_the_servo_block_and_the_fmu_of_its_name_say_what_each_is(capsys):
    """The block PepperJointServo is the servo alone; the FMU of that name is hold + servo,
    the compatibility name of PepperJointHoldServo: both listings say so."""
    _, out, _ = run(["blocks"], capsys)
    head = next(x for x in out.splitlines()
                if x.startswith("cpgblocks.robot.servo:PepperJointServo "))
    assert "the servo alone" in head and "PepperJointHoldServo" in head
    _, out, _ = run(["fmu", "list"], capsys)
    line = next(x for x in out.splitlines() if x.startswith("PepperJointServo "))
    assert "compatibility name of PepperJointHoldServo" in line
    assert next(x for x in out.splitlines() if x.startswith("PepperJointHoldServo "))
