"""The restructuring simulator's engine: what moves spheres.

Owns the cell lists and periodic geometry (`cells`, `geometry`), the collective drop and
roll (`drop_and_roll`, its rounds' height order `ordering`), the Monte Carlo compression
in gravity (`compression`), the sequential deposit on a rough base (`deposit`), one
restructuring cycle of dilation, Monte Carlo compression and drop and roll
(`restructure`, configured by `RestructureParams`), and the invariants every packing it
returns satisfies (`invariants`). It knows nothing of chains, files or bridges.
"""

from .cells import SystemSizeError as SystemSizeError
from .deposit import deposit as deposit
from .deposit import random_base as random_base
from .invariants import CheckReport as CheckReport
from .invariants import OverlapError as OverlapError
from .invariants import PackingInvariantError as PackingInvariantError
from .invariants import check_packing as check_packing
from .restructure import MAX_AMPLITUDE as MAX_AMPLITUDE
from .restructure import CycleInfo as CycleInfo
from .restructure import RestructureParams as RestructureParams
from .restructure import restructure as restructure
