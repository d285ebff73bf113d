"""Naming a user's model on the command line: ``package.module:factory`` or ``file.py:factory``.

The factory is a callable returning a :class:`~cpgblocks.core.diagram.Diagram` or a block (a
block is wrapped in a diagram that exposes every port under its own name). Settings given as
``name=value`` are split by their form:

* ``name=value`` (no dot): a keyword argument of the factory;
* ``block.param=value``: a parameter value (``Diagram.set``; nested paths allowed);
* ``block.state=value``: a state's start value (``Diagram.set_start``).

Every command that takes a user's model (``simulate``, ``fmu build --model``, ``analyze
--model``, ``sweep --model``) resolves it here, so every error reads the same way: one
:class:`~cpgblocks.core.errors.UsageError` naming the reference, what is wrong and what to do.
"""

from __future__ import annotations

import ast
import hashlib
import importlib
import importlib.util
import inspect
import math
import sys
import sysconfig
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

from cpgblocks.core.declaration import Block, SampledBlock, SymbolicBlock
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import CpgBlocksError, UsageError

FORMS = "'package.module:factory' or 'path/to/file.py:factory'"


@dataclass(frozen=True)
class Settings:
    """``name=value`` settings split into factory options, parameter and start values."""

    options: dict[str, Any] = field(default_factory=dict)
    values: dict[str, Any] = field(default_factory=dict)


def parse_value(text: str) -> Any:
    """A Python literal (number, string, tuple, bool, None) or, failing that, the text itself."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def parse_settings(items: Iterable[str], flag: str = "--set") -> Settings:
    """Split ``name=value`` items; a dotted name is a diagram value, a plain one an option."""
    settings = Settings()
    for item in items:
        name, eq, text = str(item).partition("=")
        name = name.strip()
        if not eq or not name or not text.strip():
            raise UsageError(f"{flag} {item!r}: expected NAME=VALUE (a factory option such as "
                             "n=3, or a parameter or start value such as block.param=0.2)")
        parts = name.split(".")
        if not all(p.isidentifier() for p in parts):
            raise UsageError(f"{flag} {item!r}: {name!r} is not a name or a dotted "
                             "block.param path")
        target = settings.values if len(parts) > 1 else settings.options
        if name in target:
            raise UsageError(f"{flag} {item!r}: {name!r} is set twice")
        target[name] = parse_value(text.strip())
    return settings


def split_model_ref(ref: str) -> tuple[str, str]:
    """``(module or file, factory)`` of a model reference, or a usage error naming the forms."""
    text = str(ref).strip()
    where, colon, factory = text.rpartition(":")
    if not colon or not where or not factory.isidentifier():
        raise UsageError(f"model {ref!r}: expected {FORMS}")
    return where, factory


def absolute_ref(ref: str) -> str:
    """``ref`` with a file path made absolute (a module reference as it is): a record of it
    names the same model from any working directory."""
    where, factory = split_model_ref(ref)
    if where.endswith(".py") or "/" in where or "\\" in where:
        return f"{Path(where).resolve()}:{factory}"
    return f"{where}:{factory}"


def _import_file(path: Path, ref: str) -> ModuleType:
    if not path.is_file():
        raise UsageError(f"model {ref!r}: file {path} not found")
    digest = hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:12]
    name = f"cpgblocks_user_{path.stem}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise UsageError(f"model {ref!r}: {path} cannot be loaded as a Python module")
    module = importlib.util.module_from_spec(spec)
    # Registered before running, as `import` does, so dataclasses and pickling find it.
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise UsageError(f"model {ref!r}: running {path} failed: "
                         f"{type(exc).__name__}: {exc}") from None
    return module


def _import_module(name: str, ref: str) -> ModuleType:
    # Like `python -m`, the working directory is searched first, so a package beside the user
    # is found without setting PYTHONPATH.
    cwd = str(Path.cwd())
    if cwd not in sys.path:
        sys.path.insert(0, cwd)
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name and (name == exc.name or name.startswith(exc.name + ".")):
            raise UsageError(f"model {ref!r}: no module named {exc.name!r} (looked in the "
                             f"working directory and on sys.path); give {FORMS}") from None
        raise UsageError(f"model {ref!r}: importing {name} failed: {exc}") from None
    except Exception as exc:
        raise UsageError(f"model {ref!r}: importing {name} failed: "
                         f"{type(exc).__name__}: {exc}") from None


def resolve_callable(ref: str) -> Callable:
    """The callable named by ``ref`` (``module:name`` or ``file.py:name``)."""
    where, name = split_model_ref(ref)
    if where.endswith(".py") or "/" in where or "\\" in where:
        module = _import_file(Path(where), ref)
    else:
        module = _import_module(where, ref)
    if not hasattr(module, name):
        public = sorted(n for n, v in vars(module).items()
                        if callable(v) and not n.startswith("_")
                        and getattr(v, "__module__", None) == module.__name__)
        raise UsageError(f"model {ref!r}: {where} has no {name!r}; its functions and classes: "
                         f"{', '.join(public) or 'none'}")
    obj = getattr(module, name)
    if not isinstance(obj, (Diagram, Block)) and not is_factory(obj):
        raise UsageError(f"model {ref!r}: {name} is a {type(obj).__name__}, not a factory "
                         "(a Python function or block class of your own returning a Diagram "
                         "or a block; built-ins and the standard library are refused)")
    return obj


def _standard_library(path: str) -> bool:
    site = {sysconfig.get_paths()[k] for k in ("purelib", "platlib")}
    std = {sysconfig.get_paths()[k] for k in ("stdlib", "platstdlib")}
    real = str(Path(path).resolve())
    inside = [d for d in std | site if real.startswith(str(Path(d).resolve()) + "/")]
    return bool(inside) and max(inside, key=len) in std - site


def is_factory(obj) -> bool:
    """Whether ``obj`` may be called as a model factory: a Python function or a class, not a
    built-in and not defined in the standard library (``os:system``, ``os:popen`` and their
    kind run commands, not models)."""
    if not (inspect.isfunction(obj) or inspect.isclass(obj)):
        return False
    if inspect.isclass(obj) and not issubclass(obj, (Block, Diagram)):
        return False
    module = (getattr(obj, "__module__", None) or "").partition(".")[0]
    if module in sys.stdlib_module_names:
        return False
    try:
        where = inspect.getfile(obj)
    except TypeError:  # a built-in class
        return False
    return not where.startswith("<") and not _standard_library(where)


def block_diagram(name: str, block: Block, description: str = "", *,
                  start: Mapping[str, float] | None = None, **values) -> Diagram:
    """A diagram holding ``block`` as ``name`` (with parameter ``values`` and ``start``
    values) and every port exposed under its own name."""
    d = Diagram(name, description or (inspect.getdoc(type(block)) or name).splitlines()[0])
    d.add(name, block, start=dict(start or {}), **values)
    for p in block.inputs:
        d.expose_input(p.name, f"{name}.{p.name}", size=p.size, unit=p.unit,
                       description=p.description)
    for p in block.outputs:
        d.expose_output(p.name, f"{name}.{p.name}")
    return d


def _call_factory(factory: Callable, ref: str, options: Mapping[str, Any]):
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        sig = None
    if sig is not None and options:
        takes_any = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
        known = [n for n, p in sig.parameters.items()
                 if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        unknown = [k for k in options if k not in known]
        if unknown and not takes_any:
            raise UsageError(f"model {ref!r}: the factory takes no option "
                             f"{', '.join(map(repr, unknown))}; its options: "
                             f"{', '.join(known) or 'none'}")
    try:
        return factory(**dict(options))
    except CpgBlocksError as exc:
        raise UsageError(f"model {ref!r}: the factory refused its options: {exc}") from None
    except Exception as exc:
        raise UsageError(f"model {ref!r}: the factory raised {type(exc).__name__}: {exc}") \
            from None


def _leaf(diagram: Diagram, path: str, ref: str, item: str):
    node: Any = diagram
    for part in path.split("."):
        if not isinstance(node, Diagram) or part not in node.blocks:
            where = node.name if isinstance(node, Diagram) else part
            names = ", ".join(node.blocks) if isinstance(node, Diagram) else "none"
            raise UsageError(f"model {ref!r}: {item!r}: {where} has no block {part!r} "
                             f"(blocks: {names or 'none'})")
        node = node.blocks[part]
    return node


def apply_values(diagram: Diagram, values: Mapping[str, Any], ref: str) -> None:
    """Set ``block.param`` parameters and ``block.state`` start values on ``diagram``."""
    for name, value in values.items():
        path, _, leaf_name = name.rpartition(".")
        item = f"{name}={value!r}"
        block = _leaf(diagram, path, ref, item)
        if isinstance(block, Diagram):
            raise UsageError(f"model {ref!r}: {item}: {path} is a subsystem; name a block "
                             f"inside it ({', '.join(block.blocks)})")
        params = [p.name for p in block.params]
        states = [s.name for s in getattr(block, "states", ())]
        try:
            if leaf_name in params:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise UsageError(f"model {ref!r}: {item}: a parameter takes one number "
                                     f"(got {type(value).__name__} {value!r})")
                diagram.set(name, value)
            elif leaf_name in states:
                if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                        not math.isfinite(value):
                    raise UsageError(f"model {ref!r}: {item}: a start value must be a finite "
                                     "number")
                diagram.set_start(name, value)
            else:
                raise UsageError(
                    f"model {ref!r}: {item}: block {path} has no parameter or state "
                    f"{leaf_name!r} (parameters: {', '.join(params) or 'none'}; states: "
                    f"{', '.join(states) or 'none'})")
        except UsageError:
            raise
        except CpgBlocksError as exc:
            raise UsageError(f"model {ref!r}: {exc}") from None


def load_model(ref: str, settings: Settings | Iterable[str] = ()) -> Diagram:
    """The diagram named by ``ref``, built with ``settings``' options and values."""
    if not isinstance(settings, Settings):
        settings = parse_settings(settings)
    obj = resolve_callable(ref)
    _, name = split_model_ref(ref)
    if isinstance(obj, (Diagram, Block)):
        if settings.options:
            raise UsageError(f"model {ref!r}: {name} is a ready-made {type(obj).__name__}, "
                             f"not a factory, so it takes no options "
                             f"({', '.join(settings.options)})")
        made = obj
    else:
        made = _call_factory(obj, ref, settings.options)
    if isinstance(made, (SymbolicBlock, SampledBlock)):
        made = block_diagram(type(made).__name__, made)
    if not isinstance(made, Diagram):
        raise UsageError(f"model {ref!r}: the factory returned a {type(made).__name__}; "
                         "expected a Diagram or a SymbolicBlock/SampledBlock")
    apply_values(made, settings.values, ref)
    return made
