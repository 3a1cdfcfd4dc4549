"""Shared fixtures: paths to the project's bundled data and, when present, the workplace's shared data."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# A loaded 2-core machine makes any one example slow: no per-example deadline, no too-slow health check.
# Under CI the examples are derived from each test's name (the same every run); locally they vary.
settings.register_profile("chaoperform", deadline=None, suppress_health_check=[HealthCheck.too_slow],
                          derandomize=bool(os.environ.get("CI")))
settings.load_profile("chaoperform")

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "data"
SHARED_DATA = REPO.parent / "shared" / "data"
CMU_LEAD = DATA / "cmu_salsa" / "60_02_scaled.bvh"
CMU_FOLLOW = DATA / "cmu_salsa" / "61_02_scaled.bvh"
PORT_DE_BRAS = REPO / "shows" / "pieces" / "port_de_bras.poses.json"


@pytest.fixture(scope="session")
def cmu_motion():
    from chaoperform.motion.io import load_motion

    return load_motion(CMU_LEAD)


@pytest.fixture(scope="session")
def bandai_dir() -> Path:
    """The Bandai Namco takes (CC BY-NC, not shipped): only where the workplace's shared data exists."""
    folder = SHARED_DATA / "bandai"
    if not folder.is_dir():
        pytest.skip("Bandai data is not shipped (CC BY-NC); present only beside a workplace checkout")
    return folder
