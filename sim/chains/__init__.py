"""Steady-state chains of restructuring cycles and their storage.

Owns the chain specification (`spec`: one frozen, validated `ChainSpec` holding the
system, the restructuring parameters, the steady-state rule and the sampling policy),
the time-series statistics of a chain (`timeseries`: autocorrelation time, block
errors, steady-state detection), a chain of cycles with steady-state detection and
decorrelated sampling (`chain`), the calibration table Phi(A) (`calibration_table`) and
its measurement (`calibrate`, which sits above the chain), ensembles of chains on local
processes or a Dask cluster (`ensemble`), and the crash-safe, checksummed HDF5 run file
(`store`). Imports go one way: checks, timeseries, calibration_table <- spec <- store <-
chain <- calibrate, ensemble.
"""

from .calibrate import calibrate as calibrate
from .calibration_table import CalibrationTable as CalibrationTable
from .calibration_table import amplitude_for_phi as amplitude_for_phi
from .chain import SteadyStateError as SteadyStateError
from .chain import run_chain as run_chain
from .chain import summarize_run as summarize_run
from .ensemble import expand_sweep as expand_sweep
from .ensemble import load_sweep as load_sweep
from .ensemble import run_ensemble as run_ensemble
from .spec import ChainSpec as ChainSpec
from .spec import SamplingPolicy as SamplingPolicy
from .spec import SteadyStateRule as SteadyStateRule
from .spec import default_cell as default_cell
from .store import Run as Run
from .store import RunFileError as RunFileError
from .store import load_run as load_run
from .timeseries import autocorrelation_time as autocorrelation_time
from .timeseries import block_mean_error as block_mean_error
from .timeseries import detect_steady_state as detect_steady_state
