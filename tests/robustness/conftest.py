"""The ``cli`` fixture: start ``cpgblocks`` subprocesses, killed at the end of the test; and a
time limit on every probe (``@pytest.mark.timeout_s(N)`` to change it), so a probe that hangs
fails instead of stalling the suite. Probes that may hang inside C run it in a subprocess with
its own timeout: the alarm only interrupts Python code."""

import signal

import pytest
from probes import Cli

#: Seconds a probe may take unless it says otherwise.
DEFAULT_TIMEOUT_S = 180


def pytest_configure(config):
    config.addinivalue_line("markers", "timeout_s(seconds): time limit of a robustness probe")


@pytest.fixture(autouse=True)
def time_limit(request):
    marker = request.node.get_closest_marker("timeout_s")
    seconds = int(marker.args[0]) if marker else DEFAULT_TIMEOUT_S

    def expire(signum, frame):
        raise TimeoutError(f"probe took more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


@pytest.fixture
def cli(tmp_path):
    started = []

    def start(*args):
        c = Cli(args, tmp_path)
        started.append(c)
        return c

    yield start
    for c in started:
        c.kill_all()
