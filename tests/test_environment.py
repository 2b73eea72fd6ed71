"""The environment `make` built holds exactly what requirements.lock pins."""

from __future__ import annotations

import os
import re
from importlib import metadata
from pathlib import Path

import pytest
from packaging.markers import Marker
from packaging.utils import canonicalize_name

LOCK = Path(__file__).resolve().parents[1] / "requirements.lock"
PIN = re.compile(r"^([A-Za-z0-9_.\-]+)==([^\s;\\]+)\s*(?:;\s*([^\\]+?))?\s*\\?$")


def locked() -> dict[str, str]:
    """name -> version of every pin whose marker holds on this interpreter."""
    out = {}
    for line in LOCK.read_text().splitlines():
        m = PIN.match(line)
        if m and (m.group(3) is None or Marker(m.group(3)).evaluate()):
            out[canonicalize_name(m.group(1))] = m.group(2)
    return out


def test_lock_parses_into_the_direct_dependencies():
    pins = locked()
    for name in ("pyarrow", "polars", "numpy", "scikit-learn", "rerun-sdk", "typer", "numba",
                 "pytest", "setuptools", "pip"):
        assert name in pins, name


@pytest.mark.skipif(bool(os.environ.get("Q2_UNLOCKED")),
                    reason="make test-latest / test-oldest install from the ranges, not the lock")
def test_installed_versions_are_the_locked_ones():
    installed = {canonicalize_name(d.metadata["Name"]): d.version for d in metadata.distributions()}
    pins = locked()
    wrong = {n: (v, installed.get(n)) for n, v in pins.items() if installed.get(n) != v}
    assert not wrong, f"locked vs installed: {wrong}"
    extra = set(installed) - set(pins) - {"q2imitate"}
    assert not extra, f"installed but not locked: {sorted(extra)}"
