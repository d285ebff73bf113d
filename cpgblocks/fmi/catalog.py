"""The registry of exportable blocks and composites, by FMU name.

Every symbolic block of the library (that builds with its default arguments), the declared
sampled blocks (:class:`~cpgblocks.core.discrete.DiscreteBlock`), the composites ``JointCPG``,
``PepperLeftArm``, their fast-entrainment variants ``JointCPGFast`` and ``PepperLeftArmFast``
and robust-entrainment variants ``JointCPGRobust`` and ``PepperLeftArmRobust`` (these four with
the input ``detected``, start 1), ``PepperJointHoldServo`` (ALMotion's command hold and the
joint servo) with its compatibility name ``PepperJointServo`` (:data:`COMPATIBILITY_NAMES`),
and the variants that need constructor arguments (the printed forms of the paper's equations,
the unweighted output, …) under names of their own.
Each entry makes a :class:`~cpgblocks.core.diagram.Diagram`; a single block is wrapped in a
diagram that exposes all its ports under their own names, so its parameters and states are
``NAME.param`` and ``NAME.state``.
"""

from __future__ import annotations

import importlib
import inspect
import logging
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass

from cpgblocks import controllers
from cpgblocks.core.declaration import Block, SymbolicBlock
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.discrete import declared
from cpgblocks.core.errors import CpgBlocksError, FmuError
from cpgblocks.core.model_ref import block_diagram
from cpgblocks.robot.servo import pepper_joint_hold_servo

log = logging.getLogger(__name__)

#: Modules whose block classes are exported one FMU each.
BLOCK_MODULES = (
    "cpgblocks.blocks.basic",
    "cpgblocks.blocks.conditioning",
    "cpgblocks.blocks.frequency_estimation",
    "cpgblocks.blocks.neurons",
    "cpgblocks.blocks.output",
    "cpgblocks.blocks.plasticity",
    "cpgblocks.blocks.servo_simple",
)
#: The default internal step of an FMU's co-simulation: the project's base step.
DEFAULT_STEP = 1e-3
#: PepperLeftArmFast's internal step. The loop of CPG3 runs without its start-up confidence
#: (``CPG3_FLL``, n_c = 0), so the kink of its power floor max(v² + q², a_min²) (guard
#: ``cpg3.fll.hold``) reaches σs at full gain, and RK4 across the kink converges as h² to h³:
#: the step is the largest 1 ms/2^k meeting the step-halving criterion of docs/fmus.md
#: ("Co-simulation", tested in tests/fmi/test_fmi_me_flags.py).
FAST_ARM_STEP = 2.5e-4
COMPOSITES = ("JointCPG", "PepperLeftArm", "PepperJointServo", "JointCPGFast",
              "PepperLeftArmFast", "JointCPGRobust", "PepperLeftArmRobust",
              "PepperJointHoldServo")
#: FMU names kept for the FMUs users built before a clearer name was given: old -> new. Each
#: builds the same content as the new name (under its own model name); the Python class
#: ``PepperJointServo`` (:mod:`cpgblocks.robot.servo`) is the servo alone, the FMU of that name
#: the hold and the servo.
COMPATIBILITY_NAMES = {"PepperJointServo": "PepperJointHoldServo"}

#: Blocks built with constructor arguments, one FMU each: name -> (module, class, arguments,
#: what differs from the default construction). The printed forms are the paper's text as
#: printed; docs/model.md gives the evidence for the defaults.
BLOCK_VARIANTS: dict[str, tuple[str, str, dict, str]] = {
    "RSCellPrinted": ("cpgblocks.blocks.neurons", "RSCell", {"inhibition": "printed"},
                      "eq. (1) as printed: the inhibition is a sigmoid of the cell's own y"),
    "InputWeightLearningPrinted": ("cpgblocks.blocks.plasticity", "InputWeightLearning",
                                   {"gate": "printed"},
                                   "eq. (9) with the printed ε gate tanh²(ξF)"),
    "MotorOutputPrinted": ("cpgblocks.blocks.output", "MotorOutput", {"sign": "printed"},
                           "eqs. (6)/(10) with the printed sign, MN_F − MN_E"),
    "MotorOutputUnweighted": ("cpgblocks.blocks.output", "MotorOutput", {"weighted": False},
                              "the unweighted output of eq. (6) instead of eq. (10)"),
    "InputNormalizerWindow": ("cpgblocks.blocks.conditioning", "InputNormalizer",
                              {"mode": "window"},
                              "mapped by the span seen over a window (inputs max, min)"),
    "LowPassFirstOrder": ("cpgblocks.blocks.conditioning", "LowPass", {"order": 1},
                          "first order instead of second"),
    "SumDifference": ("cpgblocks.blocks.basic", "Sum", {"signs": "+-"}, "y = u0 − u1"),
}

#: JointCPG built with the options of ``joint_cpg``: name -> (options, what differs).
COMPOSITE_VARIANTS: dict[str, tuple[dict, str]] = {
    "JointCPGPrintedInhibition": ({"inhibition": "printed"},
                                  "the cells' inhibition as printed in eq. (1)"),
    "JointCPGPrintedGate": ({"eps_gate": "printed"}, "the ε gate of eq. (9) as printed, tanh²(ξF)"),
    "JointCPGPrintedSign": ({"output_sign": "printed"}, "the output sign as printed, MN_F − MN_E"),
    "JointCPGUnweighted": ({"weighted": False}, "output eq. (6), unweighted, instead of (10)"),
}


@dataclass(frozen=True)
class Entry:
    name: str
    kind: str  # "block" or "composite"
    make: Callable[[], Diagram]
    description: str = ""
    #: The FMU's default co-simulation internal step (``internalStepSize``, s).
    step: float = DEFAULT_STEP


def wrap_block(name: str, block: Block, description: str = "", *,
               start: dict | None = None, **values) -> Diagram:
    """A diagram holding ``block`` as ``name`` with every port exposed under its own name
    (:func:`cpgblocks.core.model_ref.block_diagram`)."""
    return block_diagram(name, block, description, start=start, **values)


def _block_classes() -> list[tuple[str, type]]:
    """The block classes of :data:`BLOCK_MODULES` that may be exported, in module order (not
    built yet: some need constructor arguments)."""
    out = []
    for modname in BLOCK_MODULES:
        mod = importlib.import_module(modname)  # a broken block module must fail, not skip
        for cname, cls in vars(mod).items():
            if not (inspect.isclass(cls) and cls.__module__ == modname):
                continue
            if issubclass(cls, SymbolicBlock) or declared(cls):
                out.append((cname, cls))
    return out


def _block_entry(cname: str, cls: type) -> Entry | None:
    """The entry of block class ``cls``; None if it does not build with its defaults."""
    try:
        cls()
    except (TypeError, CpgBlocksError, ValueError):
        log.info("catalog: %s needs constructor arguments, not exported", cname)
        return None

    def make(cls=cls, cname=cname):
        return wrap_block(cname, cls())

    return Entry(cname, "block", make, (inspect.getdoc(cls) or cname).splitlines()[0])


def _block_entries() -> dict[str, Entry]:
    out: dict[str, Entry] = {}
    for cname, cls in _block_classes():
        found = _block_entry(cname, cls)
        if found is not None:
            out[cname] = found
    return out


def _variant_entries() -> dict[str, Entry]:
    out: dict[str, Entry] = {}
    for name, (modname, cname, kwargs, what) in BLOCK_VARIANTS.items():
        cls = getattr(importlib.import_module(modname), cname)
        doc = (inspect.getdoc(cls) or cname).splitlines()[0]

        def make(cls=cls, kwargs=kwargs, name=name, doc=doc, what=what):
            return wrap_block(name, cls(**kwargs), f"{doc} ({what})")

        out[name] = Entry(name, "block", make, f"{cname}({_args(kwargs)}): {what}")
    factory = _from_controllers(("joint_cpg",))
    if factory is not None:
        for name, (options, what) in COMPOSITE_VARIANTS.items():

            def make(options=options, name=name, what=what):
                d = factory(**options)
                d.name, d.description = name, f"plastic CPG of one joint, {what}"
                return d

            out[name] = Entry(name, "composite", make,
                              f"JointCPG({_args(options)}): {what}")
    return out


def _args(kwargs: dict) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in kwargs.items())


def _pepper_joint_servo() -> Diagram:
    d = pepper_joint_hold_servo(name="PepperJointServo")
    d.description += " (the compatibility name of PepperJointHoldServo)"
    return d


def _from_controllers(names: tuple[str, ...]) -> Callable[[], Diagram] | None:
    """The first factory found among ``cpgblocks.controllers.*`` under one of ``names``."""
    for info in pkgutil.iter_modules(controllers.__path__):
        mod = importlib.import_module(f"cpgblocks.controllers.{info.name}")
        for n in names:
            obj = getattr(mod, n, None)
            if callable(obj):
                return obj
    return None


def _composite_entries() -> dict[str, Entry]:
    out = {"PepperJointHoldServo": Entry("PepperJointHoldServo", "composite",
                                         pepper_joint_hold_servo,
                                         "Pepper joint servo behind the 20 ms command hold"),
           "PepperJointServo": Entry("PepperJointServo", "composite", _pepper_joint_servo,
                                     "PepperJointHoldServo under its compatibility name")}
    # The ``*Fast`` variants: the fast entrainment mode (docs/model.md, "Fast entrainment").
    for name, candidates, options, step in (
            ("JointCPG", ("JointCPG", "joint_cpg"), {}, DEFAULT_STEP),
            ("PepperLeftArm", ("PepperLeftArm", "pepper_left_arm"), {}, DEFAULT_STEP),
            ("JointCPGFast", ("JointCPG", "joint_cpg"), {"entrainment": "fast"}, DEFAULT_STEP),
            ("JointCPGRobust", ("JointCPG", "joint_cpg"), {"entrainment": "robust"},
             DEFAULT_STEP),
            ("PepperLeftArmFast", ("PepperLeftArm", "pepper_left_arm"), {"entrainment": "fast"},
             FAST_ARM_STEP),
            ("PepperLeftArmRobust", ("PepperLeftArm", "pepper_left_arm"),
             {"entrainment": "robust"}, DEFAULT_STEP)):
        factory = _from_controllers(candidates)
        if factory is None:
            log.info("catalog: composite %s not available yet", name)
            continue

        def make(factory=factory, name=name, options=options):
            obj = factory(**options)
            if not isinstance(obj, Diagram):
                obj = getattr(obj, "diagram", obj)
            if isinstance(obj, Block):
                return wrap_block(name, obj)
            if not isinstance(obj, Diagram):
                raise FmuError(f"composite {name}: factory returned {type(obj).__name__}")
            return obj

        out[name] = Entry(name, "composite", make, name, step)
    return out


def catalog() -> dict[str, Entry]:
    """Every exportable FMU by name (blocks first, then composites)."""
    entries = _block_entries()
    entries.update(_composite_entries())
    entries.update(_variant_entries())
    return entries


def find(name: str) -> Entry | None:
    """The entry ``name`` of :func:`catalog` (None if it has none), building no other block:
    composites and variants override blocks of the same name, as in :func:`catalog`."""
    for entries in (_variant_entries, _composite_entries):
        found = entries().get(name)
        if found is not None:
            return found
    for cname, cls in reversed(_block_classes()):  # a later module's class overrides
        if cname == name:
            found = _block_entry(cname, cls)
            if found is not None:
                return found
    return None


def entry(name: str) -> Entry:
    found = find(name)
    if found is None:
        raise FmuError(f"no exportable block or composite named {name!r}; "
                       f"known: {', '.join(catalog())}")
    return found
