"""Toy stages for framework tests: they know nothing of Quake, like the framework."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pipeline.stage import Item, Stage

NUMBERS = pa.schema([pa.field("file", pa.string()), pa.field("i", pa.int64()), pa.field("value", pa.float64())])
SCALED = pa.schema([pa.field("i", pa.int64()), pa.field("value", pa.float64())])
TOTAL = pa.schema([pa.field("total", pa.float64()), pa.field("n", pa.int64())])


@dataclass(frozen=True)
class LoadParams:
    offset: float = 0.0


def load_item(item: Item, params: LoadParams) -> dict[str, pa.Table]:
    """Parse one text file of whitespace-separated numbers."""
    if os.environ.get("TOY_SLOW_ITEMS"):
        time.sleep(float(os.environ["TOY_SLOW_ITEMS"]))
    values = np.array(Path(item.path).read_text().split(), dtype=float) + params.offset
    return {"numbers": pa.table({"file": [item.sha256] * len(values), "i": np.arange(len(values)),
                                 "value": values})}


@dataclass(frozen=True)
class ScaleParams:
    factor: float = 2.0
    seed: int = 0


def scale(ctx, params: ScaleParams) -> dict[str, pa.Table]:
    t = ctx.table("load", "numbers")
    if os.environ.get("TOY_SLOW_SCALE"):
        time.sleep(float(os.environ["TOY_SLOW_SCALE"]))
    t = t.sort_by([("file", "ascending"), ("i", "ascending")])
    ctx.write_file("note.txt", f"factor {params.factor}\n")
    return {"scaled": pa.table({"i": t["i"], "value": pc.multiply(t["value"], params.factor)})}


@dataclass(frozen=True)
class SumParams:
    pass


def total(ctx, params: SumParams) -> dict[str, pa.Table]:
    t = ctx.table("scale", "scaled")
    if len(t) == 0:
        ctx.warn("nothing to sum")
    return {"total": pa.table({"total": [float(pc.sum(t["value"]).as_py() or 0.0)], "n": [len(t)]})}


def square(x: int) -> int:
    return x * x


STAGES = (
    Stage(name="load", version="1", params=LoadParams, outputs={"numbers": NUMBERS},
          run_item=load_item, corpus_patterns=("*.txt",)),
    Stage(name="scale", version="1", params=ScaleParams, outputs={"scaled": SCALED},
          upstream=("load",), run=scale, files={"note": "note.txt"}),
    Stage(name="sum", version="1", params=SumParams, outputs={"total": TOTAL},
          upstream=("scale",), run=total),
)


def write_corpus(folder: Path, n: int = 4) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for k in range(n):
        (folder / f"f{k}.txt").write_text(" ".join(str(k * 10 + j) for j in range(5)))
    return folder


def default_corpus(folder: Path) -> Path:
    """The toy's embedded corpus, for ``pipeline run --embedded``."""
    return write_corpus(Path(folder))


def add_commands(app) -> None:
    """The toy's own command and help text, as a project adds them to the framework's CLI."""
    app.info.help = "Toy numbers, summed."

    @app.command()
    def hello(name: str = "toy") -> None:
        """Say hello.

        Example: pipeline hello --name you
        """
        print(f"hello {name}")
