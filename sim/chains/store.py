"""The run store: one HDF5 file per chain, appended and flushed configuration by
configuration, resumable after a kill with nothing lost or duplicated.

Layout of a run file (format ``bridgestat.run``, version 1)::

    /                      attrs: format, format_version, created,
                                  spec (JSON of the chain's ChainSpec.to_dict()),
                                  settings (JSON: the spec's flat ChainSpec.to_settings()),
                                  n, lx, ly, seed (plain copies of settings entries),
                                  params (JSON of RestructureParams.to_dict()),
                                  rng (JSON: the seeding scheme), commit (JSON)
    /configs/000000 ...    one group per stored configuration: the Packing arrays
                           (Packing.write_hdf5_group) + attrs phi, Z, cycle, n_unstable,
                           cycle_seed
    /series/phi, Z, n_unstable, wall_s
                           one entry per cycle (index 0 = the initial deposit)
    /state/a, /state/b     two checkpoint slots holding the chain's current packing

**Commit protocol.** All progress is recorded by a single JSON attribute, ``commit``
(``n_cycles``, ``n_configs``, the active state slot and its cycle, the chain's phase and
its decisions: warm-up length, measured autocorrelation time, spacing, next sample).
Each cycle writes, in this order: its series entries (beyond the committed length),
the new configuration group (if the cycle is sampled), the packing into the *inactive*
state slot (datasets of fixed shape, overwritten in place: raw data only, the file
never grows), then the new ``commit`` attribute, then ``flush``. A kill before the
commit leaves the previous commit valid: series entries beyond ``n_cycles`` are
ignored, configuration groups beyond ``n_configs`` are deleted when the file is opened
again, and the active slot was not touched. The chain is then resumed from the state
slot: because cycle ``k`` draws its randomness from ``SeedSequence([seed, 0, k])``
only (see `cycle_seed`), the resumed chain is identical, bit for bit, to an
uninterrupted one.

**Integrity.** Every stored configuration and every checkpoint slot carries the SHA-256
of its arrays (names, dtypes, shapes and bytes) and of its attributes (``sha256``
attribute), and the commit record carries the SHA-256 of the committed per-cycle series
(``series_sha256``) and of the file's header attributes (``header_sha256``: settings,
params, spec, rng). `load_run`, ``run[k]`` and a resume (`RunWriter.open`) verify them
and refuse a damaged file with `RunFileError` naming what is damaged (which
configuration, the checkpoint slot, the series, the header): a shifted sphere or a
flipped bit is never used. Files written before the checksums existed (no root
attribute ``integrity``) still load, with ``Run.verified = False``.

HDF5 itself is not journaled: a kill *inside* a metadata write (a few milliseconds per
cycle, against the seconds a cycle takes) can in principle damage the file; such a
file is reported as truncated / unreadable, never silently used. Files are written
with the default (earliest) HDF5 format bounds, which carry no "open for writing"
flag, so a killed writer does not lock the file for readers.
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import hashlib
import json
import os
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, overload

import numpy as np

from ..packing import Packing
from .spec import ChainSpec

FORMAT_NAME = "bridgestat.run"
FORMAT_VERSION = 1

#: Seeding scheme, stored with every run (the "RNG state" needed to resume).
RNG_SCHEME = {
    "generator": "numpy.random.SeedSequence",
    "deposit": "SeedSequence([seed, 1]).generate_state(1, uint64)[0] >> 1",
    "cycle": "SeedSequence([seed, 0, k]).generate_state(1, uint64)[0] >> 1 for cycle k >= 1",
}

_SERIES = {"phi": np.float64, "Z": np.float64, "n_unstable": np.int64, "wall_s": np.float64}
_SERIES_CHUNK = 1024
INTEGRITY = "sha256"  # root attribute of files whose data carry checksums
#: bookkeeping entries of the commit record (not decisions of the chain)
COMMIT_BOOKKEEPING = (
    "n_cycles",
    "n_configs",
    "state_slot",
    "state_cycle",
    "series_sha256",
    "header_sha256",
)
_HEADER_ATTRS = ("settings", "params", "spec", "rng")


class RunFileError(ValueError):
    """A file that is not a bridgestat run, or a truncated / damaged one."""


class RunLockedError(RunFileError):
    """The run file is being written (or moved) by another process."""


def check_run_output(out: str | os.PathLike[str]) -> Path:
    """Check, before any work, that a run file can be written at `out`: the name ends
    in ``.h5`` / ``.hdf5``, the folder exists, is a folder and can be written in, and
    `out` is not a folder. Creates nothing (the probe is an anonymous temporary file)."""
    out = Path(out)
    if out.suffix.lower() not in (".h5", ".hdf5"):
        raise ValueError(f"out = {str(out)!r}: a run file must end in .h5 or .hdf5")
    parent = out.parent
    if not parent.exists():
        raise FileNotFoundError(f"out = {str(out)!r}: directory {parent} does not exist")
    if not parent.is_dir():
        raise ValueError(f"out = {str(out)!r}: {parent} is not a directory")
    if out.is_dir():
        raise ValueError(f"out = {str(out)!r} is a directory, not a run file")
    try:
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as exc:
        raise ValueError(
            f"out = {str(out)!r}: cannot write in directory {parent} ({exc.strerror or exc})"
        ) from None
    return out


def check_output_dir(path: str | os.PathLike[str]) -> Path:
    """Check, before any work, that `path` can be used as an output folder: an existing
    folder that can be written in, or a new one whose parent exists and can be written
    in (it is not created here: a refused or failed command leaves no empty folder)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"output folder {path} exists and is not a directory")
    where = path if path.exists() else path.parent
    if not where.exists():
        raise FileNotFoundError(f"output folder {path}: parent directory {where} does not exist")
    if not where.is_dir():
        raise ValueError(f"output folder {path}: {where} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=where):
            pass
    except OSError as exc:
        raise ValueError(
            f"output folder {path}: cannot write in {where} ({exc.strerror or exc})"
        ) from None
    return path


def lock_path(path: str | os.PathLike[str]) -> Path:
    """The lock file of run file `path`: ``<name>.lock`` beside it."""
    path = Path(path)
    return path.with_name(path.name + ".lock")


@contextlib.contextmanager
def run_lock(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Hold the exclusive lock of run file `path` (``fcntl.flock`` on `lock_path`,
    which holds the holder's pid) for the duration of the ``with`` block.

    A chain holds it while it writes its run file, and `--force` takes it before it
    moves a file aside, so a file that another process is writing is never moved or
    written twice: `RunLockedError` naming the holder. The lock file is removed on
    release (a killed holder leaves it behind, unlocked: the kernel drops the lock
    with the process, and the next holder takes it over)."""
    lock = lock_path(path)
    fd = -1
    for _ in range(100):
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                holder = os.read(fd, 32).decode(errors="replace").strip() or "?"
            finally:
                os.close(fd)
            raise RunLockedError(
                f"{path} is in use by another process (pid {holder} holds its lock "
                f"{lock}); wait for it to finish or stop it first"
            ) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False  # removed by the previous holder after we opened it
        if same:
            break
        os.close(fd)
        fd = -1
    if fd < 0:  # pragma: no cover - 100 lost races in a row
        raise RunLockedError(f"{path}: cannot take its lock {lock}")
    try:
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        yield lock
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(lock)
        os.close(fd)


_CONCURRENT_READ_TRIES = 5


def writer_pid(path: str | os.PathLike[str]) -> str | None:
    """The pid recorded in the lock of run file `path` while another process holds that
    lock (a chain writing the file), else None. Takes no lock and creates nothing."""
    lock = lock_path(path)
    try:
        fd = os.open(lock, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return os.read(fd, 32).decode(errors="replace").strip() or "?"
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _seed_int(entropy: list[int]) -> int:
    return int(np.random.SeedSequence(entropy).generate_state(1, dtype=np.uint64)[0] >> 1)


def deposit_seed(seed: int) -> int:
    """Seed of the initial deposit of the chain with master seed `seed` (fits int64)."""
    return _seed_int([int(seed), 1])


def cycle_seed(seed: int, k: int) -> int:
    """Seed of restructuring cycle ``k >= 1`` of the chain with master seed `seed`.

    Depends on ``(seed, k)`` only, so a chain resumed at any cycle repeats exactly what
    an uninterrupted chain does."""
    return _seed_int([int(seed), 0, int(k)])


def _config_name(k: int) -> str:
    return f"{k:06d}"


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def _open_h5(path: Path, mode: str) -> Any:
    import h5py

    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        # readers take no lock, so a run can be inspected while its chain is writing it
        # (best effort: the reader sees the state at the writer's last flush)
        lock = False if mode == "r" else None
        return h5py.File(path, mode, libver="earliest", locking=lock)
    except OSError as exc:
        msg = str(exc)
        if not _looks_like_hdf5(path):
            raise RunFileError(f"{path}: not a bridgestat run (not an HDF5 file)") from None
        if "truncat" in msg.lower() or "eof" in msg.lower():
            raise RunFileError(f"{path}: truncated: the HDF5 file is cut short ({msg})") from None
        raise RunFileError(f"{path}: cannot open the run file ({msg})") from None


def _looks_like_hdf5(path: Path) -> bool:
    # The HDF5 signature sits at offset 0, 512, 1024, ... (user block).
    sig = b"\x89HDF\r\n\x1a\n"
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            off = 0
            while off + 8 <= size:
                fh.seek(off)
                if fh.read(8) == sig:
                    return True
                off = 512 if off == 0 else 2 * off
    except OSError:
        return False
    return False


def _check_format(fh: Any, path: Path) -> None:
    fmt = fh.attrs.get("format")
    if isinstance(fmt, bytes):
        fmt = fmt.decode()
    if fmt != FORMAT_NAME:
        raise RunFileError(
            f"{path}: not a bridgestat run (format attribute {fmt!r}, expected {FORMAT_NAME!r})"
        )
    ver = int(fh.attrs.get("format_version", -1))
    if ver != FORMAT_VERSION:
        raise RunFileError(
            f"{path}: unsupported bridgestat run format version {ver} (this code reads "
            f"{FORMAT_VERSION})"
        )
    if "commit" not in fh.attrs:
        raise RunFileError(f"{path}: truncated: no commit record (killed while being created)")


def _json_attr(fh: Any, name: str, path: Path) -> Any:
    raw = fh.attrs.get(name)
    if raw is None:
        raise RunFileError(f"{path}: truncated: attribute {name!r} missing")
    if isinstance(raw, bytes):
        raw = raw.decode()
    try:
        return json.loads(str(raw))
    except json.JSONDecodeError as exc:
        raise RunFileError(f"{path}: damaged attribute {name!r} ({exc})") from None


def _spec_of(
    path: Path, record: Any, settings: Mapping[str, Any], params: Mapping[str, Any]
) -> ChainSpec | None:
    if record is not None:
        try:
            return ChainSpec.from_dict(record)
        except (ValueError, TypeError, KeyError) as exc:
            raise RunFileError(f"{path}: damaged attribute 'spec' ({exc})") from None
    try:
        return ChainSpec.from_settings(settings, params)
    except (ValueError, TypeError, KeyError):
        return None


def move_aside(path: Path) -> Path:
    """Rename `path` to ``<stem>.old-<UTC time>[-k]<suffix>`` (a free name) and return
    the new path: nothing stored is ever deleted or overwritten."""
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%S")
    for k in range(1000):
        suffix = f".old-{stamp}" + (f"-{k}" if k else "")
        new = path.with_name(path.stem + suffix + path.suffix)
        if not new.exists():
            os.rename(path, new)
            return new
    raise FileExistsError(f"cannot find a free name to move {path} aside")


def array_digest(arrays: Mapping[str, Any], meta: Mapping[str, Any]) -> str:
    """SHA-256 of named arrays (name, dtype, shape and bytes, in name order) and of the
    JSON of `meta`: the checksum of a stored configuration or checkpoint."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    h.update(json.dumps(dict(meta), sort_keys=True).encode())
    return h.hexdigest()


def _series_rows(series: Mapping[str, np.ndarray]) -> bytes:
    """The per-cycle series as bytes, cycle by cycle (the running checksum's input)."""
    cols = [np.ascontiguousarray(series[k], dtype=dt).view(np.uint64) for k, dt in _SERIES.items()]
    return np.column_stack(cols).tobytes() if cols[0].size else b""


def _header_digest(fh: Any) -> str:
    h = hashlib.sha256()
    for name in _HEADER_ATTRS:
        raw = fh.attrs.get(name)
        if isinstance(raw, bytes):
            raw = raw.decode()
        h.update(f"{name}|{'' if raw is None else raw}|".encode())
    return h.hexdigest()


def _config_meta(attrs: Any) -> dict[str, Any]:
    return {
        "phi": float(attrs["phi"]),
        "Z": float(attrs["Z"]),
        "n_unstable": int(attrs["n_unstable"]),
        "cycle": int(attrs["cycle"]),
        "cycle_seed": str(attrs["cycle_seed"]),
    }


def _stored(attrs: Any, key: str) -> str | None:
    v = attrs.get(key)
    return v.decode() if isinstance(v, bytes) else (None if v is None else str(v))


@contextlib.contextmanager
def _reading(path: Path, what: str) -> Iterator[None]:
    """Map what HDF5 (or a damaged value) raises while reading `what` to `RunFileError`."""
    try:
        yield
    except RunFileError:
        raise
    except (OSError, KeyError, RuntimeError, ValueError, TypeError) as exc:
        raise RunFileError(
            f"{path}: damaged: cannot read {what} ({type(exc).__name__}: {exc})"
        ) from None


def _read_config(fh: Any, k: int, path: Path, *, verify: bool) -> Packing:
    """Configuration `k`, checked against its checksum when `verify`."""
    name = _config_name(k)
    with _reading(path, f"configuration {k} (/configs/{name})"):
        if name not in fh["configs"]:
            raise RunFileError(f"{path}: truncated: committed configuration {k} missing")
        grp = fh["configs"][name]
        arrays = {key: grp[key][()] for key in grp.keys()}
        if verify:
            want = _stored(grp.attrs, "sha256")
            if want is None:
                raise RunFileError(
                    f"{path}: damaged: configuration {k} (/configs/{name}) has no checksum"
                )
            if array_digest(arrays, _config_meta(grp.attrs)) != want:
                raise RunFileError(
                    f"{path}: damaged: configuration {k} (/configs/{name}) does not match "
                    "its checksum (edited or corrupted); it is not used"
                )
        return Packing.from_arrays(arrays)


def _read_slot(fh: Any, slot: str, cycle: int, path: Path, *, verify: bool) -> Packing:
    """The checkpoint in state slot `slot` (committed at `cycle`), checked when `verify`."""
    with _reading(path, f"the checkpoint (state slot {slot!r}, /state/{slot})"):
        grp = fh["state"][slot]
        arrays = {key: grp[key][()] for key in grp.keys()}
        cyc = int(grp.attrs["cycle"])
        if cyc != int(cycle):
            raise RunFileError(
                f"{path}: damaged: state slot holds cycle {cyc}, commit says {cycle}"
            )
        if verify:
            want = _stored(grp.attrs, "sha256")
            if want is None or array_digest(arrays, {"cycle": cyc}) != want:
                raise RunFileError(
                    f"{path}: damaged: the checkpoint (state slot {slot!r}, cycle {cyc}) does "
                    "not match its checksum (edited or corrupted); the run cannot be "
                    "continued from it"
                )
        return Packing.from_arrays(arrays)


def _verify_header_and_series(
    fh: Any, commit: Mapping[str, Any], series: Mapping[str, np.ndarray], path: Path
) -> None:
    if commit.get("header_sha256") != _header_digest(fh):
        raise RunFileError(
            f"{path}: damaged: the header attributes (settings, params, spec, rng) do not "
            "match the committed checksum"
        )
    if commit.get("series_sha256") != hashlib.sha256(_series_rows(series)).hexdigest():
        raise RunFileError(
            f"{path}: damaged: the per-cycle series (/series) do not match the committed checksum"
        )


def _write_slot(group: Any, packing: Packing, cycle: int, cache: dict[str, Any]) -> None:
    """Write `packing` into a state slot, in place when the datasets already exist
    (`cache` holds the slot's open dataset handles: h5py lookups are slow)."""
    for name, arr in packing.to_arrays().items():
        ds = cache.get(name)
        if ds is None and name in group:
            ds = group[name]
        if ds is not None and ds.shape == arr.shape and ds.dtype == arr.dtype:
            ds.write_direct(np.ascontiguousarray(arr))
        else:
            if name in group:
                del group[name]
            ds = group.create_dataset(name, data=arr)  # contiguous: in-place overwrites later
        cache[name] = ds
    group.attrs["cycle"] = int(cycle)
    group.attrs["sha256"] = array_digest(packing.to_arrays(), {"cycle": int(cycle)})


class RunWriter:
    """Appends cycles and configurations to a run file (see the module docstring).

    Use `RunWriter.create` for a new file and `RunWriter.open` to resume one; the
    chain driver (`sim.chains.chain.run_chain`) is the only intended caller.
    """

    def __init__(self, path: Path, fh: Any, commit: dict[str, Any]) -> None:
        self.path = path
        self._fh = fh
        self.commit = dict(commit)
        self.settings: dict[str, Any] = _json_attr(fh, "settings", path)
        self.params: dict[str, Any] = _json_attr(fh, "params", path)
        self._spec_record = _json_attr(fh, "spec", path) if "spec" in fh.attrs else None
        self._cache: dict[str, dict[str, Any]] = {"a": {}, "b": {}, "series": {}}
        self.checksums = _stored(fh.attrs, "integrity") == INTEGRITY
        self._header = _header_digest(fh)
        self._series_hash = hashlib.sha256()

    # ------------------------------------------------------------------ creation
    @classmethod
    def create(
        cls,
        path: str | os.PathLike[str],
        *,
        settings: Mapping[str, Any],
        params: Mapping[str, Any],
        initial: Packing,
        observables: Mapping[str, float],
        commit: Mapping[str, Any],
        spec: Mapping[str, Any] | None = None,
    ) -> RunWriter:
        """Create a new run file holding the initial deposit as cycle 0 (`spec`: the
        chain's ``ChainSpec.to_dict()``, stored whole).

        Refuses to touch an existing file (`FileExistsError`)."""
        import h5py

        path = Path(path)
        if path.exists():
            raise FileExistsError(f"{path} exists; a run file is never overwritten")
        fh = h5py.File(path, "x", libver="earliest")
        try:
            fh.attrs["format"] = FORMAT_NAME
            fh.attrs["format_version"] = FORMAT_VERSION
            fh.attrs["created"] = _now()
            fh.attrs["settings"] = json.dumps(dict(settings), sort_keys=True)
            fh.attrs["params"] = json.dumps(dict(params), sort_keys=True)
            fh.attrs["rng"] = json.dumps(RNG_SCHEME, sort_keys=True)
            fh.attrs["integrity"] = INTEGRITY
            if spec is not None:
                fh.attrs["spec"] = json.dumps(dict(spec), sort_keys=True)
            for key in ("n", "lx", "ly", "seed"):  # plain copies for h5ls / h5dump readers
                if key in settings:
                    fh.attrs[key] = settings[key]
            fh.create_group("configs")
            ser = fh.create_group("series")
            for name, dt in _SERIES.items():
                ser.create_dataset(
                    name, shape=(_SERIES_CHUNK,), maxshape=(None,), dtype=dt, chunks=True
                )
            st = fh.create_group("state")
            st.create_group("a")
            st.create_group("b")
            self = cls.__new__(cls)
            self.path, self._fh = path, fh
            self.settings, self.params = dict(settings), dict(params)
            self._spec_record = None if spec is None else json.loads(json.dumps(dict(spec)))
            self._cache = {"a": {}, "b": {}, "series": {}}
            self.checksums = True
            self._header = _header_digest(fh)
            self._series_hash = hashlib.sha256()
            self.commit = {"n_cycles": 0, "n_configs": 0, "state_slot": "b", "state_cycle": -1}
            self._put_series(0, observables)
            _write_slot(st["a"], initial, 0, self._cache["a"])
            new = dict(commit)
            new.update(n_cycles=1, n_configs=0, state_slot="a", state_cycle=0)
            self._commit(new)
        except BaseException:
            fh.close()
            raise
        return self

    @classmethod
    def open(cls, path: str | os.PathLike[str]) -> RunWriter:
        """Open an existing run for appending; drops anything written after the last
        commit (a configuration group half-written when the writer was killed)."""
        path = Path(path)
        fh = _open_h5(path, "r+")
        try:
            with _reading(path, "the run file"):
                _check_format(fh, path)
                commit = _json_attr(fh, "commit", path)
                self = cls(path, fh, commit)
                n_cfg = int(commit["n_configs"])
                for name in list(fh["configs"].keys()):
                    if not name.isdigit() or int(name) >= n_cfg:
                        del fh["configs"][name]  # uncommitted leftover of a kill
                for k in range(n_cfg):
                    if _config_name(k) not in fh["configs"]:
                        raise RunFileError(
                            f"{path}: truncated: committed configuration {k} missing"
                        )
                series = self.series()
                if self.checksums:  # verify everything before the chain continues
                    _verify_header_and_series(fh, commit, series, path)
                    for k in range(n_cfg):
                        _read_config(fh, k, path, verify=True)
                    self.state()
                self._series_hash = hashlib.sha256(_series_rows(series))
                fh.flush()
        except BaseException:
            fh.close()
            raise
        return self

    # ------------------------------------------------------------------ state
    def state(self) -> tuple[Packing, int]:
        """The chain's current packing and its cycle (from the active state slot)."""
        cyc = int(self.commit["state_cycle"])
        pk = _read_slot(self._fh, self.commit["state_slot"], cyc, self.path, verify=self.checksums)
        return pk, cyc

    def series(self) -> dict[str, np.ndarray]:
        """The committed per-cycle series (index = cycle)."""
        n = int(self.commit["n_cycles"])
        with _reading(self.path, "the per-cycle series (/series)"):
            if any(self._fh["series"][k].shape[0] < n for k in _SERIES):
                raise RunFileError(f"{self.path}: truncated: series shorter than {n} cycles")
            return {k: self._fh["series"][k][:n] for k in _SERIES}

    def config_cycles(self) -> np.ndarray:
        n = int(self.commit["n_configs"])
        return np.array(
            [int(self._fh["configs"][_config_name(k)].attrs["cycle"]) for k in range(n)],
            dtype=np.int64,
        )

    # ------------------------------------------------------------------ appending
    def _put_series(self, cycle: int, obs: Mapping[str, float]) -> None:
        cache = self._cache["series"]
        for name, dt in _SERIES.items():
            ds = cache.get(name)
            if ds is None:
                ds = cache[name] = self._fh["series"][name]
            if ds.shape[0] <= cycle:
                ds.resize(((cycle // _SERIES_CHUNK + 1) * _SERIES_CHUNK,))
            value = dt(obs.get(name, np.nan if dt is np.float64 else -1))
            ds[cycle] = value
            self._series_hash.update(np.asarray(value).tobytes())  # cycle `cycle`'s row

    def _commit(self, commit: Mapping[str, Any]) -> None:
        new = dict(commit)
        new["series_sha256"] = self._series_hash.hexdigest()
        new["header_sha256"] = self._header
        self._fh.attrs["commit"] = json.dumps(new, sort_keys=True)
        self._fh.flush()
        self.commit = new

    def append_cycle(
        self,
        cycle: int,
        packing: Packing,
        obs: Mapping[str, float],
        *,
        store: bool,
        commit: Mapping[str, Any],
    ) -> None:
        """Record cycle `cycle` (its series entries, the state, and -- if `store` -- a new
        configuration), then commit `commit` (merged with the counters) and flush."""
        if cycle != int(self.commit["state_cycle"]) + 1:
            raise ValueError(
                f"append_cycle: cycle {cycle} does not follow the stored state "
                f"(cycle {self.commit['state_cycle']})"
            )
        self._put_series(cycle, obs)
        n_cfg = int(self.commit["n_configs"])
        if store:
            grp = self._fh["configs"].create_group(_config_name(n_cfg))
            packing.write_hdf5_group(grp)
            for key in ("phi", "Z"):
                grp.attrs[key] = float(obs[key])
            grp.attrs["n_unstable"] = int(obs["n_unstable"])
            grp.attrs["cycle"] = int(cycle)
            grp.attrs["cycle_seed"] = str(cycle_seed(self.settings["seed"], cycle))
            grp.attrs["sha256"] = array_digest(packing.to_arrays(), _config_meta(grp.attrs))
            n_cfg += 1
        slot = "b" if self.commit["state_slot"] == "a" else "a"
        _write_slot(self._fh["state"][slot], packing, cycle, self._cache[slot])
        new = dict(commit)
        new.update(n_cycles=cycle + 1, n_configs=n_cfg, state_slot=slot, state_cycle=cycle)
        self._commit(new)

    def set_commit(self, commit: Mapping[str, Any]) -> None:
        """Replace the commit record (counters included) and flush."""
        self._commit(commit)

    def update_commit(self, **changes: Any) -> None:
        new = dict(self.commit)
        new.update(changes)
        self._commit(new)

    @property
    def spec(self) -> ChainSpec | None:
        """The chain's `ChainSpec` (rebuilt from the flat settings for a file written
        before the spec was stored; ``None`` when they do not describe a chain)."""
        return _spec_of(self.path, self._spec_record, self.settings, self.params)

    @property
    def has_spec_record(self) -> bool:
        return self._spec_record is not None

    def update_spec(self, spec: ChainSpec) -> None:
        """Replace the stored spec (and its flat settings) by `spec`: only changes that
        do not alter what is stored (more configurations, a larger warm-up budget)."""
        self._spec_record = spec.to_dict()
        self.settings = spec.to_settings()
        self._fh.attrs["spec"] = json.dumps(self._spec_record, sort_keys=True)
        self._fh.attrs["settings"] = json.dumps(self.settings, sort_keys=True)
        self._header = _header_digest(self._fh)
        self._commit(self.commit)  # the header checksum follows at once

    def close(self) -> None:
        if self._fh:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Run(Sequence[Packing]):
    """A stored run, read by `load_run`: a sequence of its configurations (Packing),
    read lazily from the file, plus the run's metadata.

    **Attributes:**

    - `spec`: the chain's `ChainSpec` (``None`` for a file whose settings do not
      describe a chain).
    - `params`: the `RestructureParams` of the run as a dict (``to_dict``), or the
      `sim.RestructureParams` object via `restructure_params()`.
    - `settings`: the chain settings as a flat dict (``ChainSpec.to_settings``).
    - `phi`, `Z`, `n_unstable`, `cycles`: per-configuration arrays.
    - `series`: per-cycle arrays (``phi``, ``Z``, ``n_unstable``, ``wall_s``;
      index 0 = the initial deposit).
    - `warmup_cycles`, `tau_phi`, `spacing`, `phase`: the chain's decisions.
    - `verified`: True when the file carries checksums and they were verified on load
      (every configuration, the checkpoint, the series, the header); False for a file
      written before the checksums existed (or loaded with ``verify=False``).
      ``run[k]`` verifies configuration k again when it reads it.
    """

    def __init__(self, path: str | os.PathLike[str], *, verify: bool = True) -> None:
        path = Path(path)
        self.path = path
        # A chain may be writing the file while it is read (readers take no lock): its
        # checkpoint slot then moves under the reader, and a check can fail although
        # nothing is damaged. Such a failure is retried while another process holds the
        # run's lock, and named as a concurrent write if it persists.
        for attempt in range(_CONCURRENT_READ_TRIES):
            try:
                phi, z, nu, cyc, n = self._load(path, verify)
                break
            except RunFileError as exc:
                holder = writer_pid(path)
                if holder is None:
                    raise
                if attempt == _CONCURRENT_READ_TRIES - 1:
                    raise RunFileError(
                        f"{exc} -- but {path} is being written right now (process {holder} "
                        f"holds its lock {lock_path(path)}): the chain moved on while the file "
                        "was read. Read it again, or with verify=False, or after the chain stops"
                    ) from None
                time.sleep(0.05 * (attempt + 1))
        self.phi = np.array(phi, dtype=np.float64)
        self.Z = np.array(z, dtype=np.float64)
        self.n_unstable = np.array(nu, dtype=np.int64)
        self.cycles = np.array(cyc, dtype=np.int64)
        self._n = n

    def _load(
        self, path: Path, verify: bool
    ) -> tuple[list[float], list[float], list[int], list[int], int]:
        with _open_h5(path, "r") as fh, _reading(path, "the run file"):
            _check_format(fh, path)
            self.commit = _json_attr(fh, "commit", path)
            self.settings = _json_attr(fh, "settings", path)
            self.params = _json_attr(fh, "params", path)
            self.rng = _json_attr(fh, "rng", path)
            self._spec_record = _json_attr(fh, "spec", path) if "spec" in fh.attrs else None
            self.created = str(fh.attrs.get("created", ""))
            self._checksums = _stored(fh.attrs, "integrity") == INTEGRITY
            n = int(self.commit["n_configs"])
            phi, z, nu, cyc = [], [], [], []
            for k in range(n):
                name = _config_name(k)
                if name not in fh["configs"]:
                    raise RunFileError(f"{path}: truncated: committed configuration {k} missing")
                a = fh["configs"][name].attrs
                phi.append(float(a["phi"]))
                z.append(float(a["Z"]))
                nu.append(int(a["n_unstable"]))
                cyc.append(int(a["cycle"]))
            nc = int(self.commit["n_cycles"])
            if any(fh["series"][k].shape[0] < nc for k in _SERIES):
                raise RunFileError(f"{path}: truncated: series shorter than {nc} cycles")
            self.series = {k: fh["series"][k][:nc] for k in _SERIES}
            self.verified = bool(self._checksums and verify)
            if self.verified:
                _verify_header_and_series(fh, self.commit, self.series, path)
                # the checkpoint first: a concurrent writer rewrites it every cycle, while
                # committed configurations never change
                _read_slot(
                    fh, self.commit["state_slot"], self.commit["state_cycle"], path, verify=True
                )
                for k in range(n):
                    _read_config(fh, k, path, verify=True)
        return phi, z, nu, cyc, n

    @property
    def spec(self) -> ChainSpec | None:
        """The chain's `ChainSpec` as stored (for a file written before the spec was
        stored: rebuilt from its settings; ``None`` when they do not describe a chain)."""
        return _spec_of(self.path, self._spec_record, self.settings, self.params)

    # decisions of the chain
    @property
    def phase(self) -> str:
        return str(self.commit.get("phase", ""))

    @property
    def warmup_cycles(self) -> int | None:
        return self.commit.get("warmup_cycles")

    @property
    def tau_phi(self) -> float | None:
        """Integrated autocorrelation time of Phi (cycles) that set the spacing."""
        return self.commit.get("tau_phi")

    @property
    def tau_phi_final(self) -> float | None:
        """Integrated autocorrelation time of Phi over the whole sampled part."""
        return self.commit.get("tau_phi_final")

    @property
    def spacing(self) -> int | None:
        return self.commit.get("spacing")

    @property
    def seed(self) -> int:
        return int(self.settings["seed"])

    def restructure_params(self) -> Any:
        """The run's parameters as a `sim.RestructureParams`."""
        from ..engine.restructure import RestructureParams  # type: ignore[attr-defined]

        return RestructureParams.from_dict(self.params)

    def __len__(self) -> int:
        return self._n

    @overload
    def __getitem__(self, k: int) -> Packing: ...
    @overload
    def __getitem__(self, k: slice) -> list[Packing]: ...
    def __getitem__(self, k: int | slice) -> Packing | list[Packing]:
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(self._n))]
        k = int(k)
        if k < 0:
            k += self._n
        if not 0 <= k < self._n:
            raise IndexError(f"{self.path}: configuration {k} out of range (0..{self._n - 1})")
        with _open_h5(self.path, "r") as fh:
            return _read_config(fh, k, self.path, verify=self._checksums)

    def __iter__(self) -> Iterator[Packing]:
        with _open_h5(self.path, "r") as fh:
            for k in range(self._n):
                yield _read_config(fh, k, self.path, verify=self._checksums)

    def __repr__(self) -> str:
        return (
            f"Run({str(self.path)!r}, configs={self._n}, phase={self.phase!r}, "
            f"n={self.settings.get('n')}, seed={self.settings.get('seed')})"
        )


def load_run(path: str | os.PathLike[str], *, verify: bool = True) -> Run:
    """Open a stored run: a sequence (len = stored configurations) of `Packing`, with the
    run's spec (`.spec`), parameters (`.params`), per-configuration `.phi`, `.Z`,
    `.cycles` and the chain's metadata (`Run`). Every checksum of the file is verified
    (`verify`; ``Run.verified`` says whether the file had them). Raises `RunFileError`
    for a foreign ("not a bridgestat run"), truncated or damaged file (naming what is
    damaged), `FileNotFoundError` when there is no file."""
    return Run(path, verify=verify)
