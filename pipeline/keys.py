"""Cache keys: what makes two runs of a stage the same run.

A stage's key is the sha256 of canonical JSON (sorted keys, no whitespace) of
its name, declared code version, canonical parameters and the keys of its
upstream outputs; an item stage adds the sorted content hashes of the corpus.
Nothing else (paths, times, hosts) enters a key, so renaming a corpus folder
or moving a warehouse changes nothing.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

KEY_FORMAT = 2  # bump to invalidate every key (a change to this module's rules)
_CHUNK = 1 << 20


def canonical_json(obj: Any) -> str:
    """JSON with sorted keys and no whitespace; tuples become lists."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False, default=_default)


def _default(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot key a {type(obj).__name__}")


def dict_hash(obj: Any) -> str:
    return hashlib.sha256(canonical_json(obj).encode()).hexdigest()


def params_dict(params: Any) -> dict[str, Any]:
    """Canonical parameter dict of a params dataclass instance."""
    return json.loads(canonical_json(dataclasses.asdict(params)))


def stage_key(name: str, version: str, params: Any, upstream: Mapping[str, str],
              inputs: Iterable[str] = ()) -> str:
    """Key of one stage run. ``upstream`` maps upstream stage -> its key;
    ``inputs`` are content hashes of input files (order-insensitive, duplicates collapse)."""
    return dict_hash({
        "format": KEY_FORMAT,
        "stage": name,
        "version": version,
        "params": params_dict(params),
        "upstream": dict(upstream),
        "inputs": sorted(set(inputs)),
    })


def item_key(name: str, version: str, params: Any, content_sha256: str) -> str:
    """Key of one item (one corpus file) of an item stage."""
    return item_keys(name, version, params, [content_sha256])[content_sha256]


def item_keys(name: str, version: str, params: Any, content_sha256s: Iterable[str]) -> dict[str, str]:
    """``item_key`` of each of many items (the parameters made canonical once, not per item)."""
    base = {"format": KEY_FORMAT, "stage": name, "version": version, "params": params_dict(params)}
    return {sha: dict_hash(dict(base, item=sha)) for sha in content_sha256s}


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def version_name(key: str) -> str:
    """Folder name of a version: a key prefix long enough never to collide in practice."""
    return key[:16]
