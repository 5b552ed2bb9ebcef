"""Compatibility module: the readers and writers of `sim.io` under their former single
module (`sim.io.formats`). New code imports from `sim.io` (or the per-format modules)."""

from .contacts import read_contact_forces as read_contact_forces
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
from .table import read_csv as read_csv
