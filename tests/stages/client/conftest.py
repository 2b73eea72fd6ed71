"""urbanjungle's demonstrator plan (its navigation graph, ladders, box and water tests), built
once for the q2ded tests that drive legs on it (about 50 s)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def urbanjungle_plan(maps_dir):
    """``demonstrator.load_map`` of urbanjungle."""
    from stages.client.demonstrator import load_map

    return load_map(maps_dir / "urbanjungle.bsp")
