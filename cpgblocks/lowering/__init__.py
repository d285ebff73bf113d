"""Lowering: from a fused system's sympy expressions to code, shared by every back end.

The Python and C expression printers, parameter hoisting and common-subexpression emission, the
integrators' tableaux, the declared sampled blocks' C, the exp waves and the one C emitter of the
C back ends (native loop and FMUs) and the C compiler probe. It sits between ``core`` and the
back ends (``python_backend``, ``native``, ``fmi``), which never import each other; see
``docs/architecture.md``.
"""
