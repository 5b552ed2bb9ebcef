"""Output of `bridgestat sde`: checking the output paths, writing the ensemble file, the plot.

The ensemble itself is `theory.ensemble_statistics` (moments, histograms, samples
accumulated chunk by chunk); this module turns its `EnsembleSummary` into the file
(.h5 / .hdf5 / .npz: keys `s`, `Theta`, `hist_edges`, `hist_counts`, `hist_outside`,
`n_paths`, `ensemble_{mean,mean_se,var,var_se,m3,m3_se}`, `exact_{mean,var,m3}`, and the
parameters and engine settings as attributes / `attr_*` entries) and the figure
FILE-stem.png / .pdf of the predicted distributions of Theta(s).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["SUFFIXES", "OutputError", "check_outputs", "plot_ensemble", "write_ensemble"]

SUFFIXES = (".h5", ".hdf5", ".npz")


class OutputError(ValueError):
    """An output of `bridgestat sde` that cannot be written (named, before any work)."""


def check_outputs(out: Path, *, plot: bool, force: bool) -> list[Path]:
    """Every file `bridgestat sde` would write, checked before any work.

    Refuses (`OutputError`) a bad suffix, then each target with the shared check of
    `validation.outputs.check_output_file` (missing parent, a parent that is a file, a
    folder that cannot be written -- probed, so /proc and read-only mounts are caught
    even for root --, a target that is a folder), and an existing file without `force`.
    Creates nothing.
    """
    from .outputs import OutputPathError, check_output_file

    if out.suffix not in SUFFIXES:
        raise OutputError(f"--out {out}: the suffix must be .h5, .hdf5 or .npz")
    targets = [out] + ([out.with_suffix(".png"), out.with_suffix(".pdf")] if plot else [])
    try:
        for t in targets:
            check_output_file(t)
    except OutputPathError as exc:
        raise OutputError(str(exc)) from None
    existing = [str(t) for t in targets if t.exists()]
    if existing and not force:
        raise OutputError(f"refusing to overwrite {', '.join(existing)} (use --force)")
    return targets


def write_ensemble(out: Path, summary: Any, attrs: dict[str, Any], *, max_samples: int) -> None:
    """Write the ensemble file (atomically: a temporary file renamed over `out`)."""
    n_keep = min(max_samples, summary.samples.shape[0])
    payload = {
        "s": summary.s,
        "Theta": summary.samples[:n_keep],
        "hist_edges": summary.hist_edges,
        "hist_counts": summary.hist_counts,
        "hist_outside": summary.hist_outside,
        "n_paths": np.int64(summary.n_paths),
        **{f"ensemble_{k}": v for k, v in summary.moments.as_dict().items()},
        **{f"exact_{k}": v for k, v in summary.exact.as_dict().items()},
    }
    tmp = out.with_name(f".{out.stem}.tmp-{os.getpid()}{out.suffix}")
    try:
        if out.suffix == ".npz":
            np.savez(tmp, **payload, **{f"attr_{k}": np.asarray(v) for k, v in attrs.items()})
        else:
            import h5py

            with h5py.File(tmp, "w") as f:
                for k, v in payload.items():
                    f.create_dataset(k, data=v)
                for k, v in attrs.items():
                    f.attrs[k] = v
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()


def plot_ensemble(out: Path, params: Any, summary: Any) -> None:
    """FILE-stem.png / .pdf: histograms of Theta(s) with the exact Gaussian (b = 0) or a
    kernel density estimate of the kept samples and the Gaussian with the exact mean and
    variance (b != 0)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from theory import predicted_theta_distributions

    s = summary.s
    dists = predicted_theta_distributions(params, s, samples=summary.samples)
    edges, counts = summary.hist_edges, summary.hist_counts
    ncol = min(len(s), 4)
    nrow = math.ceil(len(s) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 3.0 * nrow), squeeze=False)
    n = summary.n_paths
    for k, ax in enumerate(axes.ravel()):
        if k >= len(s):
            ax.set_visible(False)
            continue
        w = np.diff(edges[k])
        centres = 0.5 * (edges[k][1:] + edges[k][:-1])
        ax.step(centres, counts[k] / (n * w), where="mid", color="0.4", lw=1, label="ensemble")
        x = np.linspace(edges[k][0], edges[k][-1], 400)
        d = dists[k]
        gauss = np.exp(-0.5 * (x - d.mean) ** 2 / d.var) / math.sqrt(2 * math.pi * d.var)
        if d.gaussian:
            ax.plot(x, gauss, "C0", label="exact Gaussian (Thvar)")
        else:
            ax.plot(x, d.pdf(x), "C1", label="KDE")
            ax.plot(x, gauss, "C0--", lw=1, label="Gaussian, exact mean/var")
            ax.text(
                0.02,
                0.97,
                f"mean {d.mean:.3g}\nvar {d.var:.3g}\nskew {d.skewness:.3g}",
                transform=ax.transAxes,
                va="top",
                fontsize=7,
            )
        ax.set_title(f"s = {s[k]:g}", fontsize=9)
        ax.set_xlabel(r"$\Theta$ (rad)")
        if k == 0:
            ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(
        f"Theta(s): a={params.a:g}, b={params.b:g}, c={params.c:g}, "
        f"D1={params.delta1:.3g}, D2={params.delta2:.3g}, n={n}",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=120)
    fig.savefig(out.with_suffix(".pdf"))
    plt.close(fig)
