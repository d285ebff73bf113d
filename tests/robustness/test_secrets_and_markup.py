"""Probes of secrets and markup: credentials in a robot URL are refused without being echoed, a
robot run that fails writes and logs no token, user or home folder, and every string a report
is given reaches the HTML escaped."""

from __future__ import annotations

import html.parser
import subprocess
import sys
from pathlib import Path

import pytest
from probes import cli_env

from cpgblocks.cli import main
from cpgblocks.core.errors import ParameterError
from cpgblocks.report.html import Cell, Section, write_report
from cpgblocks.robot.naoqi_transport import parse_url

HOSTILE = '"><img src=x onerror=alert(1)><script>alert(2)</script>'


@pytest.mark.parametrize("url", ["tcps://alice:s3cretPW@10.0.0.2:9503",
                                 "tcp://s3cretPW@10.0.0.2", "tcps://alice:s3cretPW@[::1]"])
def test_credentials_in_a_naoqi_url_are_refused_without_echo(url):
    with pytest.raises(ParameterError) as err:
        parse_url(url)
    assert "s3cretPW" not in str(err.value) and "credentials" in str(err.value)


def test_credentials_in_a_naoqi_url_on_the_command_line(tmp_path, capsys):
    code = main(["experiment", "frequency", "--robot", "naoqi", "--naoqi-url",
                 "tcps://alice:s3cretPW@127.0.0.1:9503", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "s3cretPW" not in err and "Traceback" not in err
    assert "credentials" in err


class _Tags(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.attrs = [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.attrs += [name for name, _ in attrs]


def test_every_string_of_a_report_is_escaped(tmp_path):
    png = tmp_path / f"fig{HOSTILE.replace('/', '_')}.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n")
    s = Section(HOSTILE, anchor=HOSTILE)
    s.text(HOSTILE).heading(HOSTILE).table([HOSTILE], [[HOSTILE, Cell(HOSTILE, css=HOSTILE)]],
                                           caption=HOSTILE)
    s.figure(png, caption=HOSTILE)
    page = write_report(tmp_path / "r.html", HOSTILE, HOSTILE, [s]).read_text()
    parser = _Tags()
    parser.feed(page)
    # the page's own markup only: no script, one image (the figure), no event handler
    assert "script" not in parser.tags and parser.tags.count("img") == 1
    assert set(parser.attrs) <= {"lang", "charset", "name", "content", "href", "id", "class",
                                 "src", "alt", "title"}


@pytest.mark.timeout_s(90)
def test_a_failed_robot_run_writes_and_logs_no_secret(tmp_path):
    token, user = "s3cretTOKEN-probe", "probe-user"
    env = cli_env(NAOQI_TOKEN=token, NAOQI_USER=user)
    out = tmp_path / "o"
    res = subprocess.run([sys.executable, "-m", "cpgblocks.cli", "experiment",
                          "frequency", "--duration", "2", "--robot", "naoqi", "--naoqi-url",
                          "tcps://127.0.0.1:1", "--out", str(out), "--no-progress"], env=env,
                         capture_output=True, text=True, timeout=80)
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stderr
    (error,) = [ln for ln in res.stderr.splitlines() if ln.startswith("cpgblocks: error")]
    assert "connection to tcps://127.0.0.1:1 failed" in error and "no command was sent" in error
    written = " ".join([res.stdout, res.stderr] + [p.read_text(errors="replace")
                                                   for p in out.rglob("*") if p.is_file()])
    for secret in (token, user, str(Path.home()), "NAOQI_TOKEN="):
        assert secret not in written, secret
