"""bridgestat simulate: run a steady-state restructuring chain and store configurations (hdf5).

Not available yet: this subcommand is being built (issue 5).
"""

from __future__ import annotations

import argparse
import sys

HELP = "Run a steady-state restructuring chain and store configurations (HDF5) [not available yet]"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    print("bridgestat simulate: not available yet (issue 5 is open); nothing was run.",
          file=sys.stderr)
    return 2
