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
import json
import sys
from pathlib import Path

HELP = "Print every symbolic derivation of the paper's theory (and check it against the paper)"

_EXTENSIONS = (".json", ".tex")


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


def _status(matched: bool | None) -> str:
    return {True: "MATCH", False: "MISMATCH", None: "no printed form"}[matched]


def _records(checks, descriptions, elapsed):
    import sympy as sp

    recs = []
    for c in checks:
        lhs, what = descriptions.get(c.label, (c.label, ""))
        derived, printed = c.derived, c.printed
        if isinstance(derived, sp.Eq):  # `ou`: show the right-hand sides under lhs
            derived = derived.rhs
            printed = None if printed is None else printed.rhs
        recs.append(
            {
                "label": c.label,
                "description": what,
                "lhs_latex": lhs,
                "derived_latex": sp.latex(derived),
                "derived_sympy": sp.srepr(c.derived),
                "derived_str": str(c.derived),
                "printed_latex": None if printed is None else sp.latex(printed),
                "matched": c.matched,
                "check": c.how,
            }
        )
    return {
        "source": "Mehta, Barker & Luck (2004), section on bridge orientation; "
        "derived with sympy by theory.symbolic",
        "derivation_time_s": elapsed,
        "all_matched": all(r["matched"] is not False for r in recs),
        "derivations": recs,
    }


def _tex(doc: dict) -> str:
    lines = [
        r"\documentclass{article}",
        r"\usepackage{amsmath,amssymb}",
        r"\begin{document}",
        r"\section*{Symbolic derivations (bridgestat theory)}",
        doc["source"].replace("&", r"\&") + ".",
        "",
    ]
    for r in doc["derivations"]:
        label = r["label"].replace("_", r"\_")
        status = _status(r["matched"])
        check = r["check"].replace("_", r"\_").replace("`", "")
        lines.append(rf"\paragraph{{{label}}} ({status}: {check})")
        lines.append(r"\begin{align*}")
        lines.append(rf"{r['lhs_latex']} &= {r['derived_latex']}")
        if r["printed_latex"] is not None:
            lines.append(rf"\\ \text{{compared with}}\quad &{r['printed_latex']}")
        lines.append(r"\end{align*}")
    lines += [r"\end{document}", ""]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    out: Path | None = args.out
    if out is not None:
        if out.suffix.lower() not in _EXTENSIONS:
            print(
                f"bridgestat theory: --out {out}: unsupported extension {out.suffix!r} "
                f"(use one of {', '.join(_EXTENSIONS)})",
                file=sys.stderr,
            )
            return 2
        if out.exists() and not args.force:
            print(
                f"bridgestat theory: --out {out}: file exists; refusing to overwrite "
                "(pass --force to replace it)",
                file=sys.stderr,
            )
            return 2

    import sympy as sp

    from theory import symbolic

    derived = symbolic.derivations()
    elapsed = symbolic.derivation_time()
    cpu = symbolic.derivation_cpu_time()
    checks = symbolic.check_derivations()
    assert [c.label for c in checks] == list(derived)

    width = max(len(c.label) for c in checks)
    for c in checks:
        lhs, what = symbolic.DESCRIPTIONS.get(c.label, (c.label, ""))
        print(f"{c.label:<{width}}  [{_status(c.matched)}]  {what}")
        expr = c.derived.rhs if isinstance(c.derived, sp.Eq) else c.derived
        if args.pretty:
            print(sp.pretty(expr, use_unicode=True))
        else:
            print(f"    {lhs} = {sp.latex(expr)}")
        if c.matched is not None:
            print(f"    check: {c.how}")
    n_bad = sum(c.matched is False for c in checks)
    n_ok = sum(c.matched is True for c in checks)
    n_na = sum(c.matched is None for c in checks)
    print(
        f"\n{len(checks)} derivations in {elapsed:.2f} s wall ({cpu:.2f} s CPU): {n_ok} matched, "
        f"{n_bad} mismatched, {n_na} without a printed form"
    )

    if out is not None:
        doc = _records(checks, symbolic.DESCRIPTIONS, elapsed)
        doc["derivation_cpu_time_s"] = cpu
        text = json.dumps(doc, indent=2) + "\n" if out.suffix.lower() == ".json" else _tex(doc)
        out.parent.mkdir(parents=True, exist_ok=True)
        mode = "w" if args.force else "x"  # "x": never overwrite (race-free)
        try:
            with open(out, mode, encoding="utf-8") as fh:
                fh.write(text)
        except FileExistsError:
            print(
                f"bridgestat theory: --out {out}: file exists; refusing to overwrite",
                file=sys.stderr,
            )
            return 2
        print(f"wrote {out}")
    return 1 if n_bad else 0
