"""bridgestat analyze: identify bridges in a packing (own runs or other codes) and write tables.

Not available yet: this subcommand is being built (issue 6).
"""

from __future__ import annotations

import argparse
import sys

HELP = "Identify bridges in a packing (own runs or other codes) and write tables [not available yet]"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    print("bridgestat analyze: not available yet (issue 6 is open); nothing was run.",
          file=sys.stderr)
    return 2
