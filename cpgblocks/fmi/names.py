r"""Structured variable names, as the FMI standard defines them.

``variableNamingConvention="structured"`` (FMI 2.0 §2.2.9, FMI 3.0 §2.4.7.5.1) fixes a
grammar for every variable name, one that is regular, so one regular expression checks it:

    name        = identifier | "der(" identifier ["," unsignedInteger] ")"
    identifier  = B-name [arrayIndices] {"." B-name [arrayIndices]}
    B-name      = nondigit {digit | nondigit} | Q-name
    Q-name      = "'" (Q-char | escape) {Q-char | escape} "'"
    arrayIndices = "[" unsignedInteger {"," unsignedInteger} "]"

An escape is a backslash and one of ' " ? \ a b f n r t v. fmpy checks the same grammar with an
Earley parser (the catalog's checks spent most of their time there: docs/performance.md), and
reads the escape "\\" as one backslash, so that a lone backslash passes
there and not here.
"""

from __future__ import annotations

import re

_Q_CHAR = r"[A-Za-z0-9_!#$%&()*+,\-./:;<>=?@\[\]^{}|~ ]"
_ESCAPE = r"\\['\"?\\abfnrtv]"
_B_NAME = rf"(?:[A-Za-z_][A-Za-z0-9_]*|'(?:{_Q_CHAR}|{_ESCAPE})+')"
_INDICES = r"(?:\[[0-9]+(?:,[0-9]+)*\])"
_IDENTIFIER = rf"{_B_NAME}{_INDICES}?(?:\.{_B_NAME}{_INDICES}?)*"
STRUCTURED_NAME = re.compile(rf"{_IDENTIFIER}|der\({_IDENTIFIER}(?:,[0-9]+)?\)")


def is_structured_name(name: str) -> bool:
    """Whether ``name`` follows the structured naming convention."""
    return STRUCTURED_NAME.fullmatch(name) is not None


#: What a flat name may not contain (FMI 2.0 §2.2.9): carriage return, line feed, tab.
FLAT_FORBIDDEN = {"\r": "carriage return", "\n": "line feed", "\t": "tab"}


def name_problems(model_description) -> list[str]:
    """The variable names of an fmpy ``ModelDescription`` that break its naming convention,
    one problem each, worded as fmpy's ``validate_fmu`` words them."""
    problems = []
    for v in model_description.modelVariables:
        if model_description.variableNamingConvention == "flat":
            problems += [f'Variable "{v.name}" (line {v.sourceline}) contains an illegal {what} '
                         "character." for ch, what in FLAT_FORBIDDEN.items() if ch in v.name]
        elif not is_structured_name(v.name):
            problems.append(f'"{v.name}" (line {v.sourceline}) is not a legal variable name for '
                            'naming convention "structured".')
    return problems
