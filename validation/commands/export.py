"""bridgestat export: export a stored configuration to gsd or extended xyz.

Not available yet: this subcommand is being built (issue 5).
"""

from __future__ import annotations

import argparse
import sys

HELP = "Export a stored configuration to GSD or extended XYZ [not available yet]"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    print("bridgestat export: not available yet (issue 5 is open); nothing was run.",
          file=sys.stderr)
    return 2
