"""The keys of a plan, and whether the warehouse already holds each of them.

``compute_keys`` turns the stages of a plan into ``Planned`` entries (params,
key, the input files behind the key); ``complete_version`` says whether a
version with that key is complete and intact, and ``why_stale`` why the newest
version is not it (cheapest reason first, as ``status`` reports it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import items as itm
from .errors import PipelineError
from .hashcache import HashCache
from .keys import params_dict, stage_key, version_name
from .layout import Warehouse
from .manifest import Manifest, read_manifest, verify
from .stage import Stage


@dataclass
class Planned:
    stage: Stage
    params: Any
    key: str
    inputs: list[dict[str, Any]]  # item stages: [{path, sha256, size}]
    named: dict[str, list[dict[str, Any]]] = field(default_factory=dict)  # declared inputs

    @property
    def version(self) -> str:
        return version_name(self.key)


def compute_keys(stages: Mapping[str, Stage], names: Sequence[str], params: Mapping[str, Any],
                 corpus: Path | None, hashes: HashCache,
                 named_dirs: Mapping[str, Sequence[Path]] | None = None) -> dict[str, Planned]:
    """Key of every planned stage, upstream first. Pure but for hashing the inputs.

    Declared named inputs (``Stage.inputs``) enter the key as ``name:sha256`` of
    every file found in their folders, so a stage without them keys as before.
    """
    out: dict[str, Planned] = {}
    for name in names:
        st = stages[name]
        inputs: list[dict[str, Any]] = []
        if st.run_item is not None:
            if corpus is None:
                raise PipelineError("no corpus: pass --corpus DIR")
            for p in itm.discover(corpus, st.corpus_patterns):
                sha, size = hashes.sha256(p)
                inputs.append({"path": str(p), "sha256": sha, "size": size})
        named: dict[str, list[dict[str, Any]]] = {}
        for input_name, patterns in st.inputs.items():
            found = itm.discover_all((named_dirs or {}).get(input_name, ()), patterns)
            named[input_name] = [dict(zip(("path", "sha256", "size"), (str(f), *hashes.sha256(f))))
                                 for f in found]
        up = {u: out[u].key for u in st.upstream}
        hashes_in = [i["sha256"] for i in inputs]
        hashes_in += [f"{n}:{i['sha256']}" for n, files in named.items() for i in files]
        key = stage_key(name, st.version, params[name], up, hashes_in)
        out[name] = Planned(st, params[name], key, inputs, named)
    return out


def complete_version(wh: Warehouse, p: Planned,
                     hashes: HashCache | None = None) -> tuple[Manifest | None, str]:
    """The manifest of a trustworthy version for ``p``, else None and why not (``hashes``:
    as for ``manifest.verify``)."""
    folder = wh.version_dir(p.stage.name, p.version)
    if not folder.exists():
        return None, why_stale(wh, p)
    m = read_manifest(folder)
    if m is None or m.key != p.key:
        return None, "incomplete version"
    problem = verify(folder, m, hashes)
    if problem:
        return None, problem
    return m, "up to date"


def why_stale(wh: Warehouse, p: Planned) -> str:
    """Why the newest version of the stage is not this one (cheapest reason first)."""
    latest = wh.latest_version(p.stage.name)
    m = read_manifest(wh.version_dir(p.stage.name, latest)) if latest else None
    if m is None:
        return "never run"
    if m.code_version != p.stage.version:
        return f"code version {m.code_version} -> {p.stage.version}"
    if m.params != params_dict(p.params):
        changed = sorted(k for k in set(m.params) | set(params_dict(p.params))
                         if m.params.get(k) != params_dict(p.params).get(k))
        return "params changed: " + ", ".join(changed)
    if p.stage.run_item is not None:
        return "corpus changed"
    return "upstream changed"
