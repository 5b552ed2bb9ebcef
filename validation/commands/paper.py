"""bridgestat paper: write the figures, table and reproduction.tex into paper/.

Runs the main job (`bridgestat reproduce`, same presets and options) with its outputs
in --out (default paper/, runs in out/paper-runs-PRESET), or takes the outputs of a
finished `bridgestat reproduce` (--results DIR), and writes paper/reproduction.tex:
a LaTeX report that says what was computed and includes the comparison table
(results.tex) and every figure. With pdflatex installed it also builds
paper/reproduction.pdf (otherwise it says so and skips the PDF). Existing outputs are
refused unless --force.

Examples:
  bridgestat paper                              # quick preset
  bridgestat paper --preset paper
  bridgestat paper --results out/reproduce-quick --out paper
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

HELP = "Write the figures, table and reproduction.tex into paper/"

#: what each figure shows (captions of reproduction.tex)
CAPTIONS = {
    "figflin": "Length distribution $f_n$ of linear bridges (reference $\\Phi$), semi-log. "
    "Lines: least squares on $\\log f_n$ (the paper's method) and the truncated geometric "
    "maximum-likelihood law \\texttt{fexp}.",
    "figfall": "Size distribution $f_n$ of all bridges, log-log, every $\\Phi$. Lines: "
    "log-log least squares and the discrete power-law MLE (\\texttt{fpower}).",
    "figrlin": "Diameter $R_n$ of linear bridges against $n-1$ with the log-log fit "
    "(\\texttt{nudef}).",
    "figrall": "Diameter $R_n$ of all bridges against $n$; fit to $n>5$ (open symbols are "
    "not fitted).",
    "fig8": "Base extension $b$ of linear bridges: densities conditional on $n=2,4,6$ and "
    "overall (top); log density of $b/\\langle b\\rangle$ with the exponential-tail fit "
    "(bottom).",
    "figgauss": "Distribution of $\\Theta$ for linear bridges of size $n=4$ with the "
    "$\\sin\\Theta$ Jacobian divided out, and the half-Gaussian of the fitted $\\sigma^2$.",
    "figvar": "$\\langle\\Theta^2\\rangle(n)$ (sin-corrected half-Gaussian $\\sigma^2$ per $n$) "
    "for every $\\Phi$ with the common fit of \\texttt{Thvar} (stationary term and full "
    "form) and the paper's curve.",
    "figzed": "Beyond the paper: vertical and horizontal extents of linear bridges against "
    "$n-1$, testing $Z_n\\sim n^{1/2}$ (\\texttt{zed}) against $n^{0.66}$.",
    "figphi": "Beyond the paper: $p$, $\\sigma_{\\rm eq}^2$ and $a$ per volume fraction.",
    "fignonlin": "Beyond the paper: mean, variance and third central moment of $\\Theta(n)$ "
    "with the nonlinear model ($b\\neq0$, exact moments) and the linear one ($b=0$).",
    "figazimuth": "Deviation from flat of the azimuth of the main axis per 5-degree bin, with "
    "the counting noise and the paper's 2\\,\\% band.",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="paper", help="output folder (default paper/)")
    parser.add_argument(
        "--preset", choices=("smoke", "quick", "paper"), default="quick", help="size of the job"
    )
    parser.add_argument(
        "--results",
        default=None,
        metavar="DIR",
        help="use the outputs of a finished `bridgestat reproduce` in DIR instead of running",
    )
    parser.add_argument(
        "--from",
        dest="runs",
        nargs="+",
        metavar="RUN",
        default=None,
        help="analyse these stored run files instead of simulating",
    )
    parser.add_argument(
        "--runs-dir", default=None, help="where new runs go (default out/paper-runs-PRESET)"
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--bootstrap", type=int, default=None, metavar="B")
    parser.add_argument("--calibration", default=None)
    parser.add_argument("--force", action="store_true", help="replace existing outputs")
    parser.add_argument("--no-progress", action="store_true")


def reproduction_tex(meta: dict[str, Any], figures: list[str]) -> str:
    """The LaTeX report: what was computed, the table (results.tex) and the figures."""
    from validation.report import tex_escape

    reduced = meta.get("reduced_statistics")
    items = []
    for k, label in (
        ("preset", "preset"),
        ("description", "data set"),
        ("n_spheres", "spheres per packing (base included)"),
        ("configs_per_phi", "configurations per $\\Phi$"),
        ("seed", "master seed"),
        ("n_boot", "bootstrap replicates over configurations"),
        ("amplitudes", "shaking amplitude per target $\\Phi$"),
        ("calibration", "calibration table"),
        ("created", "created (UTC)"),
    ):
        if meta.get(k) is not None:
            items.append(f"  \\item {label}: {tex_escape(str(meta[k]))}")
    figs = "\n".join(
        "\\begin{figure}[htbp]\\centering\n"
        f"\\includegraphics[width=0.8\\linewidth]{{{f}.pdf}}\n"
        f"\\caption{{{CAPTIONS.get(f, f)}}}\\label{{{f}}}\n\\end{{figure}}\n"
        for f in figures
    )
    warn = (
        "\\noindent\\textbf{Reduced statistics.} These numbers come from a reduced data set "
        "(see below); their uncertainties are large and some fits are under-powered.\n\n"
        if reduced
        else ""
    )
    return f"""\\documentclass[11pt]{{article}}
\\usepackage[margin=2cm]{{geometry}}
\\usepackage{{graphicx}}
\\title{{Reproduction of Mehta, Barker \\& Luck (2004),\\\\
``Cooperativity in sandpiles: statistics of bridge geometries''}}
\\author{{bridgestat}}
\\date{{{tex_escape(str(meta.get("created", "")))}}}
\\begin{{document}}
\\maketitle
{warn}\\section*{{What was computed}}
Steady-state packings of monodisperse hard spheres on a rough base were generated by the
restructuring simulator (dilation, Monte Carlo compression in gravity, collective drop and
roll) at two volume fractions; the volume fraction is \\emph{{calibrated}} through the shaking
amplitude, everything else is measured. In every stored configuration the bridges (clusters
of mutually stabilised spheres) were identified from the supporting triplets, classified as
linear ($n_b=n+2$) or complex, and measured (orientation $\\Theta$ and azimuth of the main
axis, base extension, end-to-end distance, vertical and horizontal extents). All estimates
carry bootstrap standard errors over configurations (configurations resampled with
replacement, stratified by volume fraction); $n_\\sigma$ compares ours with the paper's
number. $\\langle\\Theta^2\\rangle$ at size $n$ is the $\\sigma^2$ of the half-Gaussian after
dividing out $\\sin\\Theta$ and is fitted with \\texttt{{Thvar}} at $s=n-1$.
\\begin{{itemize}}
{chr(10).join(items)}
\\end{{itemize}}
Table~\\ref{{tab:results}} lists every number of the paper beside ours.
\\input{{results.tex}}
\\clearpage
{figs}
\\end{{document}}
"""


def _existing(out: Path) -> list[Path]:
    from validation.reproduce import existing_outputs

    extra = [out / n for n in ("reproduction.tex", "reproduction.pdf") if (out / n).exists()]
    return existing_outputs(out) + extra


def run(args: argparse.Namespace) -> int:
    import json

    from validation import figures as vfig
    from validation.reproduce import OUTPUT_FILES, reproduce

    out = Path(args.out)
    old = _existing(out)
    if old and not args.force:
        print(
            f"bridgestat paper: {out} already holds outputs ({', '.join(p.name for p in old[:4])}"
            "...): pass --force to replace them, or choose another --out",
            file=sys.stderr,
        )
        return 2
    out.mkdir(parents=True, exist_ok=True)
    try:
        if args.results:
            src = Path(args.results)
            if not (src / "results.json").exists():
                print(
                    f"bridgestat paper: {src}/results.json not found (run reproduce first)",
                    file=sys.stderr,
                )
                return 2
            names = list(OUTPUT_FILES) + [
                f"{lab}.{fmt}" for lab in vfig.FIGURES for fmt in vfig.FORMATS
            ]
            for n in names:
                if (src / n).exists() and (src / n).resolve() != (out / n).resolve():
                    shutil.copy2(src / n, out / n)
        else:
            reproduce(
                out,
                preset=args.preset,
                runs=args.runs,
                runs_dir=args.runs_dir or f"out/paper-runs-{args.preset}",
                seed=args.seed,
                n_boot=args.bootstrap,
                calibration=args.calibration,
                force=True,  # refusal was decided above for the whole folder
                progress=not args.no_progress,
            )
    except (FileExistsError, FileNotFoundError, ValueError, RuntimeError) as exc:
        print(f"bridgestat paper: {exc}", file=sys.stderr)
        return 2
    meta = json.loads((out / "results.json").read_text()).get("meta", {})
    figs = [lab for lab in vfig.FIGURES if (out / f"{lab}.pdf").exists()]
    tex = out / "reproduction.tex"
    tex.write_text(reproduction_tex(meta, figs))
    print(f"wrote {tex} ({len(figs)} figures, table results.tex)")
    pdflatex = shutil.which("pdflatex")
    if pdflatex is None:
        print("pdflatex not found: skipping reproduction.pdf (install TeX Live to build it)")
        return 0
    for _ in range(2):  # twice, for the references
        proc = subprocess.run(
            [pdflatex, "-interaction=nonstopmode", "-halt-on-error", tex.name],
            cwd=out,
            capture_output=True,
            text=True,
        )
        if proc.returncode != 0:
            print(f"bridgestat paper: pdflatex failed:\n{proc.stdout[-2000:]}", file=sys.stderr)
            return 1
    print(f"wrote {out / 'reproduction.pdf'}")
    return 0
