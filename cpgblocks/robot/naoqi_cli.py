"""The command-line options of a NAOqi connection, shared by every command that drives a robot.

The token is never taken from the command line (the process list shows every argument to
every user of the machine) nor from a config file (it would sit there in clear text, and
config files get shared): ``--naoqi-token`` and a ``naoqi_token`` key are refused with the two
ways that work, ``NAOQI_TOKEN`` or ``--naoqi-token-file``; the refusal does not repeat the value.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from cpgblocks.core.errors import ParameterError, UsageError
from cpgblocks.robot.naoqi_backend import NaoqiOptions

__all__ = ["RefuseToken", "add_naoqi_arguments", "check_naoqi_options", "naoqi_options",
           "uses_naoqi"]

TOKEN_REFUSED = ("--naoqi-token is not accepted: a token on the command line is visible to "
                 "every user in the process list. Put it in the NAOQI_TOKEN environment "
                 "variable or in a file readable only by you (--naoqi-token-file FILE)")
TOKEN_IN_CONFIG_REFUSED = ("is not accepted: a token in a config file sits there in clear "
                           "text. Put it in the NAOQI_TOKEN environment variable or in a file "
                           "readable only by you (naoqi_token_file = \"FILE\" in the config, "
                           "or --naoqi-token-file FILE)")


class RefuseToken(argparse.Action):
    """``--naoqi-token``: refused on the command line and, with :data:`config_refusal`, as a
    key of a config file."""

    config_refusal = TOKEN_IN_CONFIG_REFUSED

    def __call__(self, parser, namespace, values, option_string=None):
        parser.exit(2, f"{parser.prog}: error: {TOKEN_REFUSED}\n")


def add_naoqi_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--naoqi-url``, ``--naoqi-user``, ``--naoqi-token-file``, the certificate options
    and ``--insecure`` to ``parser``."""
    g = parser.add_argument_group("NAOqi robot (docs/robot.md)")
    g.add_argument("--naoqi-url", metavar="URL", help="NAOqi URL, e.g. tcps://host:9503")
    g.add_argument("--naoqi-user", metavar="U", help="NAOqi user (or NAOQI_USER)")
    # The abbreviations too: argparse would otherwise echo "--naoqi-tok=VALUE" as ambiguous.
    g.add_argument("--naoqi-token", "--naoqi-toke", "--naoqi-tok", action=RefuseToken,
                   metavar="T", help=argparse.SUPPRESS)
    g.add_argument("--naoqi-token-file", type=Path, metavar="FILE",
                   help="file holding the NAOqi token (else the NAOQI_TOKEN variable)")
    g.add_argument("--naoqi-cert", type=Path, metavar="PEM",
                   help="CA certificate that signed the robot's certificate (tcps://)")
    g.add_argument("--naoqi-fingerprint", metavar="SHA256",
                   help="pinned SHA-256 fingerprint of the robot's certificate (tcps://)")
    g.add_argument("--naoqi-tofu", action="store_true",
                   help="trust the robot's certificate on first use, refuse any other later")
    g.add_argument("--insecure", action="store_true",
                   help="allow the user/token over plain tcp:// (sent in clear text)")


def uses_naoqi(args) -> bool:
    """Whether any NAOqi option was given."""
    return bool(args.naoqi_url or args.naoqi_user or args.naoqi_token_file or args.naoqi_cert
                or args.naoqi_fingerprint or args.naoqi_tofu or args.insecure)


def naoqi_options(args) -> dict:
    """Keyword options for ``make_backend("naoqi", ...)`` from the parsed arguments."""
    return {"url": args.naoqi_url, "user": args.naoqi_user,
            "token_file": args.naoqi_token_file, "ca_file": args.naoqi_cert,
            "fingerprint": args.naoqi_fingerprint, "tofu": args.naoqi_tofu,
            "insecure": args.insecure}


def check_naoqi_options(args) -> None:
    """Check the connection options (URL, port, credentials, trust) before anything runs;
    a bad one is a usage error naming it."""
    try:
        NaoqiOptions.from_env(**naoqi_options(args))
    except ParameterError as exc:
        raise UsageError(str(exc)) from None
