"""The paper's report: reproduction.tex, a PDF without LaTeX, and the PDF with LaTeX.

`write_paper(out_dir, ...)` runs the main job (`validation.reproduce.reproduce`) into
``out_dir``, or copies the outputs of a finished one (``results=DIR``), then writes

- ``report.pdf`` always (matplotlib only, `write_pdf_report`): the comparison table of
  results.json on `table_pages` page(s), then, with ``study=``, the study's conclusion
  (`validation.study.conclusion.CONCLUSION_PAGES` pages), then one page per figure (its
  PNG and caption);
- ``reproduction.tex`` (`validation.tex.reproduction_tex`): what was computed, the
  table (results.tex), with ``study=`` a section on what the readings say, and every
  figure (the PDFs);
- ``study_conclusion.md`` with ``study=``: the conclusion computed from the study
  tables (`validation.study.conclusion.conclude`), beside results.md;
- ``reproduction.pdf`` where pdflatex is installed (`validation.tex.build_pdf`).

Every output path is checked, and existing outputs refused unless ``force``, before any
work; a refused call creates nothing.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import shutil
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import figures as _figures
from .arguments import check_n_boot
from .outputs import check_output_dir
from .quantities import PAPER_NUMBERS, QUANTITIES
from .reproduce import OUTPUT_FILES, reproduce
from .reproduce import existing_outputs as _reproduce_outputs

#: what `write_paper` adds to the outputs of `reproduce`
PAPER_FILES = ("report.pdf", "reproduction.tex", "reproduction.pdf", "study_conclusion.md")
#: the conclusion of the studies given to `write_paper` (``study=``)
STUDY_CONCLUSION_FILE = "study_conclusion.md"
#: rows of the comparison table per page of report.pdf
TABLE_ROWS_PER_PAGE = 16


@dataclasses.dataclass(frozen=True)
class PaperResult:
    """What `write_paper` wrote: the folder, the PDF report, the .tex, the LaTeX PDF (None
    without pdflatex or when it failed, with the reason in ``latex_message``) and the
    figures included."""

    out_dir: Path
    report_pdf: Path
    tex: Path
    latex_pdf: Path | None
    latex_message: str
    figures: tuple[str, ...]
    conclusion: Any = None  # validation.study.conclusion.StudyConclusion, with study=
    conclusion_md: Path | None = None


def table_pages(n_rows: int) -> int:
    """Pages of report.pdf that hold a comparison table of ``n_rows`` rows."""
    return max(1, math.ceil(n_rows / TABLE_ROWS_PER_PAGE))


def _plain(caption: str) -> str:
    """A LaTeX caption as plain text for matplotlib (no mathtext: nothing can fail to parse)."""
    subs = (
        (r"\\texttt\{([^}]*)\}", r"\1"),
        (r"\\rm\s*", ""),
        (r"\\langle", "⟨"),
        (r"\\rangle", "⟩"),
        (r"\\Theta", "Θ"),
        (r"\\Phi", "Φ"),
        (r"\\sigma", "σ"),
        (r"\\neq", "≠"),
        (r"\\sin", "sin"),
        (r"\\log", "log"),
        (r"\\,", " "),
        (r"\\%", "%"),
        (r"\^2", "²"),
        (r"[${}]", ""),
    )
    for pat, rep in subs:
        caption = re.sub(pat, rep, caption)
    return caption.replace("\\", "")


def _table_cells(row: dict[str, Any]) -> list[str]:
    from .report import _fmt, _ours, _paper

    return [
        f"{row['label']} ({row['key']})",
        _paper(row),
        _ours(row),
        _fmt(row["n_sigma"], 2),
        row["status"],
        row["role"],
    ]


_HEAD = ("quantity", "paper", "ours", "n_σ", "status", "role")
_WIDTHS = (34, 9, 16, 6, 30, 10)  # characters per column before wrapping


def table_page(rows: Sequence[dict[str, Any]], meta: dict[str, Any], page: int, n_pages: int):
    """One A4 page of the comparison table (rows of results.json) as a matplotlib figure,
    headed by the data set and, for reduced statistics, a warning; the caller closes it."""
    plt = _figures._plt()
    fig = plt.figure(figsize=(8.27, 11.69))
    title = "Mehta, Barker & Luck (2004): the paper's numbers beside ours"
    fig.text(0.5, 0.97, title, ha="center", va="top", fontsize=12)
    sub = (
        f"preset {meta.get('preset', '?')}: {meta.get('description', '')}; "
        f"bootstrap B = {meta.get('n_boot', '?')}; page {page + 1} of {n_pages}"
    )
    fig.text(0.5, 0.945, textwrap.fill(sub, 110), ha="center", va="top", fontsize=7)
    if meta.get("reduced_statistics"):
        fig.text(
            0.5,
            0.92,
            "Reduced statistics: uncertainties are large and some fits are under-powered.",
            ha="center",
            va="top",
            fontsize=8,
            color="firebrick",
        )
    ax = fig.add_axes((0.03, 0.03, 0.94, 0.87))
    ax.axis("off")
    cells = [
        [textwrap.fill(c, w) for c, w in zip(_table_cells(r), _WIDTHS, strict=True)] for r in rows
    ]
    tab = ax.table(
        cellText=cells,
        colLabels=list(_HEAD),
        colWidths=[w / sum(_WIDTHS) for w in _WIDTHS],
        loc="upper center",
        cellLoc="left",
    )
    tab.auto_set_font_size(False)
    tab.set_fontsize(6.5)
    for (i, _), cell in tab.get_celld().items():
        lines = 1 if i == 0 else max(c.count("\n") + 1 for c in cells[i - 1])
        cell.set_height(0.011 * lines + 0.008)
    return fig


def figure_page(out_dir: Path, label: str, caption: str):
    """One A4 page with the PNG of figure ``label`` from ``out_dir`` and its caption (a
    missing PNG is said on the page); the caller closes it."""
    plt = _figures._plt()
    fig = plt.figure(figsize=(8.27, 11.69))
    fig.text(0.5, 0.97, label, ha="center", va="top", fontsize=12)
    fig.text(0.5, 0.2, textwrap.fill(_plain(caption), 100), ha="center", va="top", fontsize=8)
    ax = fig.add_axes((0.05, 0.22, 0.9, 0.72))
    ax.axis("off")
    png = out_dir / f"{label}.png"
    if png.exists():
        ax.imshow(plt.imread(png))
    else:
        ax.text(0.5, 0.5, f"{png.name} was not written", ha="center", va="center")
    return fig


def write_pdf_report(
    out_dir: str | os.PathLike[str],
    *,
    path: str | os.PathLike[str] | None = None,
    figures: Sequence[str] | None = None,
    conclusion: Any = None,
) -> Path:
    """report.pdf from the outputs of `reproduce` in ``out_dir`` (results.json and the PNG
    figures), with matplotlib alone: the comparison table (`table_pages` pages,
    `table_page`), then the pages of ``conclusion`` (a
    `validation.study.conclusion.StudyConclusion`, `StudyConclusion.pdf_pages`) where
    given, then one page per figure of ``figures`` (`figure_page`; default every figure
    of `validation.figures.FIGURES`)."""
    from matplotlib.backends.backend_pdf import PdfPages

    plt = _figures._plt()
    out = Path(out_dir)
    res = json.loads((out / "results.json").read_text())
    meta = res.get("meta", {})
    rows = [res[pn.key] for pn in PAPER_NUMBERS if pn.key in res]
    labels = tuple(_figures.FIGURES if figures is None else figures)
    captions = {q.label: q.caption for q in QUANTITIES}
    target = Path(path) if path is not None else out / "report.pdf"
    n_pages = table_pages(len(rows))
    with PdfPages(target, metadata={"Creator": "bridgestat", "CreationDate": None}) as pdf:
        for page in range(n_pages):
            chunk = rows[page * TABLE_ROWS_PER_PAGE : (page + 1) * TABLE_ROWS_PER_PAGE]
            fig = table_page(chunk, meta, page, n_pages)
            try:
                pdf.savefig(fig)
            finally:
                plt.close(fig)
        for fig in conclusion.pdf_pages() if conclusion is not None else ():
            try:
                pdf.savefig(fig)
            finally:
                plt.close(fig)
        for lab in labels:
            fig = figure_page(out, lab, captions.get(lab, ""))
            try:
                pdf.savefig(fig)
            finally:
                plt.close(fig)
    return target


def existing_outputs(out_dir: str | os.PathLike[str]) -> list[Path]:
    """Outputs of a previous `write_paper` (or `reproduce`) in ``out_dir``."""
    out = Path(out_dir)
    return _reproduce_outputs(out) + [out / n for n in PAPER_FILES if (out / n).exists()]


def write_paper(
    out_dir: str | os.PathLike[str],
    *,
    results: str | os.PathLike[str] | None = None,
    preset: str = "quick",
    runs: Sequence[str | os.PathLike[str]] | None = None,
    runs_dir: str | os.PathLike[str] | None = None,
    seed: int = 1,
    n_boot: int | None = None,
    calibration: str | os.PathLike[str] | None = None,
    study: Sequence[str | os.PathLike[str]] | None = None,
    force: bool = False,
    progress: bool = True,
) -> PaperResult:
    """The paper's report into ``out_dir`` (see the module docstring).

    **Arguments:**

    - `results`: the folder of a finished `bridgestat reproduce` to take the outputs
      from, instead of running the job.
    - `preset`, `runs`, `runs_dir` (default ``out/paper-runs-PRESET``), `seed`, `n_boot`,
      `calibration`, `progress`: as `validation.reproduce.reproduce`.
    - `study`: ``study.csv`` tables of ``bridgestat study`` (or folders holding one):
      their conclusion (`validation.study.conclusion.conclude`) goes into report.pdf,
      reproduction.tex and ``study_conclusion.md``. Without it the outputs are as before.
    - `force`: replace the outputs already in ``out_dir`` (refused otherwise,
      FileExistsError).

    Raises `validation.outputs.OutputPathError` (an output that cannot be written),
    FileExistsError, FileNotFoundError or ValueError (among them
    `validation.study.conclusion.StudyTableError`: a study table that cannot be read)
    before any work.
    """
    out = check_output_dir(out_dir)
    if n_boot is not None:
        check_n_boot(n_boot)
    conclusion = None
    if study is not None:
        from .study.conclusion import conclude

        # every table read and checked before any work
        conclusion = conclude(study, what="--study")
    old = existing_outputs(out)
    if old and not force:
        raise FileExistsError(
            f"{out} already holds outputs ({', '.join(p.name for p in old[:4])}...): "
            "pass --force to replace them, or choose another --out"
        )
    if results is not None:
        src = Path(results)
        if not (src / "results.json").exists():
            raise FileNotFoundError(f"{src}/results.json not found (run reproduce first)")
        out.mkdir(parents=True, exist_ok=True)
        names = list(OUTPUT_FILES) + [
            f"{lab}.{fmt}" for lab in _figures.FIGURES for fmt in _figures.FORMATS
        ]
        for n in names:
            if (src / n).exists() and (src / n).resolve() != (out / n).resolve():
                shutil.copy2(src / n, out / n)
    else:
        reproduce(
            out,
            preset=preset,
            runs=runs,
            runs_dir=runs_dir if runs_dir is not None else f"out/paper-runs-{preset}",
            seed=seed,
            n_boot=n_boot,
            calibration=calibration,
            force=True,  # refusal was decided above for the whole folder
            progress=progress,
        )
    return _write_documents(out, conclusion)


def _write_documents(out: Path, conclusion: Any = None) -> PaperResult:
    from .tex import build_pdf, reproduction_tex

    meta = json.loads((out / "results.json").read_text()).get("meta", {})
    caps = {q.label: q.caption or q.label for q in QUANTITIES}
    figs = tuple(lab for lab in _figures.FIGURES if (out / f"{lab}.pdf").exists())
    report_pdf = write_pdf_report(out, conclusion=conclusion)
    md = out / STUDY_CONCLUSION_FILE
    if conclusion is not None:
        md.write_text(
            "# The study's conclusion\n\n" + conclusion.markdown(heading="##"), encoding="utf-8"
        )
        sections: tuple[str, ...] = (conclusion.latex(),)
    else:
        # a replaced folder (--force) keeps no conclusion of studies no longer given
        md.unlink(missing_ok=True)
        sections = ()
    tex = out / "reproduction.tex"
    tex.write_text(reproduction_tex(meta, [(f, caps[f]) for f in figs], sections=sections))
    latex_pdf, why = build_pdf(tex)
    return PaperResult(
        out,
        report_pdf,
        tex,
        latex_pdf,
        why,
        figs,
        conclusion=conclusion,
        conclusion_md=md if conclusion is not None else None,
    )
