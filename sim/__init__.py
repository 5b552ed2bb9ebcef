"""bridgestat.sim: the restructuring simulator, bridges, chains and file formats.

The package is organised in rooms, each owning one concern:

- `sim.packing`, `sim.observables`: the shared vocabulary, a `Packing` (points, box, base,
  supporting triplets) and what is measured on one (contacts, Z, bulk Phi, mutual pairs);
- `sim.engine`: the simulator itself (cell lists, geometry, drop and roll, deposit,
  restructuring cycle, invariants);
- `sim.chains`: steady-state chains, calibration, ensembles and the HDF5 run file;
- `sim.bridges`: supporting-triplet inference, bridge identification and geometry;
- `sim.io`: readers and writers of other codes' files, and the bridge analysis of a file.

Rooms import the shared modules and rooms below them (chains -> engine; io -> bridges),
never the package `sim` itself. Public API (explicit re-exports only).
"""

from .packing import FLOOR as FLOOR
from .packing import NO_SUPPORT as NO_SUPPORT
from .packing import Packing as Packing

# isort: split
# --- simulator core: deposit, restructure, invariants ---
from . import bridges as bridges
from . import chains as chains
from . import engine as engine
from . import io as io
from . import observables as observables
from .engine.cells import SystemSizeError as SystemSizeError
from .engine.deposit import deposit as deposit
from .engine.deposit import random_base as random_base
from .engine.invariants import CheckReport as CheckReport
from .engine.invariants import OverlapError as OverlapError
from .engine.invariants import PackingInvariantError as PackingInvariantError
from .engine.invariants import check_packing as check_packing
from .engine.restructure import CycleInfo as CycleInfo
from .engine.restructure import RestructureParams as RestructureParams
from .engine.restructure import restructure as restructure
from .engine.restructure import set_mc_threads as set_mc_threads
from .observables import bulk_mask as bulk_mask
from .observables import bulk_slab as bulk_slab
from .observables import contacts as contacts
from .observables import coordination as coordination
from .observables import mutual_fraction as mutual_fraction
from .observables import mutual_pairs as mutual_pairs
from .observables import support_heights as support_heights
from .observables import volume_fraction as volume_fraction

# isort: split
# --- chains, store, ensembles, export ---
from .chains.calibrate import calibrate as calibrate
from .chains.calibration_table import CalibrationTable as CalibrationTable
from .chains.calibration_table import amplitude_for_phi as amplitude_for_phi
from .chains.chain import SteadyStateError as SteadyStateError
from .chains.chain import run_chain as run_chain
from .chains.chain import summarize_run as summarize_run
from .chains.ensemble import expand_sweep as expand_sweep
from .chains.ensemble import load_sweep as load_sweep
from .chains.ensemble import run_ensemble as run_ensemble
from .chains.spec import ChainSpec as ChainSpec
from .chains.spec import SamplingPolicy as SamplingPolicy
from .chains.spec import SteadyStateRule as SteadyStateRule
from .chains.spec import default_cell as default_cell
from .chains.store import Run as Run
from .chains.store import RunFileError as RunFileError
from .chains.store import load_run as load_run
from .chains.timeseries import autocorrelation_time as autocorrelation_time
from .chains.timeseries import block_mean_error as block_mean_error
from .chains.timeseries import detect_steady_state as detect_steady_state

# isort: split
# --- bridges, geometry, readers for other codes ---
from .bridges.catalogue import BridgeCatalogue as BridgeCatalogue
from .bridges.catalogue import find_bridges as find_bridges
from .bridges.triplets import TripletReport as TripletReport
from .bridges.triplets import infer_supports as infer_supports
from .io.contacts import read_contact_forces as read_contact_forces
from .io.contacts import read_contacts as read_contacts
from .io.convert import read_packing as read_packing
from .io.convert import to_packing as to_packing
from .io.dispatch import read_frame as read_frame
from .io.extxyz import write_extxyz as write_extxyz
from .io.frame import ExternalFrame as ExternalFrame
from .io.frame import FormatError as FormatError
from .io.gsd import write_gsd as write_gsd
