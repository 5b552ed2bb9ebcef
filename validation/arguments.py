"""Validators shared by the command line and the library (light: no numpy, so that
`bridgestat --help` stays fast). One parameter, one validator: the command's argparse
``type`` and the library function call the same check."""

from __future__ import annotations

import argparse
import numbers
from typing import Any


def check_n_boot(n_boot: Any, *, what: str = "--bootstrap") -> int:
    """The number of bootstrap replicates B over configurations: an integer >= 0 (0: no
    bootstrap, analytic errors only). Returns it as int; raises ValueError naming ``what``."""
    if isinstance(n_boot, bool) or not isinstance(n_boot, numbers.Integral):
        raise ValueError(f"{what} must be an integer >= 0, got {n_boot!r}")
    if n_boot < 0:
        raise ValueError(f"{what} must be an integer >= 0 (0: no bootstrap), got {n_boot}")
    return int(n_boot)


def bootstrap_argument(text: str) -> int:
    """argparse ``type`` of ``--bootstrap B``: `check_n_boot` on the command line."""
    try:
        return check_n_boot(int(text))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be an integer >= 0 (0: no bootstrap), got {text!r}"
        ) from None
