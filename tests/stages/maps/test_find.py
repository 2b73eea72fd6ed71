"""Locating maps: loose maps/<name>.bsp, then <name>.bsp, then pak entries, first hit wins."""

from __future__ import annotations

from stages.maps.find import locate

from bspwriter import write_pak


def _files(tmp_path, spec: dict[str, bytes]):
    out = []
    for rel, data in spec.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
        out.append(p)
    return out


def test_order_maps_folder_then_loose_then_pak(tmp_path):
    files = _files(tmp_path, {
        "baseq2/pak0.pak": write_pak([("maps/q2dm1.bsp", b"pak"), ("maps/q2dm2.bsp", b"pak"),
                                      ("maps/q2dm3.bsp", b"pak")]),
        "extra/q2dm1.bsp": b"loose", "extra/q2dm2.bsp": b"loose",
        "baseq2/maps/q2dm1.bsp": b"maps",
    })
    found, errors = locate(["q2dm1", "q2dm2", "q2dm3", "q2dm9"], files)
    assert errors == []
    assert found["q2dm1"].read() == b"maps"      # 1. maps/<name>.bsp, though listed last
    assert found["q2dm2"].read() == b"loose"     # 2. <name>.bsp
    assert found["q2dm3"].read() == b"pak"       # 3. inside the pak
    assert found["q2dm3"].member_name == "maps/q2dm3.bsp" and found["q2dm3"].base == 12 + 6
    assert "q2dm9" not in found                  # missing: simply absent


def test_case_insensitive_and_backslashes(tmp_path):
    files = _files(tmp_path, {"Q2/PAK0.PAK": write_pak([("MAPS\\Base1.BSP", b"x")]),
                              "Q2/MAPS/Q2DM1.BSP": b"y"})
    found, _ = locate(["base1", "q2dm1"], files)
    assert found["base1"].read() == b"x" and found["q2dm1"].read() == b"y"
    assert found["base1"].map == "base1"  # the demo's spelling is kept


def test_paks_in_order_first_entry_wins(tmp_path):
    files = _files(tmp_path, {
        "a/pak0.pak": write_pak([("maps/m.bsp", b"first"), ("maps/m.bsp", b"dup")]),
        "b/pak1.pak": write_pak([("maps/m.bsp", b"second")]),
    })
    found, _ = locate(["m"], files)
    assert found["m"].read() == b"first"


def test_bad_pak_reported_next_pak_used(tmp_path):
    files = _files(tmp_path, {"a/bad.pak": b"NOTAPAKATALL", "b/good.pak": write_pak([("maps/m.bsp", b"ok")])})
    found, errors = locate(["m"], files)
    assert found["m"].read() == b"ok"
    assert len(errors) == 1 and errors[0].path.endswith("bad.pak") and errors[0].offset == 0


def test_paks_not_opened_once_everything_is_found(tmp_path):
    files = _files(tmp_path, {"maps/m.bsp": b"loose", "z/bad.pak": b"garbage"})
    found, errors = locate(["m"], files)
    assert found["m"].read() == b"loose" and errors == []  # the bad pak was never read


def test_no_files_or_no_names(tmp_path):
    assert locate(["m"], []) == ({}, [])
    assert locate([], _files(tmp_path, {"m.bsp": b"x"})) == ({}, [])
