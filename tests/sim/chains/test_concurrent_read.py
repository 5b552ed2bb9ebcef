"""Reading a run file while its chain writes it. HDF5 without SWMR gives a reader no
consistent snapshot of a file being written, so `load_run` checks the checkpoint slot
(rewritten every cycle) first, retries a check that failed while another process holds
the run's lock, and if it still fails says that the file is being written (naming the
writer) instead of calling an intact file "damaged"."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

import sim
from sim.chains.store import run_lock, writer_pid


def test_writer_pid_names_the_lock_holder(tmp_path):
    run = tmp_path / "run.h5"
    assert writer_pid(run) is None  # no lock file: nobody writes
    code = (
        "import sys, time\n"
        "from sim.chains.store import run_lock\n"
        f"with run_lock({str(run)!r}):\n"
        "    print('locked', flush=True)\n"
        "    time.sleep(30)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "locked"
        assert writer_pid(run) == str(proc.pid)
    finally:
        proc.kill()
        proc.wait()
    assert writer_pid(run) is None  # a killed holder's lock is released by the kernel
    with run_lock(run):  # and can be taken over
        pass


def test_load_run_while_the_chain_writes(tmp_path):
    run = tmp_path / "run.h5"
    cmd = [
        sys.executable,
        "-m",
        "validation",
        "simulate",
        "--n",
        "150",
        "--amplitude",
        "0.3",
        "--configs",
        "400",
        "--every",
        "1",
        "--warmup",
        "2",
        "--seed",
        "3",
        "--out",
        str(run),
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    reads, sizes, busy = 0, [], []
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60 and proc.poll() is None and reads < 25:
            if writer_pid(run) is None or not run.exists():
                time.sleep(0.05)
                continue
            try:
                r = sim.load_run(run)
            except sim.RunFileError as exc:  # allowed only as "being written right now"
                busy.append(str(exc))
                assert "is being written right now" in str(exc), str(exc)
                assert f"process {proc.pid}" in str(exc)
            else:
                assert r.verified
                sizes.append(len(r))
            reads += 1
    finally:
        proc.kill()
        proc.wait()
    if reads < 5:
        pytest.skip(f"the chain finished or stalled before 5 concurrent reads ({reads})")
    assert sizes == sorted(sizes)  # a later read never sees fewer configurations
    # and after the writer is gone the file reads (and verifies) as a whole
    assert writer_pid(run) is None
    assert sim.load_run(run).verified
