"""Every CLI error path: one clear line with the fix, exit code 2 for usage errors."""

import signal
import subprocess
import sys

from cpgblocks.cli import main


def run(args, capsys):
    rc = main(args)
    err = capsys.readouterr().err
    return rc, err


def test_unknown_command(capsys):
    rc, err = run(["bogus"], capsys)
    assert rc == 2
    assert "invalid choice: 'bogus'" in err and "fix: see 'cpgblocks --help'" in err


def test_unknown_experiment(capsys):
    rc, err = run(["experiment", "dance", "--out", "x"], capsys)
    assert rc == 2
    assert "invalid choice: 'dance'" in err and "frequency" in err


def test_bad_option_value(capsys):
    rc, err = run(["experiment", "frequency", "--out", "x", "--dt", "abc"], capsys)
    assert rc == 2
    assert "argument --dt: invalid value 'abc': expected a finite number > 0 s" in err


def test_missing_video_file(capsys, tmp_path):
    rc, err = run(["track", str(tmp_path / "missing.avi")], capsys)
    assert rc == 2
    assert "missing.avi" in err and "does not exist" in err


def test_missing_config_file(capsys, tmp_path):
    rc, err = run(["--config", str(tmp_path / "nope.toml"), "demo"], capsys)
    assert rc == 2
    assert "nope.toml not found" in err


def test_bad_config_key(capsys, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[demo]\nspeed = 3\n")
    rc, err = run(["--config", str(cfg), "demo"], capsys)
    assert rc == 2
    assert "unknown key 'speed'" in err and "allowed keys:" in err and "out" in err


def test_bad_config_table_and_syntax(capsys, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[dance]\nx = 1\n")
    rc, err = run(["--config", str(cfg), "demo"], capsys)
    assert rc == 2 and "unknown table(s) ['dance']" in err
    cfg.write_text("[demo\n")
    rc, err = run(["--config", str(cfg), "demo"], capsys)
    assert rc == 2 and "is not valid TOML" in err


def test_config_values_become_defaults(tmp_path, monkeypatch):
    import cpgblocks.cli as cli

    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[demo]\nout = "{tmp_path / "o"}"\nno-progress = true\n')
    seen = {}
    parser = cli.build_parser()
    args = cli._apply_config(parser, ["--config", str(cfg), "demo"],
                             parser.parse_args(["--config", str(cfg), "demo"]))
    seen.update(vars(args))
    assert seen["out"] == tmp_path / "o" and seen["no_progress"] is True


def _all_parsers(parser, seen=None):
    import argparse

    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _all_parsers(sub)


def test_every_help_shows_its_defaults():
    import argparse

    from cpgblocks.cli import build_parser

    checked = 0
    for p in _all_parsers(build_parser()):
        text = " ".join(p.format_help().split())  # as read, whatever the line wrapping
        assert text.startswith("usage: cpgblocks")
        for a in p._actions:
            if a.option_strings and a.default not in (None, False, [], argparse.SUPPRESS) \
                    and a.help and "%(default)" not in a.help:
                assert f"(default: {a.default})" in text, (p.prog, a.dest)
                checked += 1
    assert checked >= 10


def test_help_runs_as_a_command():
    out = subprocess.run([sys.executable, "-m", "cpgblocks.cli", "experiment", "--help"],
                         capture_output=True, text=True, check=True).stdout
    assert "usage: cpgblocks experiment" in out and "(default: 0.01)" in out


def test_a_command_imports_only_its_own_module(tmp_path):
    # `fmu list` needs neither the analyses (python-control) nor the demo and its report; a
    # config file's tables for other commands are still accepted
    cfg = tmp_path / "c.toml"
    cfg.write_text('[demo]\nno-progress = true\n[experiment]\ndt = 0.01\n')
    code = ("import sys; from cpgblocks.cli import main; "
            f"rc = main(['--config', {str(cfg)!r}, 'fmu', 'list']); "
            "print(rc, sorted(m for m in ('control', 'cpgblocks.demo', 'cpgblocks.analysis', "
            "'cpgblocks.experiments') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.splitlines()[-1] == "0 []"
    assert "JointCPG" in out


def test_help_before_the_command_lists_every_command(capsys):
    assert main(["--help", "fmu"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in ("demo", "experiment", "fmu", "ssp", "sweep"))


def test_a_reader_that_goes_away_stops_the_command_quietly():
    """``cpgblocks blocks | head``: the pipe closes before the listing is written; the command
    stops with 128 + SIGPIPE and says nothing (no 'Broken pipe' error, no traceback)."""
    proc = subprocess.Popen([sys.executable, "-m", "cpgblocks.cli", "blocks"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # before the interpreter has even imported the package
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGPIPE
    assert err == b""
