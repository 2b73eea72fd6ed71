"""Pickup tasks of the synthetic task demos, and the line that names a task in a demo.

As in the 2004 paper's experiments (Thurau et al., section 3: tasks on one map,
mainly item pickup sequences, each run from several spawn points), a task is
an ordered sequence of 1-3 item spots of ``synth1``. The performer prints the
task at the start of every repeat as one server print (``svc_print``, level
``TASK_PRINT_LEVEL``); ingest keeps it as an ``events`` row of kind ``print``
whose ``text`` :func:`parse_task_line` reads back, e.g.::

    task 3 repeat 1 spawn 4: Railgun > Body Armor > Health

``task`` and ``repeat`` count from 0; ``spawn`` is the index into
``level.SPAWNS``; the items are the names their pickups show (CS_ITEMS: the
Mega Health shows as ``Health``). The print arrives just before the repeat's
first frame, so ingest files it under the frame before (-1 for the demo's first).

Only spots a fresh spawn can take, in order, make tasks (plain Health is
refused at 100 health; an armor is refused after a better one filled it), and
the items of one task have distinct names, so a task is its item sequence.
"""

from __future__ import annotations

import re
from typing import NamedTuple

import numpy as np

from stages.demo.protocol import PRINT_HIGH

from .items import ITEM_KINDS
from .level import ITEM_SPOTS

TASK_LINE = "task {task} repeat {repeat} spawn {spawn}: {items}\n"
ITEM_SEP = " > "
TASK_PRINT_LEVEL = PRINT_HIGH
MAX_ITEMS = 3
_LINE_RE = re.compile(r"task (\d+) repeat (\d+) spawn (\d+): (.+)")


class TaskLine(NamedTuple):
    task: int
    repeat: int
    spawn: int
    items: tuple[str, ...]


def format_task_line(task: int, repeat: int, spawn: int, items: tuple[str, ...] | list[str]) -> str:
    """The print that starts repeat ``repeat`` of task ``task`` (module docstring)."""
    return TASK_LINE.format(task=task, repeat=repeat, spawn=spawn, items=ITEM_SEP.join(items))


def parse_task_line(text: str | None) -> TaskLine | None:
    """A print's text as a :class:`TaskLine`, or None when it is not a task line."""
    m = _LINE_RE.fullmatch((text or "").strip())
    if m is None:
        return None
    return TaskLine(int(m[1]), int(m[2]), int(m[3]), tuple(m[4].split(ITEM_SEP)))


def task_items(spots: list[int] | tuple[int, ...]) -> tuple[str, ...]:
    """The pickup names of item spots ``spots``."""
    return tuple(ITEM_KINDS[ITEM_SPOTS[s].item].item for s in spots)


def feasible(spots: list[int] | tuple[int, ...]) -> bool:
    """Whether a fresh spawn takes every spot, in order, and their names differ."""
    from .players import Player

    if not 1 <= len(spots) <= MAX_ITEMS or len(set(task_items(spots))) != len(spots):
        return False
    p = Player(0, np.random.default_rng(0))
    return all(p.pick_up(s) for s in spots)


def draw_tasks(rng: np.random.Generator, n: int) -> list[tuple[int, ...]]:
    """``n`` feasible tasks with distinct item sequences, 1-3 spots each (uniform lengths)."""
    tasks: list[tuple[int, ...]] = []
    seen: set[tuple[str, ...]] = set()
    for _ in range(1000 * n):
        if len(tasks) == n:
            break
        k = int(rng.integers(1, MAX_ITEMS + 1))
        spots = tuple(int(s) for s in rng.choice(len(ITEM_SPOTS), k, replace=False))
        if feasible(spots) and task_items(spots) not in seen:
            tasks.append(spots)
            seen.add(task_items(spots))
    if len(tasks) < n:
        raise ValueError(f"cannot draw {n} distinct tasks on this map")
    return tasks
