"""Hand-written test models that bring up the C runtime (their ``model.c`` is not generated)."""

from __future__ import annotations

from cpgblocks.fmi.spec import FMUS_DIR, FmuSpec, Variable


def oscillator() -> FmuSpec:
    """Damped linear oscillator with a 0.1 s sample-and-hold of its position."""
    v = Variable
    variables = [
        v("k", "parameter", "fixed", 4.0, "1/s2", "stiffness", 0.0, 1e6),
        v("d", "parameter", "fixed", 0.5, "1/s", "damping", 0.0, 1e6),
        v("x", "local", "continuous", 1.0, "m", "position"),
        v("der(x)", "local", "continuous", None, "m/s", "velocity", derivative_of="x"),
        v("v", "local", "continuous", 0.0, "m/s", "velocity"),
        v("der(v)", "local", "continuous", None, "m/s2", "acceleration", derivative_of="v"),
        v("F", "input", "continuous", 0.0, "m/s2", "forcing acceleration"),
        v("y", "output", "continuous", None, "m", "position"),
        v("y_held", "output", "discrete", None, "m", "position held every 0.1 s"),
    ]
    return FmuSpec.make(
        "Oscillator", "damped linear oscillator (runtime test model)", variables,
        states=["x", "v"], outputs=["y", "y_held"],
        model_c=(FMUS_DIR / "tests_models" / "oscillator" / "model.c").read_text(),
        discrete_state="double held;", sample_periods=[0.1],
        dependencies={"y": ["x"], "y_held": [], "der(x)": ["v"], "der(v)": ["x", "v", "F"]},
    )
