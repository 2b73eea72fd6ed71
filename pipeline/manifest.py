"""The manifest of a stage version: what was run, on what, and what came out.

Written last into a version folder, so a folder without a readable manifest is
never a complete version. ``verify`` checks every file it lists: a version whose
bytes changed after the run is a miss, not a result (``hashcache``: a file unchanged
since it was hashed is not read again).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from .hashcache import HashCache, checksum
from .layout import MANIFEST

FORMAT_VERSION = 1


@dataclass
class TableEntry:
    path: str  # relative to the version folder: "x.parquet" or "x/" (a folder of parts)
    rows: int
    schema: str  # pyarrow schema as text, for humans and diffs


@dataclass
class Manifest:
    stage: str
    version: str
    key: str
    code_version: str
    params: dict[str, Any]
    upstream: dict[str, str]  # upstream stage -> version
    inputs: list[dict[str, Any]] = field(default_factory=list)
    tables: dict[str, TableEntry] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)  # relpath -> sha256 of every file
    runs: dict[str, str] = field(default_factory=dict)  # gathered part relpath -> parts.run_id
    #: part relpath -> [first, last] position in ``item_order`` of the items it holds rows of
    spans: dict[str, list[int]] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    facts: dict[str, Any] = field(default_factory=dict)  # what the stage chose (ctx.record)
    recording: str | None = None
    recording_inputs: dict[str, str] | None = None  # view_reads stage -> version; None: not yet
    recording_warnings: list[str] = field(default_factory=list)
    created: str = ""
    format_version: int = FORMAT_VERSION

    def to_dict(self) -> dict[str, Any]:
        """The fields as JSON values: shallow (``asdict`` deep-copied every input of a
        corpus, 0.3 s a write at 2,560 demos), so not to be mutated."""
        out = {f.name: getattr(self, f.name) for f in _FIELDS}
        out["tables"] = {k: asdict(v) for k, v in self.tables.items()}
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Manifest:
        if data.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"manifest format {data.get('format_version')!r}, expected {FORMAT_VERSION}")
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            warnings.warn(f"manifest: ignoring unknown keys {sorted(unknown)}", stacklevel=2)
        kwargs = {k: v for k, v in data.items() if k in known}
        kwargs["tables"] = {k: TableEntry(**v) for k, v in kwargs.get("tables", {}).items()}
        return cls(**kwargs)

    def write(self, folder: Path) -> None:
        tmp = folder / (MANIFEST + ".tmp")
        tmp.write_text(json.dumps(self.to_dict(), indent=1, sort_keys=True))
        tmp.replace(folder / MANIFEST)


_FIELDS = fields(Manifest)


def item_order(m: Manifest) -> dict[str, int]:
    """The position of each distinct input (sha256) among an item stage's items: the
    order they were gathered in, which ``spans`` count in."""
    order: dict[str, int] = {}
    for inp in m.inputs:
        if "input" not in inp:  # (a named input, not a corpus file)
            order.setdefault(inp["sha256"], len(order))
    return order


def read_manifest(folder: Path) -> Manifest | None:
    """The manifest of ``folder``, or None when it is absent or unreadable."""
    try:
        return Manifest.from_dict(json.loads((folder / MANIFEST).read_text()))
    except (OSError, ValueError, TypeError, KeyError):
        return None


def checksum_files(folder: Path, known: Mapping[str, str] | None = None,
                   hashes: HashCache | None = None) -> dict[str, str]:
    """sha256 of every file under ``folder`` except the manifest, by relative path;
    ``known``: checksums already worked out (of files linked from verified items), not
    read again; ``hashes``: where the others are hashed (and remembered)."""
    known = known or {}
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.name != MANIFEST:
            rel = p.relative_to(folder).as_posix()
            out[rel] = known.get(rel) or checksum(p, hashes)
    return out


def verify(folder: Path, manifest: Manifest, hashes: HashCache | None = None) -> str | None:
    """None when every listed file is present with its checksum, else the first problem
    (``hashes``: checksums as remembered for files unchanged since; None: every file read)."""
    for rel, sha in manifest.files.items():
        p = folder / rel
        if not p.is_file():
            return f"missing file {rel}"
        if checksum(p, hashes) != sha:
            return f"checksum mismatch in {rel}"
    return None
