"""What generated code depends on, as a digest, for the caches of generated code.

A cache of generated code is keyed by its input (the fused system) and by the generator. The
generator enters as the digest of its modules' syntax trees without docstrings, so an edit to a
comment, a docstring or the layout keeps every cached result, and any change of logic drops it.
"""

from __future__ import annotations

import ast
import hashlib
from functools import lru_cache
from pathlib import Path
from types import ModuleType

import sympy as sp

from cpgblocks.core.compile import FusedSystem
from cpgblocks.core.discrete import declared

_SCOPES = (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)


def _is_docstring(statement: ast.stmt) -> bool:
    return (isinstance(statement, ast.Expr) and isinstance(statement.value, ast.Constant)
            and isinstance(statement.value.value, str))


def _without_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, _SCOPES) and node.body and _is_docstring(node.body[0]):
            node.body = node.body[1:] or [ast.Pass()]
    return tree


@lru_cache(maxsize=256)
def _module_digest(name: str, text: str) -> str:
    # parsing and dumping a module is slow next to a hash: once per text, not per artefact
    tree = _without_docstrings(ast.parse(text))
    return hashlib.sha256(name.encode() + b"\0" + ast.dump(tree).encode()).hexdigest()


def generator_digest(*modules: ModuleType) -> str:
    """The digest of ``modules``' code (not their comments or docstrings; a package stands for
    every module in it) and of sympy's version, which prints and simplifies the expressions."""
    files = []
    for module in modules:
        if hasattr(module, "__path__"):  # a package: all its modules, sub-packages included
            files += sorted(p for d in module.__path__ for p in Path(d).rglob("*.py"))
        else:
            files.append(Path(module.__file__))
    h = hashlib.sha256(sp.__version__.encode())
    for path in files:
        h.update(_module_digest(path.name, path.read_text()).encode())
    return h.hexdigest()


def structure_lines(system: FusedSystem) -> list[str]:
    """The fused system's equations and symbols as text, one item per line: what any generator
    reads of it (a back end adds what else its output carries, such as names or values)."""
    lines = [f"{a}={e}" for a, e in system.assignments]
    lines += [str(d) for d in system.derivatives]
    lines += [f"{n}:{g}" for n, g in system.guards]
    lines += [p.symbol.name for p in system.params]
    lines += [s.symbol.name for s in system.states + system.inputs + system.held + system.signals]
    # a declared sampled block by its declaration, which its C is generated from
    lines += [repr((q.path, type(q.block).__name__, getattr(q.block, "n", None),
                    q.block.lowered.text() if declared(q.block) else None,
                    sorted((k, [str(s) for s in v]) for k, v in q.inputs.items()),
                    sorted((k, [str(s) for s in v]) for k, v in q.outputs.items())))
              for q in system.sampled]
    return lines
