"""A corpus run over bad demos: it finishes, keeps what decoded, and says what failed where."""

from __future__ import annotations

from pipeline.executor import ExecutorSpec
from pipeline.runner import RunOptions, Runner

import stages
from stages.synth.corpus import write_corpus


def test_bad_demos_are_reported_with_offsets_and_do_not_stop_the_run(tmp_path):
    corpus = tmp_path / "corpus"
    good = write_corpus(corpus, demos=2, frames=60)
    data = good[1].read_bytes()
    good[1].unlink()
    (corpus / "cut.dm2").write_bytes(data[: len(data) // 2])
    (corpus / "text.dm2").write_text("not a demo at all\n")
    opts = RunOptions(warehouse=tmp_path / "wh", corpus=corpus, quiet=True,
                      executor=ExecutorSpec("process", 1))
    [res] = Runner(stages.STAGES, opts, echo=lambda s: None).run(["ingest"])
    assert res.state == "ran"
    assert res.rows["demos"] == 3 and res.rows["errors"] == 2
    cut = next(w for w in res.warnings if "cut.dm2" in w)
    assert cut.startswith(f"{corpus / 'cut.dm2'}: partial at byte ")
    offset = int(cut.split("at byte ")[1].split(":")[0])
    assert 0 < offset <= len(data) // 2
    assert any(w.startswith(f"{corpus / 'text.dm2'}: error at byte 0:") for w in res.warnings)
    assert res.warnings[-1].startswith("1 of 3 demos ok")
    # the frames before the cut are kept: more than the good demo alone has
    assert res.rows["frames"] > 60
