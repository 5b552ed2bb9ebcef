"""bridgestat theory: print every symbolic derivation of the paper's theory.

Each result of the paper's section on bridge orientation (`thcor`, the link-angle
variance, sigma_eq^2, `Thvar`, `thas`, `zed`, `fexp` and the survival law), plus the
stationary statistics of the nonlinear model (`cou1`, `cou2`, beyond the paper), is
derived with sympy from the model equations (theory.symbolic) and compared with the form
the paper prints: sympy must prove derived - printed == 0.  The exit code is 1 when any
comparison fails.

  bridgestat theory                      # LaTeX one-liners
  bridgestat theory --pretty             # sympy pretty-printed
  bridgestat theory --out theory.json    # also write them (.json or .tex)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "Print every symbolic derivation of the paper's theory (and check it against the paper)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE",
        help="also write the derivations to FILE (.json or .tex)",
    )
    parser.add_argument(
        "--force", action="store_true", help="overwrite FILE if it exists (default: refuse)"
    )
    parser.add_argument(
        "--pretty", action="store_true", help="sympy pretty-print instead of LaTeX on the terminal"
    )


def run(args: argparse.Namespace) -> int:
    from validation.derivations import check_derivations_file, derive, status
    from validation.outputs import OutputPathError

    try:
        if args.out is not None:  # before the derivations (seconds of sympy)
            check_derivations_file(args.out, force=args.force)
    except OutputPathError as exc:
        print(f"bridgestat theory: {exc}", file=sys.stderr)
        return 2
    import sympy as sp

    d = derive()
    width = max(len(c.label) for c in d.checks)
    for c in d.checks:
        lhs, what = d.descriptions.get(c.label, (c.label, ""))
        print(f"{c.label:<{width}}  [{status(c.matched)}]  {what}")
        expr = d.expression(c)
        print(sp.pretty(expr, use_unicode=True) if args.pretty else f"    {lhs} = {sp.latex(expr)}")
        if c.matched is not None:
            print(f"    check: {c.how}")
    from theory import symbolic

    where = (
        "read from the on-disk cache of an earlier run with the same sources and sympy "
        "(BRIDGESTAT_NO_CACHE=1 derives afresh)"
        if symbolic.derivations_cached()
        else "derived"
    )
    print(
        f"\n{len(d.checks)} derivations {where} in {d.elapsed:.2f} s wall ({d.cpu:.2f} s CPU): "
        f"{d.n_matched} matched, {d.n_mismatched} mismatched, {d.n_unprinted} without a printed "
        "form"
    )
    if args.out is not None:
        try:
            print(f"wrote {d.write(args.out, force=args.force)}")
        except OutputPathError as exc:
            print(f"bridgestat theory: {exc}", file=sys.stderr)
            return 2
    return 1 if d.n_mismatched else 0
