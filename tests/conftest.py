"""Shared fixtures: the real demo corpus lives next to the repo, never in it."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

CORPUS_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "corpus"
MAPS_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "maps"


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "corpus: needs the real demos in ../shared/corpus")
    config.addinivalue_line("markers", "maps: needs the free maps in ../shared/maps")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """A test that plays in a real server is slow: `make test-fast` leaves it out."""
    for item in items:
        if "q2ded" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)


def _shared(folder: Path, what: str) -> Path:
    if not folder.is_dir():
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(f"CI must have {what} beside the checkout; it is missing")
        pytest.skip(f"needs {what}")
    return folder.resolve()


@pytest.fixture(scope="session")
def corpus_dir() -> Path:
    """Folder of the shared real-demo corpus; skips the test when it is absent."""
    return _shared(CORPUS_DIR, "../shared/corpus")


@pytest.fixture(scope="session")
def maps_dir() -> Path:
    """Folder of the shared free maps (terminal, city, urbanjungle); skips when absent."""
    return _shared(MAPS_DIR, "../shared/maps")


@pytest.fixture(scope="session")
def q2ded() -> None:
    """A local q2ded can be started (`make q2ded`); else skip, and under CI=true fail."""
    from stages.client.server import available

    why = available()
    if why:
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(f"CI runs `make q2ded` before the tests; {why}")
        pytest.skip(why)
