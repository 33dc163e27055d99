"""gpd.parallel: worker processes end with the job that started them (an error, SIGTERM, a
parent killed outright), and a pool that ends normally returns every result."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from concurrent.futures.process import BrokenProcessPool

import pytest

sys.path.insert(0, os.path.dirname(__file__))

import parallel_jobs  # noqa: E402
from fixtures import kit_listing  # noqa: E402

from gpd.parallel import process_pool, sigterm_interrupts, Terminated  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GPD = os.path.join(os.path.dirname(sys.executable), "gpd")
needs_proc = pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads processes from /proc (Linux)")


def _alive(pid: int) -> bool:
    """Whether ``pid`` is a running process (a zombie nobody reaped counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _children(pid: int) -> list[int]:
    kids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except (FileNotFoundError, ProcessLookupError):
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                kids.append(int(entry))
    return kids


def _wait_for(cond, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.1)
    return cond()


def _read_pid(path, timeout: float = 60.0) -> int:
    assert _wait_for(lambda: os.path.exists(path), timeout), f"{path}: the job never started"
    return int(open(path).read())


def test_pool_returns_every_result():
    with process_pool(2) as ex:
        futures = [ex.submit(parallel_jobs.square, i) for i in range(6)]
    assert [f.result() for f in futures] == [0, 1, 4, 9, 16, 25]


def test_pool_rejects_a_bad_worker_count():
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="workers"):
            with process_pool(bad):
                pass


@needs_proc
def test_an_error_stops_the_running_and_waiting_jobs(tmp_path):
    """One job's error leaves the block at once: the job still running is terminated (it never
    writes its '.done'), the ones waiting never run to their end, and the error is the job's."""
    started = str(tmp_path / "lingering")
    t0 = time.monotonic()
    with pytest.raises(ValueError, match="boom"):
        with process_pool(2) as ex:
            lingering = ex.submit(parallel_jobs.linger, started)
            failing = ex.submit(parallel_jobs.fail_once_started, started)
            waiting = [ex.submit(parallel_jobs.linger, str(tmp_path / f"later{i}")) for i in range(3)]
            failing.result()
    pid = int(open(started).read())
    assert time.monotonic() - t0 < 60  # the lingering job sleeps 120 s; the pool did not wait for it
    assert not _alive(pid)
    assert not os.path.exists(started + ".done")
    # cancelled, or (the one the executor had already queued for a worker) failed with the pool
    assert all(w.cancelled() or isinstance(w.exception(timeout=10), BrokenProcessPool) for w in waiting)
    for i in range(3):  # the failed job's worker may have taken the next one before it was stopped
        later = tmp_path / f"later{i}"
        assert not os.path.exists(str(later) + ".done")
        assert not later.exists() or not _alive(int(later.read_text()))
    assert lingering.done()


def _end_a_lingering_parent(tmp_path, body: str, end) -> None:
    """Run ``body`` in a fresh Python process (``parallel_jobs`` and ``gpd.parallel``'s names
    imported; ``path`` is where its lingering job writes its pid), call ``end(proc)`` once its
    worker has started, and check that the worker is gone within 10 s, never having finished."""
    started = str(tmp_path / "lingering")
    script = ("import sys; sys.path.insert(0, sys.argv[2])\n"
              "import parallel_jobs\n"
              "from gpd.parallel import Terminated, process_pool, sigterm_interrupts\n"
              "path = sys.argv[1]\n" + body)
    proc = subprocess.Popen([sys.executable, "-c", script, started, os.path.dirname(__file__)], cwd=ROOT)
    try:
        pid = _read_pid(started)
        end(proc)
    finally:
        proc.kill()
        proc.wait(timeout=30)
    assert _wait_for(lambda: not _alive(pid), 10)
    assert not os.path.exists(started + ".done")


@needs_proc
def test_sigterm_ends_the_workers_too(tmp_path):
    """Under sigterm_interrupts, SIGTERM to the parent raises Terminated there, and the pool's
    workers are terminated before the parent exits."""
    def end(proc):
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 143

    _end_a_lingering_parent(tmp_path, "try:\n"
                                      "    with sigterm_interrupts(), process_pool(1) as ex:\n"
                                      "        ex.submit(parallel_jobs.linger, path).result()\n"
                                      "except Terminated:\n"
                                      "    sys.exit(143)\n", end)


@needs_proc
def test_workers_exit_when_their_parent_is_killed(tmp_path):
    """A parent killed by SIGKILL runs no cleanup; its worker notices within the poll and exits."""
    _end_a_lingering_parent(tmp_path, "with process_pool(1, poll=0.2) as ex:\n"
                                      "    ex.submit(parallel_jobs.linger, path).result()\n", lambda proc: proc.kill())


def test_sigterm_interrupts_restores_the_handlers():
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    with pytest.raises(Terminated):
        with sigterm_interrupts():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises at the next bytecode after the signal
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before
    assert issubclass(Terminated, KeyboardInterrupt)  # whatever cleans up after Ctrl-C runs for it


def test_an_interrupt_waits_for_a_worker_start_to_finish():
    """Inside the section that starts a worker, SIGTERM and SIGINT are held and raised as the
    section ends (the first of them), so a new worker never gets a cut-short start-up message."""
    from gpd.parallel import _uninterrupted

    reached = []
    with pytest.raises(Terminated):
        with sigterm_interrupts():
            with _uninterrupted():
                os.kill(os.getpid(), signal.SIGTERM)
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.5)
                reached.append("end of section")
    assert reached == ["end of section"]
    with pytest.raises(KeyboardInterrupt) as info:
        with sigterm_interrupts():
            with _uninterrupted():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.5)
    assert type(info.value) is KeyboardInterrupt


@needs_proc
def test_cli_bench_clutter_killed_leaves_no_workers_and_no_json(tmp_path):
    """`kill` on `gpd bench clutter --workers 2` ends it with status 143 and a one-line message,
    its worker processes with it, and writes no results file (only the journal a rerun resumes from)."""
    listing = kit_listing(tmp_path)
    out = tmp_path / "res.json"
    proc = subprocess.Popen([GPD, "bench", "clutter", "--objects", str(listing), "--rounds", "40", "--seeds", "2",
                             "--objects-per-round", "1", "--planner", "antipodal", "--samples", "40", "--scene", "packed",
                             "--threads", "1", "--workers", "2", "--no-progress", "--json", str(out)],
                            cwd=ROOT, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait_for(lambda: len(_children(proc.pid)) >= 2, 120), "the workers never started"
        time.sleep(3)  # into the rounds
        kids = _children(proc.pid)
        proc.send_signal(signal.SIGTERM)
        err = proc.communicate(timeout=60)[1]
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == "gpd: terminated", err
    assert _wait_for(lambda: not any(_alive(k) for k in kids), 10), [k for k in kids if _alive(k)]
    assert not out.exists() and not [p for p in os.listdir(tmp_path) if p.startswith(".")]
    assert os.path.exists(str(out) + ".rounds.jsonl")  # the rounds it finished, for a rerun to resume from
