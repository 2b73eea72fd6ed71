from dataclasses import dataclass

from pipeline.keys import canonical_json, file_sha256, item_key, stage_key


@dataclass(frozen=True)
class P:
    a: int = 1
    b: tuple[str, ...] = ("x",)


def test_canonical_json_sorts_keys_and_lists_tuples():
    assert canonical_json({"b": 1, "a": (1, 2)}) == '{"a":[1,2],"b":1}'


def test_stage_key_depends_on_every_part():
    base = stage_key("s", "1", P(), {"u": "k"}, ["h1", "h2"])
    assert base == stage_key("s", "1", P(), {"u": "k"}, ["h2", "h1", "h1"])  # order, duplicates
    others = {
        stage_key("t", "1", P(), {"u": "k"}, ["h1", "h2"]),
        stage_key("s", "2", P(), {"u": "k"}, ["h1", "h2"]),
        stage_key("s", "1", P(a=2), {"u": "k"}, ["h1", "h2"]),
        stage_key("s", "1", P(), {"u": "k2"}, ["h1", "h2"]),
        stage_key("s", "1", P(), {"u": "k"}, ["h1"]),
    }
    assert base not in others and len(others) == 5


def test_item_key_is_content_addressed(tmp_path):
    # the same bytes under two names (a renamed or duplicated demo) key alike; other bytes do not
    (tmp_path / "a.dm2").write_bytes(b"same demo")
    (tmp_path / "copy of a.dm2").write_bytes(b"same demo")
    (tmp_path / "b.dm2").write_bytes(b"other demo")
    a, copy, b = (item_key("s", "1", P(), file_sha256(tmp_path / n))
                  for n in ("a.dm2", "copy of a.dm2", "b.dm2"))
    assert a == copy and a != b
    # and the stage's version and parameters are part of it
    assert item_key("s", "2", P(), file_sha256(tmp_path / "a.dm2")) != a
    assert item_key("s", "1", P(a=2), file_sha256(tmp_path / "a.dm2")) != a
