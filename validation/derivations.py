"""The symbolic derivations of the paper's theory, checked and recorded (`bridgestat theory`).

`derive()` runs `theory.symbolic` (every result of the paper's section on bridge
orientation and the stationary statistics of the nonlinear model), compares each with
the form the paper prints, and returns `Derivations`: the checks, their timing, the
JSON records (`records`) and `write` to a .json or .tex file (`validation.tex`).
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

from .outputs import OutputPathError, check_output_file

#: file types `Derivations.write` can write
EXTENSIONS = (".json", ".tex")


def status(matched: bool | None) -> str:
    """The outcome of one check: MATCH, MISMATCH, or no printed form to compare with."""
    return {True: "MATCH", False: "MISMATCH", None: "no printed form"}[matched]


def check_derivations_file(
    path: str | os.PathLike[str], *, force: bool = False, what: str = "--out"
) -> Path:
    """Check an output file of `Derivations.write` before deriving: a known extension, not
    an existing file unless ``force``, and writable. Raises `OutputPathError`."""
    p = Path(path)
    if p.suffix.lower() not in EXTENSIONS:
        raise OutputPathError(
            f"{what} {p}: unsupported extension {p.suffix!r} (use one of {', '.join(EXTENSIONS)})"
        )
    if p.exists() and not force:
        raise OutputPathError(
            f"{what} {p}: file exists; refusing to overwrite (pass --force to replace it)"
        )
    return check_output_file(p, what=what)  # existence decided above


@dataclasses.dataclass(frozen=True)
class Derivations:
    """The checked derivations: `checks` (theory.symbolic checks, in order), their
    `descriptions` ({label: (lhs LaTeX, words)}), wall and CPU time of the derivation."""

    checks: tuple[Any, ...]
    descriptions: dict[str, tuple[str, str]]
    elapsed: float
    cpu: float

    @property
    def n_matched(self) -> int:
        return sum(c.matched is True for c in self.checks)

    @property
    def n_mismatched(self) -> int:
        return sum(c.matched is False for c in self.checks)

    @property
    def n_unprinted(self) -> int:
        return sum(c.matched is None for c in self.checks)

    def expression(self, check: Any) -> Any:
        """What is shown of a check: the right-hand side of an equation, else the form."""
        import sympy as sp

        return check.derived.rhs if isinstance(check.derived, sp.Eq) else check.derived

    def records(self) -> dict[str, Any]:
        """The JSON document: source, timing, all_matched and one record per derivation."""
        import sympy as sp

        recs = []
        for c in self.checks:
            lhs, what = self.descriptions.get(c.label, (c.label, ""))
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
            "derivation_time_s": self.elapsed,
            "all_matched": all(r["matched"] is not False for r in recs),
            "derivations": recs,
            "derivation_cpu_time_s": self.cpu,
        }

    def write(self, path: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Write the records to ``path`` (.json, or .tex through `validation.tex`); an
        existing file is refused unless ``force`` (race-free: exclusive creation)."""
        from .tex import derivations_tex

        p = check_derivations_file(path, force=force)
        doc = self.records()
        text = json.dumps(doc, indent=2) + "\n" if p.suffix.lower() == ".json" else None
        if text is None:
            text = derivations_tex(doc)
        try:
            with open(p, "w" if force else "x", encoding="utf-8") as fh:
                fh.write(text)
        except FileExistsError:
            raise OutputPathError(f"--out {p}: file exists; refusing to overwrite") from None
        return p


def derive() -> Derivations:
    """Every derivation of `theory.symbolic`, checked against the paper's printed forms."""
    from theory import symbolic

    derived = symbolic.derivations()
    elapsed = symbolic.derivation_time()
    cpu = symbolic.derivation_cpu_time()
    checks = tuple(symbolic.check_derivations())
    if [c.label for c in checks] != list(derived):
        raise RuntimeError("theory.symbolic: the checks do not follow the derivations")
    return Derivations(checks, dict(symbolic.DESCRIPTIONS), elapsed, cpu)
