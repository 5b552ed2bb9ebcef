"""The paper's figures and quantities, one small object each (`Quantity`).

Each object holds a label (the paper's figure label, e.g. ``figflin``), the paper's
numbers it is compared with (`PaperNumber`: defined once, here), its estimators (per
volume fraction and pooled) returning `validation.fits.Estimate`s and a typed result,
and its figure. `QUANTITIES` is the order of the analysis, of the comparison table and
of the figures:

- `packing` (Phi, Z, fraction of spheres in bridges, linear fraction; no figure),
- `lengths`: ``figflin`` (`fexp`), ``figfall`` (`fpower`), the complex-dominance size,
- `diameters`: ``figrlin``, ``figrall`` (`nudef`),
- `base_extension`: ``fig8``,
- `orientation`: ``figgauss``, ``figvar`` (`Thvar`),
- `diameters`: ``figzed`` (`zed`), `phi_dependence`: ``figphi``,
- `nonlinear`: ``fignonlin`` (the nonlinear model), `azimuth`: ``figazimuth``.
"""

# isort: split
from .azimuth import AZIMUTH as AZIMUTH
from .base import Fitting as Fitting
from .base import PaperNumber as PaperNumber
from .base import Quantity as Quantity
from .base import Sample as Sample
from .base_extension import BASE_EXTENSION as BASE_EXTENSION
from .diameters import ALL_DIAMETER as ALL_DIAMETER
from .diameters import LINEAR_DIAMETER as LINEAR_DIAMETER
from .diameters import LINEAR_EXTENTS as LINEAR_EXTENTS
from .lengths import ALL_SIZES as ALL_SIZES
from .lengths import COMPLEX_DOMINANCE as COMPLEX_DOMINANCE
from .lengths import LINEAR_LENGTHS as LINEAR_LENGTHS
from .nonlinear import NONLINEAR_MODEL as NONLINEAR_MODEL
from .orientation import ANGLE_VARIANCE as ANGLE_VARIANCE
from .orientation import THETA_DISTRIBUTION as THETA_DISTRIBUTION
from .packing import PACKING as PACKING
from .phi_dependence import PHI_DEPENDENCE as PHI_DEPENDENCE

#: every quantity, in the order of the analysis, the table and the figures
QUANTITIES: tuple[Quantity, ...] = (
    PACKING,
    LINEAR_LENGTHS,
    ALL_SIZES,
    COMPLEX_DOMINANCE,
    LINEAR_DIAMETER,
    ALL_DIAMETER,
    BASE_EXTENSION,
    THETA_DISTRIBUTION,
    ANGLE_VARIANCE,
    LINEAR_EXTENTS,
    PHI_DEPENDENCE,
    NONLINEAR_MODEL,
    AZIMUTH,
)

#: every number of the paper beside which ours is reported, in table order
PAPER_NUMBERS: tuple[PaperNumber, ...] = tuple(pn for q in QUANTITIES for pn in q.numbers)


def paper_value(key: str) -> float | None:
    """The paper's value of ``key`` (a key of `PAPER_NUMBERS`)."""
    for pn in PAPER_NUMBERS:
        if pn.key == key:
            return pn.paper
    raise KeyError(f"no paper number {key!r}")
