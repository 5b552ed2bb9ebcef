import subprocess
import sys

from validation.cli import COMMANDS, build_parser


def test_every_subcommand_is_registered():
    parser = build_parser()
    text = parser.format_help()
    for name in COMMANDS:
        assert name in text


def test_console_entry_point_runs():
    out = subprocess.run(
        [sys.executable, "-m", "validation", "--help"], capture_output=True, text=True, check=True
    )
    assert "reproduce" in out.stdout
