"""Studies: every number of the paper's table under several readings, side by side.

A reading is a source of packings (simulator parameters, DEM pours, packing or run
files) analysed with one identification convention (`spec`); `run_study` runs the
matrix sources x conventions x Phi through the chains (resumable), `table` writes
``study.csv`` / ``study.md``, `score` the joint match with the paper's table, `figures`
the quantities against the readings, and `conclusion` what the finished tables say
(`conclude`: robust and moving quantities, the best joint match, the paper's headline).
The command is ``bridgestat study SPEC.toml`` (``--conclude CSV...`` for the last).
"""

from .run import QUANTITIES as QUANTITIES
from .run import StudyResult as StudyResult
from .run import run_cell as run_cell
from .run import run_study as run_study
from .score import PAPER_TABLE as PAPER_TABLE
from .score import PaperTarget as PaperTarget
from .score import Score as Score
from .score import joint_score as joint_score
from .spec import DEFAULT_REL_TOL as DEFAULT_REL_TOL
from .spec import Convention as Convention
from .spec import SpecError as SpecError
from .spec import StudySpec as StudySpec
from .spec import load_spec as load_spec
from .spec import parse_spec as parse_spec
from .table import COLUMNS as COLUMNS

# isort: split
# --- the conclusion of finished study tables ---
from .conclusion import StudyConclusion as StudyConclusion
from .conclusion import StudyTableError as StudyTableError
from .conclusion import conclude as conclude
from .conclusion import write_conclusion as write_conclusion
