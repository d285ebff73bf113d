"""Identify the Pepper joint servo model against PyBullet; writes models/pepper_servo_fit.json.

Usage: python scripts/identify_servo.py [--out FILE]   (same as `cpgblocks robot identify`)
"""

import argparse
import logging
import sys

from cpgblocks.robot.identify import format_report, identify


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default=None, help="output JSON file",)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    result = identify(out=args.out)
    sys.stdout.write(format_report(result) + "\n")
    return 0 if result["accepted"] else 1


if __name__ == "__main__":
    sys.exit(main())
