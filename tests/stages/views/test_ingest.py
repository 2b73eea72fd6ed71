"""The ingest view: players' paths, items and the event log in the .rrd."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from pipeline.schema import conform
from schemas import ingest as S
from tests.helpers.views import DEMO_A, DEMO_B, ingest_tables, record


def test_ingest_view(tmp_path):
    from stages.views import ingest

    s = record(tmp_path, "ingest", {"ingest": ingest_tables()}, ingest.log)
    a, b = DEMO_A[:8], DEMO_B[:8]
    player = s[f"/world/q2dm1/{a}/c0/player"]
    assert player["rows"] == 49                       # 50 frames, one invalid
    # one colour and radius for all its points, sent once (``Recording.point_style``)
    assert player["static_rows"] == 1 and player["instances"]["Points3D:colors"] == 1
    assert player["instances"]["Points3D:positions"] == 49
    assert player["timelines"] == {"frame", "time"}
    # the path breaks at the invalid frame 120 and at the 2000-qu jump at 130
    strips = s[f"/world/q2dm1/{a}/c0/path"]
    assert strips["static_rows"] == 1
    assert strips["instances"]["LineStrips3D:strips"] == 3
    for c in (1, 2):
        assert s[f"/world/q2dm2/{b}/c{c}/player"]["rows"] == 10
        assert s[f"/plots/health/{b}/c{c}"]["rows"] == 10
    assert s[f"/plots/speed/{a}/c0"]["rows"] == 49
    # items: a batch for every kept frame (49), points only in the 10 frames with an item
    items = s[f"/world/q2dm1/{a}/entities/items"]
    assert items["rows"] == 49 and items["instances"]["Points3D:positions"] == 10
    assert s[f"/world/q2dm1/{a}/entities/players"]["instances"]["Points3D:positions"] == 5
    assert not any(k.endswith("entities/other") and v["instances"].get("Points3D:positions")
                   for k, v in s.items())                # brush models are skipped
    assert s[f"/log/{a}"]["rows"] == 2                 # pickup + obituary, not the print


def test_ingest_view_bounds(tmp_path):
    from stages.views import ingest

    s = record(tmp_path, "ingest", {"ingest": ingest_tables()}, ingest.log,
               max_demos=1, max_points=20)
    assert not any(DEMO_B[:8] in k for k in s)          # second demo by path left out
    # 49 valid frames thinned by stride ceil(49 / 20) = 3 -> 17 points
    assert s[f"/world/q2dm1/{DEMO_A[:8]}/c0/player"]["rows"] == 17


@pytest.mark.corpus
def test_ingest_view_on_corpus(tmp_path, corpus_dir):
    """Every corpus demo: one trajectory point per valid frame of each client, one
    text entry per pickup/obituary, a path per client; the file verifies."""
    import polars as pl

    from stages.demo.reader import read_demo
    from stages.views import ingest

    parts = [read_demo(p) for p in sorted(corpus_dir.glob("*.*2"))]
    tabs = {k: pa.concat_tables([conform(p[k], s) for p in parts]) for k, s in S.TABLES.items()}
    s = record(tmp_path, "ingest", {"ingest": tabs}, ingest.log)
    demos = pl.from_arrow(tabs["demos"]).filter(pl.col("frames") > 0)
    assert len(demos) == len(parts) <= ingest.MAX_DEMOS
    frames = pl.from_arrow(tabs["frames"]).filter(pl.col("valid"))
    counts = frames.group_by(["demo_id", "client"]).len()
    maps = dict(demos.select(["demo_id", "map"]).iter_rows())
    for demo_id, client, n in counts.iter_rows():
        base = f"/world/{maps[demo_id]}/{demo_id[:8]}/c{client}"
        assert s[f"{base}/player"]["rows"] == n, base
        assert s[f"{base}/player"]["timelines"] == {"frame", "time"}
        assert s[f"{base}/path"]["static_rows"] == 1
    ev = pl.from_arrow(tabs["events"]).filter(pl.col("kind").is_in(["pickup", "obituary"]))
    for demo_id, n in ev.group_by("demo_id").len().iter_rows():
        assert s[f"/log/{demo_id[:8]}"]["rows"] == n
    # the .mvd2 holds several players: each gets its own trajectory
    mvd = demos.filter(pl.col("path").str.ends_with(".mvd2"))["demo_id"].to_list()
    assert all(sum(k.startswith(f"/world/q2dm1/{d[:8]}/c") and k.endswith("/player") for k in s) > 1
               for d in mvd)


def _sorted_rows(xyz):
    return xyz[np.lexsort(xyz.T[::-1])]


@pytest.mark.corpus
@pytest.mark.parametrize("name", ["libq2-testduel.dm2", "q2demo-test.mvd2"])
def test_ingest_view_entities_are_the_expansion_at_the_drawn_frames(tmp_path, corpus_dir, name,
                                                                   monkeypatch):
    """The entity points drawn (found in numpy from the changes) are, class by class, the
    rows ``expand_entities`` makes at the frames drawn: here every valid frame (one demo:
    its budget exceeds its rows), brush models left out."""
    import polars as pl

    from stages.demo import expand_entities
    from stages.demo.reader import read_demo
    from stages.views import ingest

    from pipeline.recording import Recording

    sent, points = {}, Recording.points

    def keep(self, entity, positions, **kw):  # the batches as logged, per entity path
        if "/entities/" in entity:
            sent[entity] = (np.asarray(positions), np.asarray(kw["frames"]),
                            np.asarray(kw["lengths"]))
        return points(self, entity, positions, **kw)

    monkeypatch.setattr(Recording, "points", keep)
    tabs = read_demo(corpus_dir / name)
    s = record(tmp_path, "ingest", {"ingest": tabs}, ingest.log)
    frames = pl.from_arrow(tabs["frames"])
    valid = frames.filter(pl.col("valid")).select("demo_id", "frame").unique()
    every = expand_entities(pl.from_arrow(tabs["entities"]), frames).join(valid, on=["demo_id", "frame"])
    assert every.height < ingest.MAX_ENTITY_POINTS
    counts = dict(every.group_by(ingest.entity_class(pl.col("model"), pl.col("modelindex")).alias("cls"))
                  .len().drop_nulls().iter_rows())
    demo = tabs["demos"]["demo_id"][0].as_py()[:8]
    got = {k.rsplit("/", 1)[1]: v["instances"].get("Points3D:positions", 0)
           for k, v in s.items() if f"/{demo}/entities/" in k}
    assert got == {c: counts.get(c, 0) for c in ingest.ENTITY_COLORS}
    assert counts.get("players") and sum(counts.values()) > counts["players"]  # players and others
    # frame by frame: the players drawn at the first and last kept frames are the expansion's
    pos, at, lengths = next(v for k, v in sent.items() if k.endswith(f"/{demo}/entities/players"))
    ends = np.concatenate([[0], np.cumsum(lengths)])
    cls = ingest.entity_class(pl.col("model"), pl.col("modelindex"))
    for i in (0, len(at) - 1):
        want = every.filter((pl.col("frame") == int(at[i])) & (cls == "players")).select(
            "origin_x", "origin_y", "origin_z").to_numpy().astype(np.float32)
        got_i = pos[ends[i]:ends[i + 1]].astype(np.float32)
        assert len(want), at[i]
        np.testing.assert_array_equal(_sorted_rows(got_i), _sorted_rows(want))
