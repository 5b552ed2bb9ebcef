"""bridgestat reproduce: the main job: simulate, analyse bridges, fit, compare with theory, plot.

Not available yet: this subcommand is being built (issue 7).
"""

from __future__ import annotations

import argparse
import sys

HELP = "The main job: simulate, analyse bridges, fit, compare with theory, plot [not available yet]"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    print("bridgestat reproduce: not available yet (issue 7 is open); nothing was run.",
          file=sys.stderr)
    return 2
