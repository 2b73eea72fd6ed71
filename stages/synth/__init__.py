"""Writing demos: protocol-34 .dm2 and MVD .mvd2 encoders and the synthetic corpus.

The write side of ``stages/demo/``: used by the tests (round trips, bad input),
by ``pipeline synth`` and by the embedded default corpus, never by ingest.
``corpus.py`` simulates scripted matches on the generated map ``synth1``
(``level.py``, ``items.py``, ``players.py``, ``simulate.py``) and writes them with
``dm2_writer.py`` / ``mvd2_writer.py`` from a ``demo_model.DemoModel`` of full
states, delta-encoded by ``delta_encode.py``.
"""
