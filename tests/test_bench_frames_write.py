"""What ``bench_frames_write`` found about the parquet options of ``frames``, on a real duel:
which candidates are today's bytes already, and which read back today's types and values.
(Their speed is measured by the bench, never asserted here.)"""

from __future__ import annotations

import pytest

from bench.bench_frames_write import demo_frames, run

pytestmark = pytest.mark.corpus

#: pyarrow's defaults already (page index off, PLAIN where there is no dictionary)
SAME_BYTES = {"today", "today, again (control)", "page index off (default)", "stats PLAIN"}
#: another codec, page format, encoding or physical schema
OTHER_BYTES = {"stats uncompressed", "all uncompressed", "data pages v2", "non-null elements",
               "stats uncompressed + non-null", "stats uncompressed + v2", "stats dictionary",
               "stats DELTA_BINARY_PACKED"}
OTHER_TYPE = {"non-null elements", "stats uncompressed + non-null"}  # pyarrow's type only


def test_candidates_read_back_todays_frames_or_say_not(corpus_dir):
    """On ``libq2-testduel.dm2``'s frames: ``write_page_index=False`` and PLAIN for
    ``stats`` are pyarrow's defaults, so the same bytes;
    every other option reads back the same types and values through pyarrow and polars,
    except a non-nullable list element, which pyarrow reads as ``element: int16 not null``
    (the file's ``ARROW:schema`` does not restore a list's element field), so it would
    change the contract."""
    table = demo_frames(corpus_dir / "libq2-testduel.dm2")
    assert table.num_rows > 1000
    found = run(table, rounds=1, repeats=1)["candidates"]
    assert all(found[n]["same_bytes_as_today"] for n in SAME_BYTES)
    assert not any(found[n]["same_bytes_as_today"] for n in OTHER_BYTES)
    for name, c in found.items():
        assert c["polars_type"] and c["polars_values"], name
        assert c["pyarrow_type"] == c["pyarrow_values"] == (name not in OTHER_TYPE), name
    # no compression on ``stats`` (the leaf named, as pyarrow needs) makes the file 3x or more
    assert found["stats uncompressed"]["bytes"] > 3 * found["today"]["bytes"]
