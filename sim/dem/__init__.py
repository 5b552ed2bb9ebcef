"""DEM packings made by LAMMPS from the project: a real granular engine, not the simulator.

Owns the configuration of a pour (`config`: `PourConfig`, the protocols, Silbert's
contact model), the rough base and the cloud (`geometry`), the LAMMPS data file and
input deck (`deck`), finding and running LAMMPS (`runner`), and the pour itself with
its read-back (`pour`: ``particles.dump``, ``contacts.dump``, ``pour.json``). The
packings it writes are read by `sim.io` like any other code's, base spheres by type.
"""

from .config import PROTOCOLS as PROTOCOLS
from .config import ContactModel as ContactModel
from .config import PourConfig as PourConfig
from .config import Protocol as Protocol
from .deck import deck_text as deck_text
from .deck import write_data as write_data
from .geometry import cloud as cloud
from .geometry import rough_base as rough_base
from .pour import PourResult as PourResult
from .pour import pour as pour
from .pour import read_pour as read_pour
from .runner import LammpsEngine as LammpsEngine
from .runner import LammpsError as LammpsError
from .runner import LammpsNotFoundError as LammpsNotFoundError
from .runner import find_lammps as find_lammps
