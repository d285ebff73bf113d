"""The options the commands share, defined once: one flag, default, help text and check each.

A command's ``register(subparsers)`` adds them with :func:`add`::

    from cpgblocks.core import cli_options as opts

    opts.add(p, "dt")                                  # --dt DT: default 0.01 s, finite > 0
    opts.add(p, "t_end", default=30.0)                 # --t-end T: finite > 0, the run's length
    opts.add(p, "t_end", required=True)                # required, and --config may supply it
    opts.add(p, "out", default="sweep.npz", suffixes=(".npz",))   # a result file
    opts.add(p, "out", default="out", folder=True)     # an output folder
    opts.add(p, "record", everything="the model's outputs")
    opts.add(p, "model", names=("rs_pair", "pepper_left_arm"), default="pepper_left_arm")

The shared names (:data:`SHARED`): ``out``, ``dt``, ``t_end``, ``record``, ``record_every``,
``set``, ``input`` (``NAME=EXPR``, repeatable), ``input_name`` (a driven input's name, as
``analyze`` takes it), ``model``, ``config``. Only ``t_end``, ``out`` and ``model`` take a
command's own default (how long a run is, where a result goes and which model a command studies
depend on what it does); every other option has one default everywhere.

Every check is an argparse ``type`` or ``action``, so a bad value is a usage error (one line,
exit code 2) naming the option, the value and what is allowed, also for a value read from
``--config`` (``cpgblocks.cli`` converts config values through the option's ``type``). Values
parse to: ``out`` a :class:`~pathlib.Path`; ``record`` a list of names (``None``: not given);
``set`` and ``input`` lists of ``NAME=...`` strings, each name once. A ``required`` option is not
argparse-required (a config file may supply it); :func:`missing` names the ones still unset
once the config is merged, which the command line refuses with exit code 2.

:class:`Parser` is the command line's parser class (``cpgblocks.cli`` builds every command's
with it): one-line usage errors with exit code 2 and the closest option or choice.

Options of one command check their values with the same pieces: :class:`Number` (finite, with
bounds, ``integer=True``; :data:`COUNT`, :func:`positive`), :class:`Names`,
:class:`UniqueAppend` and :func:`did_you_mean`.
"""

from __future__ import annotations

import argparse
import difflib
import math
import os
import re
from collections.abc import Iterable, Sequence
from pathlib import Path

from cpgblocks.core.errors import UsageError
from cpgblocks.core.model_ref import FORMS, split_model_ref

__all__ = ["COUNT", "SHARED", "HelpFormatter", "Names", "Number", "Parser", "UniqueAppend", "add",
           "did_you_mean", "missing", "out_folder", "positive"]


def did_you_mean(word: str, known: Iterable[str]) -> str:
    """``"; did you mean a, b?"`` for the known words closest to ``word``, or ``""``."""
    close = difflib.get_close_matches(str(word), [str(k) for k in known], n=3, cutoff=0.7)
    return f"; did you mean {', '.join(close)}?" if close else ""


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, except where there is none to show."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False or action.default == [] or \
                action.default is argparse.SUPPRESS or "%(default)" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """The command line's parser (its sub-commands' too): usage errors as one line naming
    where to look, exit code 2; help shows defaults; a misspelt option or choice gets the
    closest ones."""

    def __init__(self, *args, **kwargs):
        if kwargs.get("formatter_class") in (None, argparse.HelpFormatter,
                                             argparse.ArgumentDefaultsHelpFormatter):
            kwargs["formatter_class"] = HelpFormatter
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        choice = INVALID_CHOICE.search(message)
        if choice and "did you mean" not in message:
            message += did_you_mean(choice["value"], re.findall(r"'([^']*)'",
                                                                     choice["known"]))
        self.exit(2, f"{self.prog}: error: {message}; fix: see '{self.prog} --help'\n")

    def parse_known_args(self, args=None, namespace=None):
        """Unknown arguments are refused by the parser that saw them (the command's own,
        which knows its options), not collected for the top-level parser."""
        namespace, extras = super().parse_known_args(args, namespace)
        if extras:
            flags = [s for a in self._actions for s in a.option_strings]
            hints = "".join(did_you_mean(x.partition("=")[0], flags)
                            for x in extras if x.startswith("-"))
            self.error(f"unrecognized arguments: {' '.join(extras)}{hints}")
        return namespace, extras


INVALID_CHOICE = re.compile(r"invalid choice: '(?P<value>[^']*)' \(choose from (?P<known>.*)\)")


class Number:
    """An argparse ``type``: a finite number (``integer``: an integer) within the bounds.

    ``low``/``high`` are inclusive unless ``low_open``/``high_open``; :meth:`check` takes a
    number already parsed (a TOML value), ``__call__`` the command line's text.
    """

    def __init__(self, low: float | None = None, high: float | None = None, *,
                 integer: bool = False, low_open: bool = False, high_open: bool = False,
                 unit: str = ""):
        self.low, self.high, self.integer = low, high, integer
        self.low_open, self.high_open, self.unit = low_open, high_open, unit

    def allowed(self) -> str:
        kind = "an integer" if self.integer else "a finite number"
        unit = f" {self.unit}" if self.unit else ""
        if self.low is not None and self.high is not None:
            left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
            return f"{kind} in {left}{self.low:g}, {self.high:g}{right}{unit}"
        if self.low is not None:
            return f"{kind} {'>' if self.low_open else '≥'} {self.low:g}{unit}"
        if self.high is not None:
            return f"{kind} {'<' if self.high_open else '≤'} {self.high:g}{unit}"
        return kind

    def __call__(self, text: str) -> float | int:
        try:
            value = int(text) if self.integer else float(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(
                f"invalid value {text!r}: expected {self.allowed()}") from None
        return self.check(value, text)

    def check(self, value: float | int, text: str | None = None) -> float | int:
        ok = (not isinstance(value, bool) and isinstance(value, (int, float))
              and (not self.integer or isinstance(value, int)) and math.isfinite(value))
        if ok and self.low is not None:
            ok = value > self.low if self.low_open else value >= self.low
        if ok and self.high is not None:
            ok = value < self.high if self.high_open else value <= self.high
        if not ok:
            raise argparse.ArgumentTypeError(
                f"invalid value {text if text is not None else value!r}: expected "
                f"{self.allowed()}")
        return value if self.integer else float(value)


class Names:
    """An argparse ``type``: comma-separated names, each once (empty text: an empty list)."""

    def __call__(self, text: str) -> list[str]:
        names = [n.strip() for n in str(text).split(",") if n.strip()]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise argparse.ArgumentTypeError(
                f"invalid value {text!r}: {', '.join(twice)} named twice; name each once")
        return names


class _Assignment:
    """An argparse ``type``: ``NAME=VALUE`` with a name and a value (the value not parsed)."""

    def __init__(self, form: str):
        self.form = form

    def __call__(self, text: str) -> str:
        name, eq, value = str(text).partition("=")
        if not eq or not name.strip() or not value.strip():
            raise argparse.ArgumentTypeError(f"invalid value {text!r}: expected {self.form}")
        return str(text)


class UniqueAppend(argparse._AppendAction):
    """``action="append"`` of ``NAME=...`` items that refuses a second item of the same NAME."""

    def __call__(self, parser, namespace, values, option_string=None):
        name = str(values).partition("=")[0].strip()
        for old in getattr(namespace, self.dest, None) or ():
            if str(old).partition("=")[0].strip() == name:
                parser.error(f"argument {option_string}: {name!r} is given twice ({old!r} and "
                             f"{values!r}); give each name once")
        super().__call__(parser, namespace, values, option_string)


class _ModelRef:
    """An argparse ``type``: a model reference, or one of a command's model ``names``."""

    def __init__(self, names: Sequence[str] = ()):
        self.names = tuple(names)

    def __call__(self, text: str) -> str:
        if text in self.names:
            return text
        try:
            split_model_ref(text)
        except UsageError:
            named = f"{', '.join(self.names)} or " if self.names else ""
            raise argparse.ArgumentTypeError(
                f"invalid value {text!r}: expected {named}{FORMS}"
                f"{did_you_mean(text, self.names)}") from None
        return text


def _writable(folder: Path, text: str) -> None:
    """Refuse, before any work, a destination whose folder cannot be written: the nearest
    existing folder on the way (links followed) is a file, read-only or not ours."""
    near = Path(os.path.realpath(folder))
    while not near.exists() and near != near.parent:
        near = near.parent
    if not near.is_dir():
        raise argparse.ArgumentTypeError(
            f"invalid value {str(text)!r}: {near} is a file, not a folder")
    if not os.access(near, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(
            f"invalid value {str(text)!r}: {near} is not writable (a read-only file system or "
            "no permission); give a folder you can write")


def in_folder(text: str) -> str:
    """An argparse ``type``: a folder the command reads (``fmu check --dir``); it may be
    missing (the command says what to run first) or read-only, not a file."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(
            f"invalid value {text!r}: it exists and is not a folder; give the folder to read")
    return text


def out_folder(text: str) -> str:
    """An argparse ``type``: a folder the command writes into (checked as ``--out DIR``)."""
    return str(_OutPath(folder=True)(text))


class _OutPath:
    """An argparse ``type``: where a result goes, a folder or a file (with allowed suffixes)."""

    def __init__(self, folder: bool, suffixes: Sequence[str] = ()):
        self.folder, self.suffixes = folder, tuple(suffixes)

    def __call__(self, text: str) -> Path:
        path = Path(text)
        if self.folder:
            if path.exists() and not path.is_dir():
                raise argparse.ArgumentTypeError(
                    f"invalid value {str(text)!r}: it exists and is not a folder; give a folder")
            _writable(path, text)
            return path
        _writable(path.parent, text)
        if path.is_dir() or str(text).endswith(("/", "\\")):
            example = path / f"result{self.suffixes[0] if self.suffixes else ''}"
            raise argparse.ArgumentTypeError(
                f"invalid value {str(text)!r}: it is a folder; give the result's file name, "
                f"e.g. {str(example)!r}")
        if self.suffixes and path.suffix.lower() not in self.suffixes:
            allowed = " or ".join(s or "none" for s in self.suffixes)
            endings = " or ".join(repr(s) for s in self.suffixes if s)
            example = str(path.with_suffix(next(s for s in self.suffixes if s)))
            raise argparse.ArgumentTypeError(
                f"invalid value {str(text)!r}: the suffix must be {allowed}; give a name "
                f"ending in {endings}, e.g. {example!r}")
        return path


def positive(unit: str = "") -> Number:
    """A finite number > 0 (``unit`` for the message)."""
    return Number(0, low_open=True, unit=unit)


#: A count: an integer ≥ 1.
COUNT = Number(1, integer=True)


#: name -> (flag, metavar, help, default); ``None`` as the default: the command's own or none.
SHARED: dict[str, tuple[str, str, str, object]] = {
    "out": ("--out", "PATH", "output folder, or result file", None),
    "dt": ("--dt", "DT", "base step (s); sample periods must be multiples of it", 0.01),
    "t_end": ("--t-end", "T", "simulated time (s)", None),
    "record": ("--record", "SIGNALS", "comma-separated signals to keep, each named once", None),
    "record_every": ("--record-every", "N", "keep every N-th step", 1),
    "set": ("--set", "NAME=VALUE", "a factory option (name=value) or a parameter / start value "
            "(block.param=value); repeatable, each name once", None),
    "input": ("--input", "NAME=EXPR", "drive an external input; repeatable, each name once",
              None),
    "input_name": ("--input", "NAME", "the driven input (a port of the model)", None),
    "model": ("--model", "MODEL", f"a diagram of your own: {FORMS}", None),
    "config": ("--config", "TOML", "read option defaults from a TOML file: one table per "
               "command, e.g. [experiment] dt = 0.01, [fmu.build] out = \"dist\" (keys are the "
               "long option names, '-' or '_'); it may supply required options", None),
}


def add(parser, name: str, *, default=None, required: bool = False, help: str = "",
        folder: bool = False, suffixes: Sequence[str] = (), names: Sequence[str] = (),
        everything: str = "all", metavar: str | None = None) -> argparse.Action:
    """Add the shared option ``name`` (a key of :data:`SHARED`) to ``parser`` (or a group).

    ``default``: ``t_end``, ``out`` and ``model`` only (the others have one default).
    ``required``: no default; :func:`missing` reports it if neither the command line nor
    ``--config`` gives it.
    ``help``: appended to the shared help (what the option means for this command).
    ``folder``/``suffixes``: ``out`` is a folder, or a file with one of these suffixes
    (``""``: none).
    ``names``: model names ``model`` also accepts. ``everything``: what ``record`` keeps when
    not given. Returns the argparse action.
    """
    flag, meta, text, shared_default = SHARED[name]
    if default is not None and name not in ("t_end", "out", "model"):
        raise ValueError(f"option {name!r} has one default ({shared_default!r}) in every "
                         "command; only t_end, out and model take a command's own")
    default = shared_default if default is None else default
    if name == "out":
        text = "output folder" if folder else "result file"
    text = f"{text}; {help}" if help else text
    kw: dict = {"metavar": metavar or meta, "default": None if required else default}
    if name == "out":
        kw["type"] = _OutPath(folder, suffixes)
        kw["metavar"] = metavar or ("DIR" if folder else
                                    "|".join(f"FILE{s}" for s in suffixes if s) or "FILE")
    elif name == "dt" or name == "t_end":
        kw["type"] = positive("s")
    elif name == "record_every":
        kw["type"] = COUNT
    elif name == "record":
        kw["type"] = Names()
        text += f" (default: {everything})"
    elif name in ("set", "input"):
        kw.update(action=UniqueAppend, default=[],
                  type=_Assignment("NAME=VALUE" if name == "set" else "NAME=EXPR"))
    elif name == "model":
        kw["type"] = _ModelRef(names)
    if name == "config":
        kw["dest"] = "global_config"
    if required:
        text += " (required; --config may supply it)"
    action = parser.add_argument(flag, help=text, **kw)
    action.needed = required
    return action


def missing(parsers: Iterable[argparse.ArgumentParser], args: argparse.Namespace) -> list[str]:
    """The flags of required shared options (``add(..., required=True)``) of ``parsers`` that
    are still unset in ``args``."""
    return [a.option_strings[0] for p in parsers for a in p._actions
            if getattr(a, "needed", False) and getattr(args, a.dest, None) is None]
