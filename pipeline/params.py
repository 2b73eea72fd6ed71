"""Parameters: typed dataclass defaults, the repo's params.toml, and ``--set``.

Each stage's params dataclass holds the types and the defaults. ``params.toml``
at the repo root lists every parameter (kept equal to the defaults by a test);
a user edits it, or passes ``--set STAGE.PARAM=VALUE`` for one run. Values are
checked against the field's type, so a typo is an error, never a silent default.
"""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from .errors import PipelineError
from .stage import Stage

REPO_PARAMS = Path(__file__).resolve().parents[1] / "params.toml"


def _coerce(stage: str, name: str, hint: Any, value: Any) -> Any:
    where = f"{stage}.{name}"
    origin = typing.get_origin(hint)
    if origin is typing.Literal:
        choices = typing.get_args(hint)
        if isinstance(value, str) and value not in choices:
            for c in choices:  # allow --set x=1 for Literal[1, 2]
                if str(c) == value:
                    return c
        if value not in choices:
            raise PipelineError(f"parameter {where}: {value!r} is not one of {', '.join(map(str, choices))}")
        return value
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null", "")):
            return None
        return _coerce(stage, name, args[0], value)
    if origin is tuple:
        args = typing.get_args(hint)
        if isinstance(value, str):
            value = [v.strip() for v in value.split(",") if v.strip()]
        if not isinstance(value, (list, tuple)):
            raise PipelineError(f"parameter {where}: expected a list, got {value!r}")
        inner = args[0] if args else str
        return tuple(_coerce(stage, name, inner, v) for v in value)
    if hint is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "1", "yes", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("false", "0", "no", "off"):
            return False
        raise PipelineError(f"parameter {where}: expected true or false, got {value!r}")
    if hint is int:
        if isinstance(value, bool):
            raise PipelineError(f"parameter {where}: expected an integer, got {value!r}")
        if isinstance(value, int):
            return value
        try:
            return int(str(value), 10)
        except ValueError:
            raise PipelineError(f"parameter {where}: expected an integer, got {value!r}") from None
    if hint is float:
        if isinstance(value, bool):
            raise PipelineError(f"parameter {where}: expected a number, got {value!r}")
        try:
            return float(value)
        except (TypeError, ValueError):
            raise PipelineError(f"parameter {where}: expected a number, got {value!r}") from None
    if hint is str:
        return str(value)
    raise PipelineError(f"parameter {where}: unsupported type {hint!r}")


def field_types(params_cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(params_cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(params_cls)}


def build_params(stage: Stage, values: Mapping[str, Any]) -> Any:
    """An instance of ``stage.params`` from raw values (unknown names are errors)."""
    types_ = field_types(stage.params)
    unknown = sorted(set(values) - set(types_))
    if unknown:
        known = ", ".join(types_) or "none"
        raise PipelineError(f"unknown parameter {stage.name}.{unknown[0]} (known: {known})")
    coerced = {k: _coerce(stage.name, k, types_[k], v) for k, v in values.items()}
    try:
        return stage.params(**coerced)
    except (TypeError, ValueError) as exc:
        raise PipelineError(f"parameters of {stage.name}: {exc}") from None


def parse_sets(sets: Iterable[str]) -> dict[str, dict[str, str]]:
    """``["cluster.waypoints=1100"]`` -> ``{"cluster": {"waypoints": "1100"}}``."""
    out: dict[str, dict[str, str]] = {}
    for s in sets:
        lhs, sep, rhs = s.partition("=")
        stage, dot, name = lhs.strip().partition(".")
        if not sep or not dot or not stage or not name:
            raise PipelineError(f"--set {s!r}: expected STAGE.PARAM=VALUE")
        out.setdefault(stage, {})[name] = rhs.strip()
    return out


def load_toml(path: Path | None) -> dict[str, dict[str, Any]]:
    if path is None:
        return {}
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise PipelineError(f"params file {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise PipelineError(f"params file {path}: {exc}") from None


INPUTS = "inputs"  # params.toml section of default folders per named input, not a stage


def toml_inputs(toml: Mapping[str, Any]) -> dict[str, list[Path]]:
    """``[inputs] maps = ["~/q2/baseq2"]`` -> ``{"maps": [Path(...)]}``."""
    section = toml.get(INPUTS, {})
    if not isinstance(section, Mapping):
        raise PipelineError(f"params file: [{INPUTS}] must be a table of NAME = [folders]")
    out = {}
    for name, dirs in section.items():
        dirs = [dirs] if isinstance(dirs, str) else dirs
        if not isinstance(dirs, list) or not all(isinstance(d, str) for d in dirs):
            raise PipelineError(f"params file: {INPUTS}.{name} must be a folder or a list of folders")
        out[name] = [Path(d).expanduser() for d in dirs]
    return out


def resolve(stages: Iterable[Stage], toml: Mapping[str, Mapping[str, Any]],
            sets: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Effective params instance per stage: defaults < params.toml < --set."""
    stages = list(stages)
    names = {s.name for s in stages}
    for src, label in ((toml, "params file"), (sets, "--set")):
        for stage in src:
            if stage == INPUTS and src is toml:
                continue
            if stage not in names:
                raise PipelineError(f"{label}: unknown stage {stage!r} (stages: {', '.join(s.name for s in stages)})")
    out = {}
    for s in stages:
        values = dict(toml.get(s.name, {}))
        values.update(sets.get(s.name, {}))
        out[s.name] = build_params(s, values)
    return out


def to_toml(stages: Iterable[Stage]) -> str:
    """params.toml text with every parameter at its default."""
    lines = ["# Parameters of every stage, at their defaults. Edit here, or override one run",
             "# with `pipeline run --set STAGE.PARAM=VALUE`. docs/parameters.md says how.", ""]
    for s in stages:
        lines.append(f"[{s.name}]")
        for f in dataclasses.fields(s.params):
            lines.append(f"{f.name} = {_toml_value(getattr(s.params(), f.name))}")
        lines.append("")
    return "\n".join(lines)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if v is None:
        return '"none"'
    raise TypeError(f"cannot write {v!r} to toml")
