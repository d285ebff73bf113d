"""``cpgblocks robot …`` subcommands: ``joints`` (the joint table), ``identify`` (servo fit)
and ``fingerprint`` (a NAOqi robot's certificate, to pin it)."""

from __future__ import annotations

import json
import sys

from cpgblocks.core import cli_options as opts
from cpgblocks.core.errors import ParameterError, UsageError
from cpgblocks.robot.identify import format_report, identify
from cpgblocks.robot.joints import TABLE_FILENAME, load_joint_table, models_dir, write_joint_table
from cpgblocks.robot.naoqi_transport import certificate_fingerprint, parse_url


def register(subparsers) -> None:
    robot = subparsers.add_parser("robot", help="Pepper joint table and servo identification")
    sub = robot.add_subparsers(dest="robot_command", metavar="ROBOT_COMMAND")
    robot.set_defaults(func=_robot_help(robot))

    joints = sub.add_parser("joints", help="print the left-arm joint table (URDF limits, rest)")
    joints.add_argument("--json", action="store_true", help="print the table file as JSON")
    joints.add_argument("--write", action="store_true",
                        help="regenerate models/pepper_left_arm_joints.json from qibullet's URDF")
    joints.set_defaults(func=cmd_joints)

    ident = sub.add_parser("identify", help="fit the servo model against PyBullet physics")
    opts.add(ident, "out", suffixes=(".json",),
             help="the servo fit (default: models/pepper_servo_fit.json)")
    ident.set_defaults(func=cmd_identify)

    fp = sub.add_parser("fingerprint",
                        help="print the SHA-256 fingerprint of a NAOqi robot's TLS certificate "
                             "(sends nothing else; for --naoqi-fingerprint)")
    fp.add_argument("url", metavar="URL", help="tcps://<robot-ip>:9503")
    fp.set_defaults(func=cmd_fingerprint)


def _robot_help(parser):
    def handler(args) -> int:
        parser.print_help()
        return 2
    return handler


def cmd_joints(args) -> int:
    if args.write:
        path = write_joint_table()
        sys.stdout.write(f"wrote {path}\n")
    if args.json:
        sys.stdout.write((models_dir() / TABLE_FILENAME).read_text())
        return 0
    table = load_joint_table()
    sys.stdout.write(f"{'joint':15s} {'lower':>9s} {'upper':>9s} {'vmax':>8s} {'effort':>7s} "
                     f"{'rest':>6s}  driven\n")
    for s in table.values():
        sys.stdout.write(f"{s.name:15s} {s.lower:9.5f} {s.upper:9.5f} {s.velocity:8.5f} "
                         f"{s.effort:7.3f} {s.rest:6.2f}  {'yes' if s.driven else 'frozen'}\n")
    sys.stdout.write("units: rad, rad/s, N.m; source: qibullet robot_data/pepper.urdf\n")
    return 0


def cmd_identify(args) -> int:
    if args.out is not None and not args.out.parent.is_dir():
        raise UsageError(f"--out {args.out}: directory {args.out.parent} does not exist")
    result = identify(out=args.out)
    sys.stdout.write(format_report(result) + "\n")
    if args.out is not None:
        sys.stdout.write(json.dumps({"written": str(args.out)}) + "\n")
    return 0 if result["accepted"] else 1


def cmd_fingerprint(args) -> int:
    try:
        addr = parse_url(args.url)
        fp = certificate_fingerprint(addr)
    except ParameterError as exc:
        raise UsageError(str(exc)) from None
    sys.stdout.write(f"{fp}  {addr.url}\n")
    return 0
