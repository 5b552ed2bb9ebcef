"""Speed of one restructuring cycle of another revision of the simulator against this
one, on the same host: the speed-up of the code, free of the host's speed.

`bench_sim.py` gives each cycle as a ratio to a numpy baseline measured in the same
process, which removes most of a host's speed but not all of it: the baseline is bound by
memory bandwidth, a cycle by the latency of its kernels, and hosts differ in the two. To
say how much faster the code has become (for example against the code of the day a
speed target was set), both codes run here: the ``sim`` package of revision ``--rev``
(exported with ``git archive`` into a temporary folder) and the ``sim`` of this working
tree (or of revision ``--new``). Each runs in processes of its own, alternated (old, new,
then new, old, and so on, so that a drift of the host's load weighs on both alike). A
process deposits N spheres (cell side ``10 sqrt(N / 2200)``, seed 0), runs one untimed
cycle (numba's compilation, or its cache), then ``--cycles`` cycles of its revision's
default `RestructureParams`, each timed right after a baseline pass
(`sim_baseline.baseline`, best of 3). A pair's speed-up is the median ratio (cycle /
baseline) of the old code's process over that of the new code's; the summary gives the
median and range over the pairs, and each side's median ratio. It gives the same in
seconds too (the median cycle time of the old code's process over the new code's), which
the baseline's own noise does not enter: on a shared host the two can differ by 10 %.

The revision must have ``sim.deposit(n, lx=, ly=, seed=)``, ``sim.RestructureParams()``
and ``sim.restructure(p, params, seed=[s, c], return_info=True)`` (every revision since
2026-12-13). The two codes may draw different random streams (the MC's stream changed on
2026-12-16): their cycles are then the same chain in law, not the same numbers.

Run: ``python benchmarks/bench_versions.py --rev 89da006 [--new REV] [--n 2200]
[--pairs 4] [--cycles 6] [--json PATH]`` (89da006: the code of 2026-12-13, on which the
simulator's speed targets were set).
"""

from __future__ import annotations

import argparse
import io
import json
import math
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

from sim_baseline import baseline

REPO = Path(__file__).resolve().parents[1]


class RevisionError(RuntimeError):
    """A revision that cannot be exported or lacks the simulator's package."""


def export_sim(rev: str, dest: Path, repo: Path = REPO) -> Path:
    """The ``sim`` package of revision ``rev`` of ``repo``, written under ``dest``
    (``dest/sim``); returns ``dest``, the folder to put first on ``sys.path``."""
    if not rev or rev.startswith("-"):
        raise RevisionError(f"bench_versions: {rev!r} is not a revision (empty, or an option)")
    try:
        out = subprocess.run(
            ["git", "-C", str(repo), "archive", "--format=tar", rev, "sim"],
            capture_output=True,
            check=False,
        )
    except FileNotFoundError as exc:
        raise RevisionError(
            f"bench_versions: cannot export revision {rev!r}: git is not installed"
        ) from exc
    if out.returncode != 0:
        why = out.stderr.decode(errors="replace").strip().splitlines()
        raise RevisionError(
            f"bench_versions: cannot export sim/ of revision {rev!r} of {repo}: "
            + (why[-1] if why else f"git archive exited with {out.returncode}")
        )
    with tarfile.open(fileobj=io.BytesIO(out.stdout)) as tar:
        tar.extractall(dest, filter="data")
    if not (dest / "sim" / "__init__.py").is_file():
        raise RevisionError(f"bench_versions: revision {rev!r} has no sim/__init__.py")
    return dest


def schedule(pairs: int) -> list[tuple[str, str]]:
    """The order of the two codes' processes, pair by pair: old first in even pairs,
    new first in odd ones."""
    return [("old", "new") if k % 2 == 0 else ("new", "old") for k in range(pairs)]


def speedups(old: list[list[float]], new: list[list[float]]) -> dict:
    """Per pair, the median of the old code's process's values (cycle / baseline ratios,
    or seconds) over the median of the new code's (> 1: the new code is faster); their
    median and range, and each side's median over all its cycles."""
    if len(old) != len(new) or not old:
        raise ValueError("speedups: one list of ratios per pair and side, at least one pair")
    per_pair = [statistics.median(o) / statistics.median(n) for o, n in zip(old, new, strict=True)]
    return {
        "per_pair": per_pair,
        "median": statistics.median(per_pair),
        "min": min(per_pair),
        "max": max(per_pair),
        "old": statistics.median([r for o in old for r in o]),
        "new": statistics.median([r for n in new for r in n]),
    }


def child(root: Path, n: int, cycles: int) -> dict:
    """One process's measurement with the ``sim`` found under ``root``."""
    sys.path.insert(0, str(root))
    import sim

    where = Path(sim.__file__).resolve()
    if root.resolve() not in where.parents:
        raise RevisionError(f"bench_versions: imported sim from {where}, not from {root}")
    side = 10.0 * math.sqrt(n / 2200.0)
    params = sim.RestructureParams()
    p = sim.deposit(n, lx=side, ly=side, seed=0)
    p = sim.restructure(p, params, seed=[0, 0])
    ratios, seconds, bases = [], [], []
    for c in range(cycles):
        b, _cpu = baseline(repeats=3)
        t0 = time.perf_counter()
        p, _info = sim.restructure(p, params, seed=[0, c + 1], return_info=True)
        t = time.perf_counter() - t0
        ratios.append(t / b)
        seconds.append(t)
        bases.append(b)
    return {"sim": str(where), "ratios": ratios, "seconds": seconds, "baselines": bases}


def _run_child(root: Path, n: int, cycles: int) -> dict:
    out = subprocess.run(
        [sys.executable, __file__, "--child", str(root), "--n", str(n), "--cycles", str(cycles)],
        capture_output=True,
        text=True,
        check=False,
    )
    if out.returncode != 0:
        raise RevisionError(
            f"bench_versions: the process for {root} failed:\n{out.stderr.strip()[-2000:]}"
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _at_least(lo: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {value}")
        return value

    return parse


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", help="the old revision (a commit, tag or branch of this repository)")
    ap.add_argument(
        "--new", default=None, help="the new revision (default: this working tree's sim)"
    )
    ap.add_argument(
        "--n",
        type=_at_least(250),
        default=2200,
        help="mobile spheres (>= 250: a cell side >= 3.37 d)",
    )
    ap.add_argument("--pairs", type=_at_least(1), default=4, help="pairs of processes")
    ap.add_argument("--cycles", type=_at_least(1), default=6, help="timed cycles a process")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    ap.add_argument("--child", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        print(json.dumps(child(args.child, args.n, args.cycles)))
        return
    if not args.rev:
        ap.error("--rev is required (the old revision)")
    if args.json is not None and args.json.exists():
        ap.error(f"--json: {args.json} exists; it is not overwritten")
    if args.json is not None and not args.json.parent.is_dir():
        ap.error(f"--json: the folder {args.json.parent} does not exist")
    with tempfile.TemporaryDirectory(prefix="bench_versions_") as tmp:
        try:
            roots = {"old": export_sim(args.rev, Path(tmp) / "old")}
            roots["new"] = REPO if args.new is None else export_sim(args.new, Path(tmp) / "new")
        except RevisionError as exc:
            ap.exit(2, f"{exc}\n")
        names = {"old": args.rev, "new": args.new or "working tree"}
        ratios: dict[str, list[list[float]]] = {"old": [], "new": []}
        seconds: dict[str, list[list[float]]] = {"old": [], "new": []}
        runs = []
        for k, order in enumerate(schedule(args.pairs)):
            for side in order:
                r = _run_child(roots[side], args.n, args.cycles)
                ratios[side].append(r["ratios"])
                seconds[side].append(r["seconds"])
                runs.append({"pair": k, "side": side, **r})
                print(
                    f"pair {k + 1}/{args.pairs} {side} ({names[side]}): cycle / baseline "
                    f"median {statistics.median(r['ratios']):.3f} "
                    f"({min(r['ratios']):.3f}-{max(r['ratios']):.3f}); cycle median "
                    f"{statistics.median(r['seconds']):.3f} s, baseline median "
                    f"{statistics.median(r['baselines']):.3f} s",
                    flush=True,
                )
    s = speedups(ratios["old"], ratios["new"])
    t = speedups(seconds["old"], seconds["new"])
    print(
        f"N = {args.n}: {names['new']} against {names['old']}, over {args.pairs} pairs: "
        f"speed-up {s['median']:.2f} x median ({s['min']:.2f}-{s['max']:.2f}) in cycle / "
        f"baseline, {s['old']:.3f} -> {s['new']:.3f}; {t['median']:.2f} x "
        f"({t['min']:.2f}-{t['max']:.2f}) in seconds, {t['old']:.3f} s -> {t['new']:.3f} s"
    )
    if args.json is not None:
        out = {"n": args.n, "names": names, "ratio": s, "seconds": t, "runs": runs}
        args.json.write_text(json.dumps(out))


if __name__ == "__main__":
    main()
