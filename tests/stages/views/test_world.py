"""The world recording and the level mesh other views draw: what lands in the .rrd."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pyarrow as pa

from stages.maps.tables import build_world
from stages.views.worldmesh import decimate, normal_colors, world_mesh
from tests.helpers.views import cluster_tables, graph_tables, ingest_tables, record

sys.path.insert(0, str(Path(__file__).parents[1] / "maps"))
from bspwriter import box, write_bsp  # noqa: E402

MAPS = ("terminal", "city", "urbanjungle")


def world_ctx_tables(tmp_path: Path, names, files, navigation: bool = False) -> tuple[dict, Path]:
    """build_world's tables and its mesh files laid out as a stage folder."""
    w = build_world(names, files, navigation=navigation)
    folder = tmp_path / "world-version"
    for rel, data in w.files.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_bytes(data)
    return w.tables, folder


def small_map(tmp_path: Path, name: str) -> Path:
    ents = [[("classname", "worldspawn")],
            [("classname", "info_player_deathmatch"), ("origin", "32 32 24"), ("angle", "90")],
            [("classname", "weapon_railgun"), ("origin", "64 64 16")],
            [("classname", "ammo_slugs"), ("origin", "80 64 16")]]
    p = tmp_path / "maps" / f"{name}.bsp"
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(write_bsp([box((0, 0, -16), (256, 256, 0))], ents))
    return p


def test_world_view_on_the_shared_maps(tmp_path, maps_dir):
    from stages.views import world

    tables, folder = world_ctx_tables(tmp_path, list(MAPS) + ["q2dm1"], sorted(maps_dir.glob("*.bsp")))
    s = record(tmp_path, "world", {"world": tables}, world.log, files={"world": folder})
    meshes = {r["map"]: r for r in tables["meshes"].to_pylist()}
    for m in MAPS:
        level = s[f"/world/{m}/level"]["instances"]
        assert level["Mesh3D:triangle_indices"] == meshes[m]["triangles"]
        assert level["Mesh3D:vertex_normals"] == level["Mesh3D:vertex_positions"]
        spawns = tables["spawns"].filter(pa.compute.equal(tables["spawns"]["map"], m)).num_rows
        assert s[f"/world/{m}/spawns"]["instances"]["Points3D:positions"] == spawns
        assert s[f"/world/{m}/spawns/facing"]["instances"]["Arrows3D:vectors"] == spawns
        items = tables["items"].filter(pa.compute.equal(tables["items"]["map"], m)).num_rows
        assert sum(s[k]["instances"]["Points3D:positions"] for k in s
                   if k.startswith(f"/world/{m}/items/")) == items
    assert "/world/q2dm1/level" not in s and "/docs/world/summary" in s


def test_world_view_draws_the_navigation_graph(tmp_path, maps_dir):
    from stages.views import world

    tables, folder = world_ctx_tables(tmp_path, ["icity"], [maps_dir / "icity.bsp"], navigation=True)
    s = record(tmp_path, "world", {"world": tables}, world.log, files={"world": folder})
    nodes, edges = tables["nav_nodes"], tables["nav_edges"]
    assert s["/world/icity/nav/nodes"]["instances"]["Points3D:positions"] == nodes.num_rows > 1000
    pairs = {tuple(sorted(p)) for p in zip(edges["src"].to_pylist(), edges["dst"].to_pylist())}
    drawn = sum(s[k]["instances"]["LineStrips3D:strips"] for k in s
                if k.startswith("/world/icity/nav/edges/"))
    assert drawn == len(pairs) and "/world/icity/nav/edges/jump" in s


def test_world_view_caps_triangles(tmp_path, maps_dir):
    from stages.views import world

    tables, folder = world_ctx_tables(tmp_path, ["urbanjungle"], [maps_dir / "urbanjungle.bsp"])
    s = record(tmp_path, "world", {"world": tables}, world.log, files={"world": folder},
               max_triangles=5000)
    assert s["/world/urbanjungle/level"]["instances"]["Mesh3D:triangle_indices"] == 5000


def test_decimate_keeps_the_largest_and_renumbers():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [10, 0, 0], [0, 10, 0], [5, 5, 5]], np.float32)
    tris = np.array([[0, 1, 2], [0, 3, 4], [0, 1, 5]])
    used, out = decimate(v, tris, 1)
    assert used.tolist() == [0, 3, 4] and out.tolist() == [[0, 1, 2]]
    used, out = decimate(v, tris, 10)
    assert len(out) == 3 and (v[used][out] == v[tris]).all()


def test_normal_colors_tell_floors_walls_ceilings_apart():
    c = normal_colors(np.array([[0, 0, 1], [0, 0, -1], [1, 0, 0], [0, 1, 0]], np.float32))
    assert len({tuple(x) for x in c}) == 4  # floor, ceiling and two wall facings differ
    assert c[0].sum() > c[1].sum()          # floors lighter than ceilings


def test_helper_does_nothing_without_world(tmp_path):
    from pipeline.recording import Recording
    from pipeline.testing import MemoryContext

    rec = Recording.create("ingest", tmp_path)
    assert world_mesh(MemoryContext({}), rec, "q2dm1") is None
    rec.close()


def test_ingest_view_draws_the_level_when_known(tmp_path):
    from stages.views import ingest

    tables, folder = world_ctx_tables(tmp_path, ["q2dm1", "q2dm2"], [small_map(tmp_path, "q2dm1")])
    s = record(tmp_path, "ingest", {"ingest": ingest_tables(), "world": tables}, ingest.log,
               files={"world": folder})
    assert s["/world/q2dm1/level"]["instances"]["Mesh3D:triangle_indices"] == 12
    assert "/world/q2dm2/level" not in s  # no map file: nothing drawn, nothing said
    plain = record(tmp_path / "plain", "ingest", {"ingest": ingest_tables()}, ingest.log)
    assert not any(k.endswith("/level") for k in plain)


def test_cluster_and_graph_views_draw_the_level(tmp_path):
    from stages.views import cluster, graph

    tables, folder = world_ctx_tables(tmp_path, ["q2dm1"], [small_map(tmp_path, "q2dm1")])
    for name, log, own in (("cluster", cluster.log, cluster_tables()), ("graph", graph.log, graph_tables())):
        s = record(tmp_path / name, name, {name: own, "world": tables}, log, files={"world": folder})
        assert s["/world/q2dm1/level"]["instances"]["Mesh3D:triangle_indices"] == 12, name
