"""Jobs for tests/test_parallel.py's worker processes (importable by name from a spawned worker)."""
from __future__ import annotations

import os
import time


def square(x: int) -> int:
    return x * x


def linger(path: str, seconds: float = 120.0) -> int:
    """Write this process's pid to ``path``, sleep ``seconds``, then write ``path + '.done'``."""
    with open(path + ".tmp", "w") as fh:
        fh.write(str(os.getpid()))
    os.replace(path + ".tmp", path)
    time.sleep(seconds)
    with open(path + ".done", "w") as fh:
        fh.write("done")
    return os.getpid()


def fail_once_started(path: str, timeout: float = 60.0) -> None:
    """Wait until ``path`` exists (another job has started), then raise ValueError."""
    deadline = time.monotonic() + timeout
    while not os.path.exists(path) and time.monotonic() < deadline:
        time.sleep(0.05)
    raise ValueError("boom")
