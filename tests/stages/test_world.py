"""The ``world`` stage: shared maps loose and in a pak, bad files, pickups matched to items."""

from __future__ import annotations

import io
import math

import numpy as np
import polars as pl
import pyarrow as pa
import pytest

from pipeline.stage import Item
from pipeline.testing import MemoryContext
from pipeline.schema import conform
from schemas import world as schema
from stages import world
from stages.demo.reader import decode_bytes
from stages.synth.corpus import synth_frames
from stages.synth.level import ITEM_SPOTS, MAP_NAME, ROOMS, SPAWNS
from stages.synth.dm2_writer import encode_dm2
from stages.learn.inventory import ITEM_CLASSNAMES
from stages.maps.tables import build_world

from maps import bspreference as ref
from maps.bspwriter import box, write_bsp, write_pak

MAPS = ("terminal", "city", "urbanjungle")
DEATHMATCH_SPAWNS = {"terminal": 8, "city": 6, "urbanjungle": 4}  # ../shared/maps/README.md


def _expected(data: bytes, prefixes) -> list[tuple]:
    return sorted(ref.by_class(data, prefixes))


def _rows(t: pa.Table, name: str) -> list[tuple]:
    df = pl.from_arrow(t).filter(pl.col("map") == name)
    return sorted(zip(df["classname"], zip(df["x"], df["y"], df["z"])))


def _same_places(got: list[tuple], want: list[tuple]) -> None:
    assert [c for c, _ in got] == [c for c, _ in want]
    for (_, a), (_, b) in zip(got, want):
        assert max(abs(x - y) for x, y in zip(a, b)) <= 1.0


@pytest.fixture(scope="module")
def loose(maps_dir):
    return build_world(list(MAPS) + ["q2dm1"], sorted(maps_dir.glob("*.bsp")))


@pytest.fixture(scope="module")
def packed(maps_dir, tmp_path_factory):
    """The three maps inside one pak (with a readme first, as retail paks have files before)."""
    folder = tmp_path_factory.mktemp("baseq2")
    members = [("readme.txt", b"hello")] + [(f"maps/{n}.bsp", (maps_dir / f"{n}.bsp").read_bytes())
                                            for n in MAPS]
    (folder / "pak0.pak").write_bytes(write_pak(members))
    return build_world(MAPS, [folder / "pak0.pak"], navigation=False)


@pytest.mark.parametrize("name", MAPS)
def test_spawns_and_items_equal_the_entity_lump(maps_dir, loose, packed, name):
    data = ref.read(maps_dir / f"{name}.bsp")
    for w in (loose, packed):
        _same_places(_rows(w.tables["spawns"], name), _expected(data, ("info_player_",)))
        _same_places(_rows(w.tables["items"], name), _expected(data, ("weapon_", "ammo_", "item_", "key_")))
        dm = pl.from_arrow(w.tables["spawns"]).filter((pl.col("map") == name)
                                                      & (pl.col("classname") == "info_player_deathmatch"))
        assert dm.height == DEATHMATCH_SPAWNS[name]
        ents = pl.from_arrow(w.tables["entities"]).filter(pl.col("map") == name)
        assert ents.height == sum(len(e) for e in ref.entities(data))


def test_loose_and_packed_agree(loose, packed):
    for name in ("spawns", "items", "entities", "meshes"):
        a = pl.from_arrow(loose.tables[name]).filter(pl.col("map") != "q2dm1")
        assert a.equals(pl.from_arrow(packed.tables[name])), name
    m = {r["map"]: r for r in packed.tables["maps"].to_pylist()}
    assert m["city"]["member"] == "maps/city.bsp" and m["city"]["path"].endswith("pak0.pak")
    assert loose.files == packed.files  # mesh files are named by the map's bytes


def test_maps_table_and_missing_note(loose, maps_dir):
    m = {r["map"]: r for r in loose.tables["maps"].to_pylist()}
    assert m["q2dm1"]["status"] == "missing" and m["q2dm1"]["path"] is None
    assert all(m[n]["status"] == "ok" for n in MAPS)
    assert m["city"]["title"] == "(THE CITY) by ruskprick"
    assert m["terminal"]["title"] == "Terminal\nby WizardExt"  # as the demo's CS_NAME shows it
    assert m["terminal"]["size_bytes"] == (maps_dir / "terminal.bsp").stat().st_size
    assert loose.notes == ["world: no map file for q2dm1 (3 of 4 maps found)"]
    assert loose.tables["errors"].num_rows == 0


def test_meshes_count_the_visible_faces(loose, maps_dir):
    for row in loose.tables["meshes"].to_pylist():
        drawn, tris, hidden = ref.drawn_faces(ref.read(maps_dir / f"{row['map']}.bsp"))
        assert (row["faces"], row["triangles"], row["faces_sky"] + row["faces_nodraw"]) == (drawn, tris, hidden)
        npz = np.load(io.BytesIO(loose.files[row["path"]]))
        assert npz["triangles"].shape == (tris, 3) and npz["vertices"].shape == (row["vertices"], 3)
        assert npz["normals"].shape == npz["vertices"].shape
        assert row["min_z"] == npz["vertices"][:, 2].min()


def test_tables_conform_and_repeat(loose, maps_dir):
    for name, t in loose.tables.items():
        conform(t, schema.TABLES[name], name)
    again = build_world(list(MAPS) + ["q2dm1"], sorted(maps_dir.glob("*.bsp")), navigation=False)
    assert again.files == loose.files  # byte-identical mesh files (no timestamps)
    assert all(again.tables[n].equals(loose.tables[n]) for n in loose.tables
               if not n.startswith("nav_"))
    assert all(again.tables[n].num_rows == 0 for n in loose.tables if n.startswith("nav_"))


@pytest.mark.parametrize("name", MAPS)
def test_navigation_covers_every_spawn_and_item(loose, name):
    """Issue 31's bar on the three maps with demos: 95% of spawns and items within 32 qu of a
    node, nodes ~32 qu apart, edges of every kind (measured: 100% within 32 qu)."""
    cov = pl.from_arrow(loose.tables["nav_coverage"]).filter(pl.col("map") == name)
    nodes = pl.from_arrow(loose.tables["nav_nodes"]).filter(pl.col("map") == name)
    edges = pl.from_arrow(loose.tables["nav_edges"]).filter(pl.col("map") == name)
    assert cov.filter(pl.col("what") == "spawn").height == DEATHMATCH_SPAWNS[name]
    assert (cov["distance"] <= 32).mean() >= 0.95
    assert nodes.height > 2000 and nodes["node"].to_list() == list(range(nodes.height))
    kinds = {"walk", "step", "drop", "jump", "ladder", "door", "teleport", "swim"}  # door: city's 4
    assert {"walk", "step", "drop", "jump"} <= set(edges["kind"]) <= kinds
    assert ("swim" in set(edges["kind"])) == (name == "urbanjungle")  # the one with water
    assert edges["src"].max() < nodes.height and (edges["src"] != edges["dst"]).all()
    # neighbours on the grid: most walks are one or two grid steps long
    walks = edges.filter(pl.col("kind") == "walk")["length"]
    assert walks.median() == pytest.approx(32, abs=14) and walks.max() <= math.hypot(48, 48) + 0.01


def test_a_bad_map_is_an_errors_row_and_the_rest_goes_on(maps_dir, tmp_path):
    good = (maps_dir / "city.bsp").read_bytes()
    cut = tmp_path / "terminal.bsp"
    cut.write_bytes((maps_dir / "terminal.bsp").read_bytes()[:700_000])  # faces survive, entities not
    wrong = tmp_path / "maps" / "urbanjungle.bsp"
    wrong.parent.mkdir()
    wrong.write_bytes(b"IBSP" + (46).to_bytes(4, "little") + good[8:])
    (tmp_path / "city.bsp").write_bytes(good)
    w = build_world(MAPS, sorted(tmp_path.rglob("*.bsp")), navigation=False)
    m = {r["map"]: r for r in w.tables["maps"].to_pylist()}
    assert (m["city"]["status"], m["terminal"]["status"], m["urbanjungle"]["status"]) == ("ok", "partial", "error")
    errs = {r["map"]: r for r in w.tables["errors"].to_pylist()}
    assert errs["urbanjungle"]["offset"] == 4 and "version 46" in errs["urbanjungle"]["message"]
    assert errs["terminal"]["offset"] == 8 and "ENTITIES" in errs["terminal"]["message"]
    assert m["terminal"]["spawns"] == 0
    assert len(w.notes) == 2 and w.tables["spawns"].num_rows == 7  # city's 6 + its start


def test_bad_member_offsets_are_absolute_in_the_pak(maps_dir, tmp_path):
    bsp = bytearray((maps_dir / "city.bsp").read_bytes())
    bsp[4:8] = (99).to_bytes(4, "little")
    (tmp_path / "pak1.pak").write_bytes(write_pak([("pad", b"x" * 1000), ("maps/city.bsp", bytes(bsp))]))
    w = build_world(["city"], [tmp_path / "pak1.pak"], navigation=False)
    err = w.tables["errors"].to_pylist()[0]
    assert (err["member"], err["offset"]) == ("maps/city.bsp", 12 + 1000 + 4)
    assert w.notes[-1].endswith("pak1.pak:maps/city.bsp: BSP version 99, only 38 (Quake II) is read (at byte 1016)")


def test_no_map_files_no_tables():
    w = build_world(["q2dm1"], [])
    assert w.tables["maps"].to_pylist()[0]["status"] == "missing"
    assert all(w.tables[n].num_rows == 0 for n in ("spawns", "items", "entities", "meshes"))


# ----------------------------------------------------------------------------- pickups on synth1

def synth1_bsp() -> tuple[bytes, dict[int, int]]:
    """synth1 as a BSP: a floor slab per room, spawns, and the 15 item spots 16 qu above
    the floor (where a mapper puts them). Returns the bytes and spot -> entity number."""
    floors = [p for r in ROOMS for p in box((r.center[0] - r.half[0], r.center[1] - r.half[1], r.floor - 16),
                                            (r.center[0] + r.half[0], r.center[1] + r.half[1], r.floor))]
    entities = [[("classname", "worldspawn"), ("message", "Synthetic Arena")]]
    for (x, y, z), yaw in SPAWNS:
        entities.append([("classname", "info_player_deathmatch"), ("origin", f"{x} {y} {z + 24}"),
                         ("angle", f"{yaw}")])
    spot_entity = {}
    for s, spot in enumerate(ITEM_SPOTS):
        cls = "item_health_mega" if spot.item == "Mega Health" else ITEM_CLASSNAMES[spot.item][0]
        x, y, z = spot.pos
        spot_entity[s] = len(entities)
        entities.append([("classname", cls), ("origin", f"{x} {y} {z + 16}")])
    return write_bsp([floors], entities), spot_entity


@pytest.fixture(scope="module")
def synth_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("synthmaps")
    data, spot_entity = synth1_bsp()
    (folder / f"{MAP_NAME}.bsp").write_bytes(data)
    truths, parts = [], []
    for seed in (1, 2):
        demo = synth_frames(seed, frames=900, players=3, pov=0)
        tables = decode_bytes(encode_dm2(demo.model), demo_id=f"demo{seed}")
        parts.append(tables)
        truths.append(pl.from_arrow(demo.pickups).filter(pl.col("client") == 0)
                      .with_columns(demo_id=pl.lit(f"demo{seed}")))
    ingest = {n: pa.concat_tables([p[n] for p in parts]) for n in ("demos", "frames", "events")}
    item = Item(folder / f"{MAP_NAME}.bsp", "0" * 64, len(data))
    ctx = MemoryContext({"ingest": ingest}, inputs={"maps": [item]})
    out = world.run(ctx, world.Params())
    return out, pl.concat(truths), spot_entity, ctx


def test_pickups_match_the_spot_the_simulation_used(synth_run):
    out, truth, spot_entity, _ = synth_run
    got = pl.from_arrow(out["pickups"])
    # every pickup event of the recording player (a repeat of the same item within the 3 s
    # the pickup string shows is one event to ingest, so there may be fewer than in truth)
    assert truth.height >= got.height >= 15
    joined = got.join(truth.select("demo_id", pl.col("serverframe").alias("frame"), "spot"),
                      on=["demo_id", "frame"], how="inner")
    assert joined.height == got.height
    want = joined["spot"].map_elements(spot_entity.get, return_dtype=pl.Int64)
    assert (joined["entity"].cast(pl.Int64) == want).all()
    assert joined["distance"].max() < 60  # touching: boxes overlap
    # the test has teeth: items of which the map holds several (3 Health + 1 Mega Health,
    # 2 Armor Shards) were picked up from more than one of their entities
    several = joined.filter(pl.col("item").is_in(["Health", "Armor Shard"]))
    assert several["entity"].n_unique() >= 2


def test_run_writes_mesh_files_and_conforms(synth_run):
    out, _, _, ctx = synth_run
    for name, t in out.items():
        conform(t, schema.TABLES[name], name)
    mesh = out["meshes"].to_pylist()[0]
    assert mesh["map"] == MAP_NAME and mesh["triangles"] == len(ROOMS) * 6 * 2
    assert list(ctx.written) == [mesh["path"]] and ctx.warnings == []
    spawns = out["spawns"].to_pylist()
    assert [(s["x"], s["y"], s["angle"]) for s in spawns] == [(p[0], p[1], a) for p, a in SPAWNS]


def test_run_without_maps_is_empty_and_quiet():
    ctx = MemoryContext({"ingest": {"demos": pa.table({"demo_id": ["a"], "map": ["q2dm1"]})}})
    out = world.run(ctx, world.Params())
    assert set(out) == set(schema.TABLES) and all(t.num_rows == 0 for t in out.values())
    assert ctx.warnings == [] and ctx.written == {}


def test_pickup_radius_leaves_far_items_unmatched(synth_run):
    _, _, _, ctx = synth_run
    out = world.run(ctx, world.Params(pickup_radius_qu=1.0))
    got = pl.from_arrow(out["pickups"])
    assert got["entity"].null_count() == got.height and got["distance"].min() > 1.0
    assert not math.isnan(got["distance"].max())


# ----------------------------------------------------------------------------- paths in the level

def height_above_floor(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray,
                       normals: np.ndarray) -> np.ndarray:
    """Per point, how far above the nearest upward-facing triangle under it (inf: none)."""
    up = normals[triangles[:, 0], 2] > 0.7
    t = vertices[triangles[up]].astype(np.float64)
    a, b, c = t[:, 0], t[:, 1], t[:, 2]
    e1, e2 = b[:, :2] - a[:, :2], c[:, :2] - a[:, :2]
    den = e1[:, 0] * e2[:, 1] - e2[:, 0] * e1[:, 1]
    ok = np.abs(den) > 1e-9
    a, b, c, e1, e2, den = a[ok], b[ok], c[ok], e1[ok], e2[ok], den[ok]
    out = np.full(len(points), np.inf)
    for s in range(0, len(points), 256):
        p = points[s:s + 256, None, :]
        w = p[..., :2] - a[None, :, :2]
        u = (w[..., 0] * e2[:, 1] - e2[:, 0] * w[..., 1]) / den
        v = (e1[:, 0] * w[..., 1] - w[..., 0] * e1[:, 1]) / den
        z = a[:, 2] + u * (b[:, 2] - a[:, 2]) + v * (c[:, 2] - a[:, 2])
        d = np.where((u >= -1e-6) & (v >= -1e-6) & (u + v <= 1 + 1e-6) & (p[..., 2] >= z - 1),
                     p[..., 2] - z, np.inf)
        out[s:s + 256] = d.min(axis=1)
    return out


@pytest.mark.parametrize("demo, name, standing", [("aqtion-jumping-guide.dm2", "terminal", 0.75),
                                                  ("aqtion-doors-guide.dm2", "city", 0.95)])
def test_guide_demo_paths_stand_on_the_floor(corpus_dir, loose, demo, name, standing):
    """The demo's player walks on the map's floors: every frame has a floor under it, and
    most frames are exactly 24 qu above one (baseq2's standing origin, to the 1/8-unit
    coordinate grid); the jumping guide spends more time in the air."""
    from stages.demo.reader import read_demo

    frames = pl.from_arrow(read_demo(corpus_dir / demo, demo_id="d")["frames"]).filter(pl.col("valid"))
    row = pl.from_arrow(loose.tables["meshes"]).filter(pl.col("map") == name).row(0, named=True)
    mesh = np.load(io.BytesIO(loose.files[row["path"]]))
    h = height_above_floor(frames.select("origin_x", "origin_y", "origin_z").to_numpy(),
                           mesh["vertices"], mesh["triangles"], mesh["normals"])
    assert np.isfinite(h).all()
    assert (h <= 128).mean() > 0.99
    assert (np.abs(h - 24.125) < 0.5).mean() > standing
