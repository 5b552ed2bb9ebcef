"""bridgestat.validation: theory against simulation, the paper's figures and table, the CLI.

Public API (explicit re-exports only).
"""

# isort: split
# --- estimators (fits), quantities, figures, report, reproduce, paper ---
from . import analysis as analysis
from . import figures as figures
from . import fits as fits
from . import quantities as quantities
from . import report as report
from .analysis import Analysis as Analysis
from .analysis import AnalysisOptions as AnalysisOptions
from .analysis import analyse as analyse
from .figures import FIGURES as FIGURES
from .figures import make_figures as make_figures
from .fits import ConfigBootstrap as ConfigBootstrap
from .fits import Estimate as Estimate
from .fits import Fit as Fit
from .fits import FitError as FitError
from .fits import bootstrap_fit as bootstrap_fit
from .outputs import OutputPathError as OutputPathError
from .paper import write_paper as write_paper
from .paper import write_pdf_report as write_pdf_report
from .quantities import PAPER_NUMBERS as PAPER_NUMBERS
from .quantities import QUANTITIES as QUANTITIES
from .quantities import PaperNumber as PaperNumber
from .quantities import Quantity as Quantity
from .report import comparison as comparison
from .report import write_report as write_report
from .reproduce import PRESETS as PRESETS
from .reproduce import Preset as Preset
from .reproduce import reproduce as reproduce
