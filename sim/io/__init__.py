"""File formats: packings from other codes in, packings out for visualisation.

Owns the readers of LAMMPS/LIGGGHTS dumps and local contact dumps, GSD (HOOMD/OVITO),
extended XYZ and CSV tables, their conversion to a `Packing` (`to_packing`,
`read_packing`), and the GSD / extended-XYZ writers.
"""

from .formats import ExternalFrame as ExternalFrame
from .formats import FormatError as FormatError
from .formats import read_contacts as read_contacts
from .formats import read_frame as read_frame
from .formats import read_packing as read_packing
from .formats import to_packing as to_packing
from .formats import write_extxyz as write_extxyz
from .formats import write_gsd as write_gsd
