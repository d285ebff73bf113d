"""What README.md, docs/*.md and the other folders' notes name exists: every file and module
path, every dotted ``cpgblocks.…`` name, every ``from cpgblocks… import …`` (in code blocks and
inline code), every ``cpgblocks COMMAND [SUB] --option`` and script option, every
``test_file.py::test_name``, every section cited by its title, every extra and environment
variable; the snippets a new user copies first (README's diagram, blocks.md's declarations,
the FMU snippets) run as written, and fmus.md's interface tables are current. Each check is
first shown to catch a planted wrong name, so a pass means something."""

from __future__ import annotations

import argparse
import ast
import functools
import importlib
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cpgblocks import cli

ROOT = Path(__file__).resolve().parents[1]
#: README.md, docs/ and the notes of the other folders (not what builds write under build/)
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
        *sorted((ROOT / "benchmarks").glob("*.md")),
        *sorted(p for folder in ("fmus", "tests") for p in (ROOT / folder).rglob("README.md")
                if "build" not in p.relative_to(ROOT).parts)]
PACKAGES = sorted(p.name for p in (ROOT / "cpgblocks").iterdir()
                  if (p / "__init__.py").exists())

#: Paths a doc names that are not in the repository by design, each with where it is instead.
ELSEWHERE = {
    "cpgblocks/_fmus": "the copy of fmus/ inside an installed wheel (pyproject.toml)",
    "cpgblocks/_models": "the copy of models/ inside an installed wheel (pyproject.toml)",
}

#: Source files a doc names by file name alone that are not in the repository, and what they are.
NOT_FILES = {
    "config.h": "written per FMU by cpgblocks.fmi.config_h",
    "key.c": "written per native library by cpgblocks.native.build",
    "common.h": "a file of the authors' C++ code (docs/model.md, Sources)",
    "pthread.h": "the system's header",
}

FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.M | re.S)
#: a path from the repository's root (not the tail of build/fmus/…, out/… or ../…)
ROOTED = re.compile(r"(?<![\w./-])((?:cpgblocks|docs|tests|scripts|benchmarks|models|fmus)/"
                    r"[\w./-]*\w)")
#: a module path inside the package, as architecture.md's trees write them (core/compile.py)
IN_PACKAGE = re.compile(r"(?<![\w./-])((?:" + "|".join(PACKAGES) + r")/[\w/]*\w\.py)\b")
DOTTED = re.compile(r"(?<![\w./-])(cpgblocks(?:\.\w+)+)")
FROM = re.compile(r"\bfrom[ \t]+(cpgblocks[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[\w \t,…]+)")
TEST_REF = re.compile(r"\b(test_\w+\.py)::(\w+\*?)")
FILE_NAME = re.compile(r"`(\w+\.(?:py|c|h))`")
#: a section cited by its title: docs/analysis.md, "Any model" or [blocks.md](blocks.md), "Units …"
CITED = re.compile(r"(\w+\.md)`?\)?,\s*[\"“]([^\"”\n]+)[\"”]")
EXTRAS = re.compile(r"(?:(?<![\w.])\.|\bcpgblocks)\[([\w,-]+)\]")   # not instance.[ch]
#: an environment variable or C macro of the project (CPGBLOCKS_CACHE, NAOQI_TOKEN, CPG_LANES)
VARIABLE = re.compile(r"\b((?:CPGBLOCKS|NAOQI|CPG)_[A-Z0-9_]*[A-Z0-9])\b")
LINK = re.compile(r"\]\(([^)\s#]+)(?:#[^)]*)?\)")
COMMAND = re.compile(r"(?:^|(?<!from)[\s/(])cpgblocks((?:\s+[^\s#|;&`)]+)*)")
SCRIPT = re.compile(r"\bpython\s+((?:benchmarks|scripts|docs)/[\w/]+\.py)((?:\s+[^\s#`|;&)]+)*)")
BARE = re.compile(r"^(?:" + "|".join(cli.COMMANDS) + r")\s.*--")


def code_texts(text: str) -> list[str]:
    """The code a doc shows, one line each: fenced blocks, indented blocks, inline code
    (a backslash-continued line joined)."""
    lines = [ln for m in FENCE.finditer(text)
             for ln in m.group(2).replace("\\\n", " ").splitlines()]
    prose = FENCE.sub("", text).replace("\\\n", " ")
    lines += [ln for ln in prose.splitlines() if ln.startswith("    ")]
    return lines + re.findall(r"`([^`\n]+)`", prose)


@functools.cache
def _repository_file_names() -> frozenset[str]:
    return frozenset(p.name for folder in ("cpgblocks", "tests", "scripts", "benchmarks", "fmus",
                                           "docs")
                     for p in (ROOT / folder).rglob("*.[pch]*")
                     if "build" not in p.relative_to(ROOT).parts)


def missing_paths(text: str, doc_dir: Path) -> list[str]:
    named = {m.rstrip(".") for m in ROOTED.findall(text)} - set(ELSEWHERE)
    bad = [p for p in sorted(named) if not (ROOT / p).exists()]
    bad += [p for p in sorted(set(IN_PACKAGE.findall(text)))
            if not (ROOT / "cpgblocks" / p).exists() and not (ROOT / p).exists()]
    bad += [n for n in sorted(set(FILE_NAME.findall(text)) - set(NOT_FILES))
            if n not in _repository_file_names()]
    bad += [t for t in sorted(set(LINK.findall(text)))
            if "://" not in t and not t.startswith("mailto:") and not (doc_dir / t).exists()]
    return bad


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for name in parts[i:]:
                obj = getattr(obj, name)
        except AttributeError:
            return False
        return True
    return False


def unresolved_names(text: str) -> list[str]:
    return [d for d in sorted({m.rstrip(".") for m in DOTTED.findall(text)}) if not _resolves(d)]


def failed_imports(text: str) -> list[str]:
    bad = []
    for line in ["\n".join(m.group(2) for m in FENCE.finditer(text)), *code_texts(text)]:
        for module, names in FROM.findall(line):
            for name in re.findall(r"\w+", re.sub(r"#.*", "", names)):
                if not _resolves(f"{module}.{name}"):
                    bad.append(f"from {module} import {name}")
    return sorted(set(bad))


def _subparsers(parser):
    return next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)


def _options(parser) -> set[str]:
    return {s for a in parser._actions for s in a.option_strings}


def _check_command(tokens: list[str], root) -> list[str]:
    """The problems of one shown command line (after ``cpgblocks``): an unknown command, or an
    option its command does not have. ``{a,b}`` and an upper-case placeholder (KIND) stand for
    alternatives: an option must belong to one of them."""
    i = 0
    while i < len(tokens) and tokens[i].startswith("-"):
        i += 2 if tokens[i] == "--config" else 1
    parsers, chain = [root], []
    while i < len(tokens):
        subs = [s for s in map(_subparsers, parsers) if s]
        if not subs:
            break
        tok = tokens[i].strip("[]")
        names = (tok.strip("{}").split(",") if tok.startswith("{") else
                 [n for s in subs for n in s.choices] if tok.isupper() else [tok])
        found = [s.choices[n] for s in subs for n in names if n in s.choices]
        if not found:
            if re.fullmatch(r"[a-z][a-z-]*", tok):
                return [f"no command {' '.join([*chain, tok])!r}"]
            break
        parsers, chain = found, [*chain, tok]
        i += 1
    if not chain:
        return []
    known = set().union(*map(_options, parsers)) | _options(root)
    bad = [f"{' '.join(chain)}: no option {o}" for t in tokens[i:]
           for o in re.findall(r"(?<![\w-])(--?[a-zA-Z][\w-]*)", t) if o not in known]
    return bad + _bad_choices(tokens[i:], parsers, " ".join(chain))


def _bad_choices(tokens: list[str], parsers, chain: str) -> list[str]:
    """A value shown for an option with choices (``--robot pybullet``, ``--fmi 2|3``,
    ``--entrainment {paper,fast}``) is one of them; an upper-case placeholder is not checked."""
    choices: dict[str, set[str]] = {}
    for a in (a for p in parsers for a in p._actions if a.choices and a.option_strings):
        for o in a.option_strings:
            choices.setdefault(o, set()).update(map(str, a.choices))
    bad = []
    for k, tok in enumerate(tokens):
        option, _, value = tok.strip("[]").partition("=")
        if option not in choices or not (value or k + 1 < len(tokens)):
            continue
        value = value or tokens[k + 1].strip("[]")
        bad += [f"{chain}: {option} {v} is not a choice"
                for v in re.split(r"[,|]", value.strip("{}"))
                if v and not v.isupper() and not v.startswith("-") and v not in choices[option]]
    return bad


def bad_commands(text: str, root) -> list[str]:
    bad = []
    for line in code_texts(text):
        shown = [m.group(1).split() for m in COMMAND.finditer(line)]
        if BARE.match(line):                  # `fmu check --dir` in prose, without the prefix
            shown.append(line.split())
        bad += [f"{p} (in {line.strip()[:90]!r})" for tokens in shown
                for p in _check_command(tokens, root)]
    return bad


@functools.cache
def _sources() -> str:
    return "\n".join(p.read_text(encoding="utf-8", errors="replace")
                     for folder in ("cpgblocks", "fmus", "scripts", "benchmarks", "tests")
                     for p in (ROOT / folder).rglob("*")
                     if p.suffix in {".py", ".c", ".h", ".sh", ".txt"} and p.is_file()
                     and "build" not in p.relative_to(ROOT).parts
                     and p != Path(__file__).resolve())    # not the planted names below


def unknown_variables(text: str) -> list[str]:
    """Each environment variable or C macro a doc names is read somewhere in the sources."""
    return sorted(v for v in set(VARIABLE.findall(text)) if v not in _sources())


def unknown_extras(text: str) -> list[str]:
    """``pip install -e ".[all,dev]"``, ``cpgblocks[pandas]``: extras pyproject.toml declares."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    declared = set(project["optional-dependencies"])
    return sorted({e for group in EXTRAS.findall(text) for e in group.split(",")} - declared)


def missing_sections(text: str) -> list[str]:
    """A section cited by its title is a heading (or a bold lead-in) of the page it names."""
    bad = []
    for page, title in sorted(set(CITED.findall(text))):
        target = ROOT / "docs" / page
        if not target.exists():
            continue                      # a file of another folder: missing_paths' concern
        page_text = target.read_text(encoding="utf-8")
        headings = [ln.lstrip("#").strip() for ln in page_text.splitlines() if ln.startswith("#")]
        if (not any(h.startswith(title.strip()) for h in headings)
                and f"**{title.strip()}" not in page_text):
            bad.append(f'{page}, "{title}"')
    return bad


def bad_script_options(text: str) -> list[str]:
    """``python benchmarks/x.py --option``: the script declares each option it is shown with."""
    bad = []
    for line in code_texts(text):
        for script, args in SCRIPT.findall(line):
            path = ROOT / script
            source = path.read_text(encoding="utf-8") if path.exists() else ""
            bad += [f"{script}: no option {o}"
                    for o in re.findall(r"(?<![\w-])(--[a-z][\w-]*)", args)
                    if f'"{o}"' not in source and f"'{o}'" not in source]
    return sorted(set(bad))


def missing_tests(text: str) -> list[str]:
    bad = []
    for file, name in sorted(set(TEST_REF.findall(text))):
        sources = [p.read_text(encoding="utf-8") for p in (ROOT / "tests").rglob(file)]
        pattern = rf"\b(?:def|class) {re.escape(name.rstrip('*'))}" + ("" if "*" in name else r"\b")
        if not any(re.search(pattern, s) for s in sources):
            bad.append(f"{file}::{name}" + ("" if sources else " (no such file)"))
    return bad


@pytest.fixture(scope="module")
def parser():
    return cli.build_parser()


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_path_a_doc_names_exists(doc):
    assert missing_paths(doc.read_text(encoding="utf-8"), doc.parent) == []


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_name_and_import_a_doc_shows_resolves(doc):
    text = doc.read_text(encoding="utf-8")
    assert unresolved_names(text) == [] and failed_imports(text) == []
    assert missing_sections(text) == [] and unknown_extras(text) == []
    assert unknown_variables(text) == []


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_command_a_doc_shows_has_its_options(doc, parser):
    text = doc.read_text(encoding="utf-8")
    assert bad_commands(text, parser) == [] and bad_script_options(text) == []


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_test_a_doc_cites_exists(doc):
    assert missing_tests(doc.read_text(encoding="utf-8")) == []


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_python_block_parses(doc):
    for lang, code in FENCE.findall(doc.read_text(encoding="utf-8")):
        if lang == "python":
            ast.parse(code)


def test_the_checks_catch_a_wrong_name(parser):
    """Each check on a text naming things that do not exist (and on one that names only real
    things), so that the tests above cannot pass by finding nothing."""
    wrong = ("See `cpgblocks/core/nothing.py`, `core/nothing.py`, `nothing.c`, [x](nothing.md)\n"
             "`cpgblocks.core.diagram.NoSuchThing`.\n\n"
             "```python\nfrom cpgblocks.core.diagram import Diagram, NoSuchThing\n```\n\n"
             "    cpgblocks fmu check --outdir x\n    cpgblocks nocommand --out x\n\n"
             "`track VIDEO --configg y`, `test_docs_references.py::test_nothing_here`\n"
             "`python benchmarks/run.py --repeat 5 --fast`\n"
             '(docs/blocks.md, "No such section"; docs/analysis.md, "Any model")\n'
             "`pip install -e '.[vision,gpu]'`, `CPGBLOCKS_NO_SUCH_VARIABLE=1`\n"
             "`cpgblocks experiment all --robot {servo,gazebo}`\n")
    assert missing_paths(wrong, ROOT / "docs") == ["cpgblocks/core/nothing.py",
                                                   "core/nothing.py", "nothing.c", "nothing.md"]
    assert unresolved_names(wrong) == ["cpgblocks.core.diagram.NoSuchThing"]
    assert failed_imports(wrong) == ["from cpgblocks.core.diagram import NoSuchThing"]
    assert [p.split(" (in")[0] for p in bad_commands(wrong, parser)] == [
        "fmu check: no option --outdir", "no command 'nocommand'", "track: no option --configg",
        "experiment: --robot gazebo is not a choice"]
    assert missing_tests(wrong) == ["test_docs_references.py::test_nothing_here"]
    assert bad_script_options(wrong) == ["benchmarks/run.py: no option --fast"]
    assert missing_sections(wrong) == ['blocks.md, "No such section"']
    assert unknown_extras(wrong) == ["gpu"]
    assert unknown_variables(wrong) == ["CPGBLOCKS_NO_SUCH_VARIABLE"]
    right = ("`cpgblocks/core/diagram.py`, `core/compile.py`, `instance.c`, [b](blocks.md),\n"
             "`from cpgblocks.core.diagram import Diagram`, `cpgblocks.core.diagram.Diagram`,\n"
             "`cpgblocks fmu check --dir x`, `cpgblocks analyze {bode,tongue} --freqs 1`,\n"
             "`cpgblocks experiment all --robot {servo,pybullet} --entrainment=fast`,\n"
             "`cpgblocks fmu build --fmi 3 JointCPG`\n"
             "`test_docs_references.py::test_the_checks_*`,\n"
             "`python benchmarks/run.py --repeat 5`\n")
    assert (missing_paths(right, ROOT / "docs"), unresolved_names(right), failed_imports(right),
            bad_commands(right, parser), missing_tests(right), bad_script_options(right)) == \
        ([], [], [], [], [], [])


def _python_blocks(doc: str) -> list[str]:
    return [code for lang, code in FENCE.findall((ROOT / doc).read_text(encoding="utf-8"))
            if lang == "python"]


def test_the_readme_diagram_runs_as_shown(tmp_path, monkeypatch):
    pytest.importorskip("pandas")
    pytest.importorskip("matplotlib").use("Agg")
    monkeypatch.chdir(tmp_path)
    (code,) = _python_blocks("README.md")
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    header = (tmp_path / "out.csv").read_text().splitlines()[0]
    assert header == "time [s],lag.y [1],k.y [1],u [1]"
    # the lag's step is 1 ms over 2 s; k.y = 2 lag.y, as the diagram wires it
    assert len(scope["res"]["k.y"]) == 2001
    assert max(abs(scope["res"]["k.y"] - 2 * scope["res"]["lag.y"])) == 0.0


def test_the_blocks_page_declarations_run_as_shown():
    """blocks.md's Spring, its subsystem and its two sampled blocks, in the order the page
    shows them (the walkthrough has a test of its own)."""
    blocks = _python_blocks("docs/blocks.md")
    scope: dict = {}
    for code in blocks[:2]:                  # Spring, then spring() and the outer diagram
        exec(compile(code, "blocks.md", "exec"), scope)
    sampled = next(c for c in blocks if "class MovingAverage5" in c)
    exec(compile(sampled, "blocks.md", "exec"), scope)
    assert scope["outer"].compile() is not None
    assert scope["pi"].period == 0.01
    # the moving average of a constant 1 from an empty buffer: k/5 at the k-th hit, then 1
    d = scope["Diagram"]("ma")
    d.add("ma", scope["MovingAverage5"](0.1))
    d.expose_input("u", "ma.u")
    for backend in ("python", "native"):
        y = d.compile().simulate(1.0, 0.1, inputs={"u": 1.0}, backend=backend)["ma.y"]
        assert np.allclose(y, [0.2, 0.4, 0.6, 0.8] + [1.0] * 7, rtol=0, atol=1e-15), backend


def test_the_fmu_interfaces_in_fmus_md_are_current(capsys):
    """docs/fmus.md's "Interfaces of the composites" are what `cpgblocks fmu list --markdown`
    prints (its counts line and its table; the prose between them is the page's own)."""
    text = (ROOT / "docs" / "fmus.md").read_text(encoding="utf-8")
    sections = text[text.index("## Interfaces of the composites"):].split("\n#### ")[1:]
    assert sections

    def facts(md: str) -> list[str]:
        return [ln for ln in md.splitlines() if ln.startswith("|") or " states, " in ln]

    for section in sections:
        name = section.split("\n", 1)[0].strip()
        assert cli.main(["fmu", "list", "--markdown", name]) == 0
        assert facts(section) == facts(capsys.readouterr().out), (
            f"docs/fmus.md, {name}: stale; run cpgblocks fmu list --markdown {name}")


def test_the_fmu_snippets_run_as_shown(tmp_path, monkeypatch):
    """fmus.md's one-version build command, then the two snippets that load its
    build/fmus/fmi3/JointCPG.fmu: cosim.md's FmuUnit host and fmus.md's fmpy call."""
    pytest.importorskip("fmpy")
    monkeypatch.chdir(tmp_path)
    (block,) = [code for lang, code in FENCE.findall((ROOT / "docs/fmus.md").read_text("utf-8"))
                if lang == "sh"]
    (build,) = [ln.split("#")[0].split() for ln in block.splitlines() if "--fmi 3 JointCPG" in ln]
    assert build[0] == "cpgblocks" and cli.main(build[1:]) == 0
    assert (tmp_path / "build/fmus/fmi3/JointCPG.fmu").is_file()
    for doc, signal, points in (("docs/cosim.md", "cpg.offset", 1001),
                                ("docs/fmus.md", "offset", 3001)):
        (code,) = [c for c in _python_blocks(doc) if "build/fmus/fmi3/JointCPG.fmu" in c]
        scope: dict = {}
        exec(compile(code, doc, "exec"), scope)
        values = np.asarray(scope["res"][signal])   # 10 s / 30 s at 10 ms, both ends included
        assert values.shape == (points,) and np.isfinite(values).all(), doc
