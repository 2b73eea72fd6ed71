from dataclasses import dataclass

from pipeline.keys import canonical_json, item_key, stage_key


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


def test_item_key_is_content_addressed():
    assert item_key("s", "1", P(), "abc") == item_key("s", "1", P(), "abc")
    assert item_key("s", "1", P(), "abc") != item_key("s", "1", P(), "abd")
