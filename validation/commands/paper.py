"""bridgestat paper: write the figures, table and reproduction.tex into paper/.

Not available yet: this subcommand is being built (issue 7).
"""

from __future__ import annotations

import argparse
import sys

HELP = "Write the figures, table and reproduction.tex into paper/ [not available yet]"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    print("bridgestat paper: not available yet (issue 7 is open); nothing was run.",
          file=sys.stderr)
    return 2
