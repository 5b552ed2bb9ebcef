"""The `bridgestat` command: one subcommand per module in `validation.commands`."""

from __future__ import annotations

import argparse
import importlib
import sys

#: subcommand -> module (in order of the help listing)
COMMANDS: dict[str, str] = {
    "theory": "validation.commands.theory",
    "sde": "validation.commands.sde",
    "simulate": "validation.commands.simulate",
    "calibrate": "validation.commands.calibrate",
    "export": "validation.commands.export",
    "analyze": "validation.commands.analyze",
    "pour": "validation.commands.pour",
    "reproduce": "validation.commands.reproduce",
    "paper": "validation.commands.paper",
    "study": "validation.commands.study",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bridgestat",
        description="Statistics of bridges in granular packings: theory, simulation, validation.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, modname in COMMANDS.items():
        mod = importlib.import_module(modname)
        p = sub.add_parser(
            name,
            help=mod.HELP,
            description=mod.__doc__,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc = args._run(args)
    except KeyboardInterrupt:
        print("bridgestat: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
