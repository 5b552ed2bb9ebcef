"""bridgestat.sim: the restructuring simulator, bridges, chains and file formats.

Public API (explicit re-exports only).
"""

from .packing import FLOOR as FLOOR
from .packing import NO_SUPPORT as NO_SUPPORT
from .packing import Packing as Packing

# --- simulator core: deposit, restructure, invariants (issue 4) ---

# --- chains, store, ensembles, export (issue 5) ---

# --- bridges, geometry, readers for other codes (issue 6) ---
