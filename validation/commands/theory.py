"""bridgestat theory: print every symbolic derivation of the paper's theory.

Not available yet: this subcommand is being built (issue 2).
"""

from __future__ import annotations

import argparse
import sys

HELP = "Print every symbolic derivation of the paper's theory [not available yet]"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    print("bridgestat theory: not available yet (issue 2 is open); nothing was run.",
          file=sys.stderr)
    return 2
