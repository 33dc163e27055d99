"""Suite-wide set-up: the simulator's collision files go to a folder of this test session's own
(gpd.sim.world.CACHE_ENV), so a run neither reads nor fills the user's cache. Processes the tests
start inherit it."""
from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def _session_collision_cache(tmp_path_factory):
    before = os.environ.get("GPD_CACHE_DIR")
    os.environ["GPD_CACHE_DIR"] = str(tmp_path_factory.mktemp("gpd-cache"))
    yield
    if before is None:
        os.environ.pop("GPD_CACHE_DIR", None)
    else:
        os.environ["GPD_CACHE_DIR"] = before
