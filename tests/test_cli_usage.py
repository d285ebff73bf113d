"""Every sub-command's usage errors: a misspelt option, a bad value and a missing required
argument each exit 2 with one line and no traceback; ``--config`` supplies any option."""

from __future__ import annotations

import argparse

import pytest

from cpgblocks import cli
from cpgblocks.analysis.cli import KIND_HELP
from cpgblocks.cli import main

M = "cpgblocks.controllers.reference:forced_rs_pair"
RUN = ["--t-end", "1", "--out", "o.csv"]

#: sub-command -> (misspelt option, bad value, missing required argument or None: it has none)
CASES: dict[str, tuple[list[str], list[str], list[str] | None]] = {
    "demo": (["demo", "--outt", "x"], ["demo", "--jobs", "0"], None),
    "blocks": (["blocks", "--latx"], ["blocks", "NoSuchBlock"], None),
    "experiment": (["experiment", "frequency", "--dtt", "0.01"],
                   ["experiment", "frequency", "--dt", "abc"], ["experiment"]),
    "simulate": (["simulate", M, *RUN, "--recrod", "VE"],
                 ["simulate", M, "--t-end", "nan", "--out", "o.csv"],
                 ["simulate", M, "--out", "o.csv"]),
    "fmu build": (["fmu", "build", "--stepp", "1"], ["fmu", "build", "--step", "-1"], None),
    "fmu check": (["fmu", "check", "--toll", "1"], ["fmu", "check", "--t-end", "0"], None),
    "fmu list": (["fmu", "list", "--markdwn"], ["fmu", "list", "--markdown", "NoSuchFmu"], None),
    "track": (["track", "v.avi", "--fpss", "1"], ["track", "v.avi", "--fps", "abc"], ["track"]),
    "robot joints": (["robot", "joints", "--jsn"], ["robot", "joints", "--json=yes"], None),
    "robot identify": (["robot", "identify", "--outt", "x.json"],
                       ["robot", "identify", "--out", "fit.txt"], None),
    "robot fingerprint": (["robot", "fingerprint", "tcps://h:9503", "--tofu"],
                          ["robot", "fingerprint", "http://h"], ["robot", "fingerprint"]),
    "cosim error-table": (["cosim", "error-table", "--stepz", "0.01"],
                          ["cosim", "error-table", "--steps", "0"], None),
    "ssp export": (["ssp", "export", "JointCPG", "--nestd"],
                   ["ssp", "export", "JointCPG", "--step", "x"], ["ssp", "export"]),
    "ssp import": (["ssp", "import", "a.ssp", "--simulat", "1"],
                   ["ssp", "import", "a.ssp", "--step", "-1"], ["ssp", "import"]),
    "ssp simulate": (["ssp", "simulate", "a.ssp", "--t-endd", "1"],
                     ["ssp", "simulate", "a.ssp", "--t-end", "inf"], ["ssp", "simulate"]),
    "sweep": (["sweep", "--recrod", "VE"], ["sweep", "--record-every", "0"], None),
}
for _kind in KIND_HELP:  # every kind, a new one included
    CASES[f"analyze {_kind}"] = (["analyze", _kind, "--outt", "x"],
                                 ["analyze", _kind, "--out", "a_file"], ["analyze"])


def leaves(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    """The name of every sub-command that runs something (no further sub-commands)."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield " ".join(prefix)
        return
    for name, sub in subs[0].choices.items():
        yield from leaves(sub, (*prefix, name))


def test_every_sub_command_has_its_cases():
    assert sorted(leaves(cli.build_parser())) == sorted(CASES)


PARAMS = [pytest.param(args, id=f"{name}: {what}")
          for name, cases in CASES.items()
          for what, args in zip(("misspelt option", "bad value", "missing required"), cases,
                                strict=True) if args is not None]


@pytest.mark.parametrize("args", PARAMS)
def test_usage_error_exits_2_in_one_line(args, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_file").write_text("not a folder")
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and "error" in err


def test_misspelt_option_and_choice_get_the_closest(capsys):
    assert main(["simulate", M, *RUN, "--recrod", "VE"]) == 2
    assert "did you mean --record" in capsys.readouterr().err
    assert main(["analyze", "hopff"]) == 2
    assert "did you mean hopf?" in capsys.readouterr().err
    assert main(["sweep", "--model", "rs_pairs"]) == 2
    assert "did you mean rs_pair" in capsys.readouterr().err


def test_shared_checks(capsys):
    assert main(["sweep", "--record", "VE,VE"]) == 2
    assert "VE named twice" in capsys.readouterr().err
    assert main(["simulate", M, *RUN, "--set", "E.tau_m=0.3", "--set", "E.tau_m=0.4"]) == 2
    assert "'E.tau_m' is given twice" in capsys.readouterr().err
    assert main(["sweep", "--out", "s.csv"]) == 2
    assert "the suffix must be .npz or none" in capsys.readouterr().err
    assert main(["simulate", M, "--t-end", "1e400", "--out", "o.csv"]) == 2
    assert "expected a finite number > 0 s" in capsys.readouterr().err


def test_record_help_names_its_default_once():
    help_text = " ".join(cli.build_parser(["simulate"]).format_help().split())
    sim = [a for a in cli.build_parser(["simulate"])._actions
           if isinstance(a, argparse._SubParsersAction)][0].choices["simulate"]
    text = " ".join(sim.format_help().split())
    assert "(default: every signal)" in text and "(default: )" not in text
    assert "(default: all) (default" not in help_text


def test_analyze_kind_help_shows_its_own_options(capsys):
    assert main(["analyze", "hopf", "--help"]) == 0
    hopf = capsys.readouterr().out
    assert main(["analyze", "tongue", "--help"]) == 0
    tongue = capsys.readouterr().out
    assert "--range" in hopf and "--window" not in hopf
    assert "--window" in tongue and "--range" not in tongue


def test_config_supplies_required_options(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    cfg = tmp_path / "c.toml"
    cfg.write_text('[simulate]\nt-end = 0.05\ndt = 0.001\nout = "r.csv"\nbackend = "python"\n'
                   'no-progress = true\n')
    assert main(["--config", str(cfg), "simulate", M]) == 0, capsys.readouterr().err
    header = (tmp_path / "r.csv").read_text().splitlines()[0]
    assert header.startswith("time")
    rows = (tmp_path / "r.csv").read_text().splitlines()
    assert len(rows) == 52  # the header, then t = 0, 0.001, …, 0.05


def test_config_sub_command_tables_and_checks(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[fmu.check]\nt-end = 2.5\n")
    parser = cli.build_parser()
    argv = ["--config", str(cfg), "fmu", "check"]
    args = cli._apply_config(parser, argv, parser.parse_args(argv))
    assert args.t_end == 2.5
    cfg.write_text("[sweep]\nrecord-every = 0\n")
    assert main(["--config", str(cfg), "sweep"]) == 2
    assert "record-every = 0: invalid value 0: expected an integer ≥ 1" in \
        capsys.readouterr().err
    cfg.write_text("[fmu.check]\nt-endd = 1\n")
    assert main(["--config", str(cfg), "fmu", "check"]) == 2
    assert "did you mean t_end?" in capsys.readouterr().err


def test_renamed_options_keep_their_former_spelling(tmp_path, capsys):
    """track's tracker file is --tracker-config (not the global --config) and fmu check reads
    --dir; the former spellings, after the command and as config keys, set the same option."""
    parser = cli.build_parser()
    for flag in ("--tracker-config", "--config"):
        args = parser.parse_args(["track", "v.avi", flag, "t.toml"])
        assert (args.tracker_config, args.global_config) == ("t.toml", None)
    args = parser.parse_args(["--config", "g.toml", "track", "v.avi", "--tracker-config", "t.toml"])
    assert (args.global_config, args.tracker_config) == ("g.toml", "t.toml")
    for flag in ("--dir", "--out"):
        assert parser.parse_args(["fmu", "check", flag, str(tmp_path)]).out == str(tmp_path)
    cfg = tmp_path / "c.toml"
    for table, key, dest, value in (("track", "config", "tracker_config", "t.toml"),
                                    ("track", "tracker-config", "tracker_config", "t.toml"),
                                    ("fmu.check", "dir", "out", str(tmp_path)),
                                    ("fmu.check", "out", "out", str(tmp_path))):
        cfg.write_text(f'[{table}]\n{key} = "{value}"\n')
        argv = ["--config", str(cfg), *table.split("."), *(["v.avi"] if table == "track" else [])]
        assert getattr(cli._apply_config(parser, argv, parser.parse_args(argv)), dest) == value
    for command, text in ((["track", "--help"], "--tracker-config TOML, --config TOML"),
                          (["fmu", "check", "--help"], "--dir DIR, --out DIR")):
        assert main(command) == 0
        help_text = " ".join(capsys.readouterr().out.split())
        assert text in help_text and "former spelling, still accepted" in help_text


def test_fmu_check_reads_a_folder_it_may_not_write(tmp_path, capsys):
    """--dir is read, not written: a missing or empty folder says what to run first (exit 1),
    a file is a usage error."""
    (tmp_path / "a_file").write_text("x")
    assert main(["fmu", "check", "--dir", str(tmp_path / "a_file")]) == 2
    assert "is not a folder" in capsys.readouterr().err
    for flag in ("--dir", "--out"):
        assert main(["fmu", "check", flag, str(tmp_path / "none")]) == 1
        assert "no FMUs under" in capsys.readouterr().err
