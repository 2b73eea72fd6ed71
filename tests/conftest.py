"""Shared fixtures: the real demo corpus lives next to the repo, never in it."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

CORPUS_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "corpus"


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "corpus: needs the real demos in ../shared/corpus")


@pytest.fixture(scope="session")
def corpus_dir() -> Path:
    """Folder of the shared real-demo corpus; skips the test when it is absent."""
    if not CORPUS_DIR.is_dir():
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail("CI must have ../shared/corpus beside the checkout; it is missing")
        pytest.skip("needs ../shared/corpus")
    return CORPUS_DIR.resolve()
