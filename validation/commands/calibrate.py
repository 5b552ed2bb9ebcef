"""bridgestat calibrate: measure the steady-state volume fraction phi(a) against shaking amplitude.

Not available yet: this subcommand is being built (issue 5).
"""

from __future__ import annotations

import argparse
import sys

HELP = "Measure the steady-state volume fraction Phi(A) against shaking amplitude [not available yet]"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    print("bridgestat calibrate: not available yet (issue 5 is open); nothing was run.",
          file=sys.stderr)
    return 2
