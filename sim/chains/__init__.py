"""Steady-state chains of restructuring cycles and their storage.

Owns a chain of cycles with steady-state detection and decorrelated sampling (`chain`),
the calibration of the shaking amplitude against the target volume fraction
(`calibrate`, which sits above the chain), ensembles of chains on local processes or a
Dask cluster (`ensemble`), and the crash-safe HDF5 run file (`store`).
"""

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
