"""bridgestat.sim: the restructuring simulator, bridges, chains and file formats.

Public API (explicit re-exports only).
"""

from .packing import FLOOR as FLOOR
from .packing import NO_SUPPORT as NO_SUPPORT
from .packing import Packing as Packing

# isort: split
# --- simulator core: deposit, restructure, invariants (issue 4) ---
from . import observables as observables
from .deposit import deposit as deposit
from .deposit import random_base as random_base
from .invariants import CheckReport as CheckReport
from .invariants import PackingInvariantError as PackingInvariantError
from .invariants import check_packing as check_packing
from .observables import bulk_mask as bulk_mask
from .observables import bulk_slab as bulk_slab
from .observables import contacts as contacts
from .observables import coordination as coordination
from .observables import mutual_fraction as mutual_fraction
from .observables import mutual_pairs as mutual_pairs
from .observables import volume_fraction as volume_fraction
from .restructure import CycleInfo as CycleInfo
from .restructure import RestructureParams as RestructureParams
from .restructure import restructure as restructure

# isort: split
# --- chains, store, ensembles, export (issue 5) ---
from .calibrate import CalibrationTable as CalibrationTable
from .calibrate import amplitude_for_phi as amplitude_for_phi
from .calibrate import calibrate as calibrate
from .chain import SteadyStateError as SteadyStateError
from .chain import autocorrelation_time as autocorrelation_time
from .chain import block_mean_error as block_mean_error
from .chain import default_cell as default_cell
from .chain import detect_steady_state as detect_steady_state
from .chain import run_chain as run_chain
from .chain import summarize_run as summarize_run
from .ensemble import expand_sweep as expand_sweep
from .ensemble import load_sweep as load_sweep
from .ensemble import run_ensemble as run_ensemble
from .store import Run as Run
from .store import RunFileError as RunFileError
from .store import load_run as load_run

# isort: split
# --- bridges, geometry, readers for other codes (issue 6) ---
from .bridges import BridgeCatalogue as BridgeCatalogue
from .bridges import find_bridges as find_bridges
from .formats import ExternalFrame as ExternalFrame
from .formats import FormatError as FormatError
from .formats import read_contacts as read_contacts
from .formats import read_frame as read_frame
from .formats import read_packing as read_packing
from .formats import to_packing as to_packing
from .formats import write_extxyz as write_extxyz
from .formats import write_gsd as write_gsd
from .triplets import TripletReport as TripletReport
from .triplets import infer_supports as infer_supports
