"""urbanjungle's navigation graph, built once for the tests that read it (about 40 s)."""

from __future__ import annotations

import polars as pl
import pytest

from stages.maps.brushents import nav_hull
from stages.maps.bsp import open_bsp, parse_entities
from stages.maps.mesh import build_mesh
from stages.maps.navtables import nav_tables
from stages.maps.tables import entity_tables


def _open(maps_dir):
    bsp = open_bsp((maps_dir / "urbanjungle.bsp").read_bytes(), "urbanjungle")
    ents, _ = parse_entities(bsp)
    return bsp, ents


@pytest.fixture(scope="session")
def urbanjungle_hull(maps_dir):
    """urbanjungle's collision hull with its solid brush entities (``nav_hull``)."""
    bsp, ents = _open(maps_dir)
    return nav_hull(bsp, ents)[0]


@pytest.fixture(scope="session")
def urbanjungle(maps_dir):
    """(entity tables, nav_coverage, graph, home component) of urbanjungle."""
    bsp, ents = _open(maps_dir)
    et = entity_tables("urbanjungle", ents)
    hull, be = nav_hull(bsp, ents)
    tables, g, home = nav_tables("urbanjungle", hull, build_mesh(bsp, ents), et["spawns"],
                                 et["items"], be)
    return et, pl.from_arrow(tables["nav_coverage"]), g, home
