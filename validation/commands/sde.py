"""bridgestat sde: integrate the coupled theta-phi sdes for an ensemble of paths.

Not available yet: this subcommand is being built (issue 3).
"""

from __future__ import annotations

import argparse
import sys

HELP = "Integrate the coupled theta-phi SDEs for an ensemble of paths [not available yet]"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    print("bridgestat sde: not available yet (issue 3 is open); nothing was run.",
          file=sys.stderr)
    return 2
