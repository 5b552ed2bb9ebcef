"""File formats: packings from other codes in, packings out for visualisation.

One module per format: `lammps` (LAMMPS/LIGGGHTS text dumps), `contacts` (contact lists:
LAMMPS local dumps and tables, with normal forces), `gsd` (HOOMD/OVITO GSD), `extxyz`
(extended XYZ), `table` (CSV). `frame` holds the `ExternalFrame` every reader returns,
`dispatch` picks the reader from the extension (`read_frame`), `base` chooses the base
spheres by a stated rule (`choose_base`), and `convert` turns a frame into a `Packing`
(`to_packing`, `read_packing`: base, floor, contact checks, supporting triplets).
`analysis` is the bridge analysis of a whole file or run (`analyze_file`, what
`bridgestat analyze` writes).
`formats` re-exports the readers and writers under the former single module's name.
"""

from .analysis import AnalysisOptions as AnalysisOptions
from .analysis import AnalysisResult as AnalysisResult
from .analysis import ConfigAnalysis as ConfigAnalysis
from .analysis import analyze_file as analyze_file
from .base import BASE_RULES as BASE_RULES
from .base import BaseChoice as BaseChoice
from .base import choose_base as choose_base
from .contacts import FORCE_NAMES as FORCE_NAMES
from .contacts import read_contact_forces as read_contact_forces
from .contacts import read_contact_list as read_contact_list
from .contacts import read_contacts as read_contacts
from .convert import read_packing as read_packing
from .convert import to_packing as to_packing
from .dispatch import FORMATS as FORMATS
from .dispatch import detect_format as detect_format
from .dispatch import read_frame as read_frame
from .extxyz import read_extxyz as read_extxyz
from .extxyz import write_extxyz as write_extxyz
from .frame import ExternalFrame as ExternalFrame
from .frame import FormatError as FormatError
from .gsd import read_gsd as read_gsd
from .gsd import write_gsd as write_gsd
from .lammps import read_lammps_dump as read_lammps_dump
from .table import BASE_FLAG_NAMES as BASE_FLAG_NAMES
from .table import read_csv as read_csv
