"""Shared fixtures: the real demo corpus lives next to the repo, never in it."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

CORPUS_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "corpus"
MAPS_DIR = CORPUS_DIR.parent / "maps"


def _in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "corpus: needs the real demos in ../shared/corpus")


@pytest.fixture(scope="session")
def corpus_dir() -> Path:
    """Folder of the shared real-demo corpus; skips the test when it is absent."""
    if not CORPUS_DIR.is_dir():
        if _in_ci():
            pytest.fail("CI must have ../shared/corpus beside the checkout; it is missing")
        pytest.skip("needs ../shared/corpus")
    return CORPUS_DIR.resolve()


@pytest.fixture(scope="session")
def maps_dir() -> Path:
    """Folder of the shared free maps (terminal.bsp, ...); skips the test when it is absent."""
    if not MAPS_DIR.is_dir():
        if _in_ci():
            pytest.fail("CI must have ../shared/maps beside the checkout; it is missing")
        pytest.skip("needs ../shared/maps")
    return MAPS_DIR.resolve()


@pytest.fixture(scope="session")
def q2ded() -> None:
    """A local q2ded can be started (`make q2ded`); else skip, and under CI=true fail."""
    from stages.client.server import available

    why = available()
    if why:
        if _in_ci():
            pytest.fail(f"CI runs `make q2ded` before the tests; {why}")
        pytest.skip(why)
