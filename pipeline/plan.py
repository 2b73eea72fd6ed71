"""Which stages a run touches, in which order. Pure: no I/O, unit-tested alone.

    targets = {cluster}
    ingest -> extract -> cluster -> graph        plan = [ingest, extract, cluster]

The plan is a depth-first post-order over the upstream graph from the targets,
so every stage comes after everything it reads. No targets means every stage
declared ``default`` (opt-in stages run only when named).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

from .errors import PipelineError
from .stage import Stage


def registry(stages: Iterable[Stage]) -> dict[str, Stage]:
    reg: dict[str, Stage] = {}
    for s in stages:
        if s.name in reg:
            raise ValueError(f"stage {s.name} declared twice")
        reg[s.name] = s
    for s in reg.values():
        for u in s.upstream:
            if u not in reg:
                raise ValueError(f"stage {s.name}: unknown upstream {u}")
    return reg


def plan(reg: Mapping[str, Stage], targets: Sequence[str]) -> list[str]:
    """Stages needed for ``targets`` (all default stages when empty), upstream first."""
    for t in targets:
        if t not in reg:
            raise PipelineError(f"unknown stage {t!r} (stages: {', '.join(reg)})")
    order: list[str] = []
    visiting: set[str] = set()

    def visit(name: str) -> None:
        if name in order:
            return
        if name in visiting:
            raise ValueError(f"cycle through stage {name}")
        visiting.add(name)
        for u in reg[name].upstream:
            visit(u)
        visiting.discard(name)
        order.append(name)

    for t in targets or [name for name, s in reg.items() if s.default]:
        visit(t)
    return order


def downstream(reg: Mapping[str, Stage], name: str) -> list[str]:
    """Stages that read ``name`` directly or indirectly, in plan order."""
    out: list[str] = []
    for s in plan(reg, list(reg)):
        if s != name and any(u == name or u in out for u in reg[s].upstream):
            out.append(s)
    return out
