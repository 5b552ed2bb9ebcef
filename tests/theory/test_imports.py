"""`import theory` stays light: the closed forms need numpy only.

sympy (derivations, moment hierarchy), scipy, numba and JAX/diffrax are imported by the
functions that use them.  Checked in a fresh interpreter through `sys.modules` (which is
deterministic; no timing assertion -- the import cost is measured in README).
"""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("sympy", "scipy.stats", "scipy.integrate", "jax", "diffrax", "numba")


def _fresh(code: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    )
    return out.stdout.strip()


def test_import_theory_and_closed_forms_load_no_heavy_module():
    code = (
        "import sys, theory\n"
        "theory.mean_angle_variance([1.0, 2.0], a=0.55, sigma_eq2=0.093, sigma0_2=0.0)\n"
        "theory.ModelParams(a=0.55, b=0.0, c=1.0, delta1=0.2, delta2=0.3, sigma0_2=0.0)\n"
        f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    assert _fresh(code) == ""


def test_lazy_reexports_resolve():
    code = (
        "import sys, theory\n"
        "assert 'derivations' in dir(theory)\n"
        "from theory import derivations, printed_forms, check_derivations\n"
        "assert theory.derivations is derivations and callable(check_derivations)\n"
        "print('sympy' in sys.modules)\n"
    )
    assert _fresh(code) == "True"
