"""Run a plan of stages against a warehouse: the framework's core loop.

For each planned stage, upstream first: compute its key from its code version,
parameters and upstream keys (item stages: the corpus content hashes); if a
version with that key is complete and its checksums hold, it is *cached*;
otherwise the stage *runs* into ``_tmp/`` and the folder is renamed into place
with its manifest written last. A stage never learns any of this.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from .schema import conform

from . import items as itm
from .context import WarehouseContext
from .errors import DiskFull, no_space
from .executor import ExecutorSpec, as_completed, open_executor
from .hashcache import HashCache
from .keys import item_keys, params_dict
from .layout import RECORDING, TABLE_FILE, Warehouse
from .lock import warehouse_lock
from .manifest import Manifest, TableEntry, checksum_files, read_manifest
from .params import load_toml, parse_sets, resolve, toml_inputs
from .plan import plan, registry
from .progress import Progress
from .stage import Item, Stage
from .versions import Planned, complete_version, compute_keys


@dataclass
class RunOptions:
    warehouse: Path
    corpus: Path | None = None
    sets: Sequence[str] = ()
    params_file: Path | None = None
    force: bool = False
    executor: ExecutorSpec = field(default_factory=ExecutorSpec)
    quiet: bool = False
    wait_s: float = 0.0
    recordings: bool = True
    verify: bool = False  # hash every file checked, not only those changed since (--verify)
    inputs: Mapping[str, Sequence[Path]] = field(default_factory=dict)  # named input -> folders


@dataclass
class StageResult:
    name: str
    state: str  # ran | cached
    version: str
    reason: str
    rows: dict[str, int]
    seconds: float
    warnings: list[str]

    def summary(self) -> str:
        rows = ", ".join(f"{k}={v:,}" for k, v in self.rows.items())
        return f"{self.name:<9} {self.state:<6} {self.version}  {self.seconds:7.2f} s  {rows}"


class Runner:
    def __init__(self, stages: Sequence[Stage], opts: RunOptions,
                 default_corpus: Callable[[Path], Path] | None = None,
                 echo: Callable[[str], None] = print) -> None:
        self.stages = registry(stages)
        self.opts = opts
        self.wh = Warehouse(opts.warehouse)
        self.default_corpus = default_corpus
        self.echo = echo
        self.progress = Progress(quiet=opts.quiet)
        self._hashes: HashCache | None = None
        self._at = "run"  # the stage (or its recording) being written: named if the disk fills

    @property
    def hashes(self) -> HashCache:
        """Checksums of the warehouse's and the corpus's files, as remembered (every file
        hashed again with ``--verify``); the caller saves them."""
        if self._hashes is None:
            self._hashes = HashCache(self.wh.filehash, trust=not self.opts.verify)
        return self._hashes

    # -- planning ---------------------------------------------------------
    def resolve_corpus(self, embedded: bool) -> Path | None:
        if self.opts.corpus is not None:
            return self.opts.corpus.expanduser().resolve()
        if not embedded:
            last = read_state(self.wh).get("corpus")
            if last:
                return Path(last)
        if self.default_corpus is None:
            return None
        return self.default_corpus(self.wh.root / "_synth")

    def params(self) -> dict[str, Any]:
        """Effective params of every stage; bad names or values are errors here, before any work."""
        return resolve(self.stages.values(), load_toml(self.opts.params_file), parse_sets(self.opts.sets))

    def input_dirs(self, reuse_last: bool = False) -> dict[str, list[Path]]:
        """Folders of each named input: the run's options, else the params file's
        ``[inputs]``, else (``reuse_last``, as the corpus is reused) the last run's."""
        dirs = ({k: [Path(d) for d in v] for k, v in read_state(self.wh).get("inputs", {}).items()}
                if reuse_last else {})
        dirs.update(toml_inputs(load_toml(self.opts.params_file)))
        dirs.update({k: [Path(d).expanduser().resolve() for d in v]
                     for k, v in self.opts.inputs.items() if v})
        return dirs

    def planned(self, targets: Sequence[str], corpus: Path | None,
                dirs: Mapping[str, Sequence[Path]] | None = None) -> dict[str, Planned]:
        names = plan(self.stages, targets)
        params = self.params()
        return compute_keys(self.stages, names, params, corpus, self.hashes,
                            self.input_dirs(reuse_last=self.opts.corpus is None)
                            if dirs is None else dirs)

    # -- running ----------------------------------------------------------
    def run(self, targets: Sequence[str], embedded: bool = False) -> list[StageResult]:
        self._at = "run"
        try:
            self.wh.root.mkdir(parents=True, exist_ok=True)
            with warehouse_lock(self.wh.lock, self.opts.wait_s):
                try:
                    return self._run(targets, embedded)
                except OSError as exc:
                    if no_space(exc):  # no half-written folder left (we hold the lock)
                        shutil.rmtree(self.wh.tmp, ignore_errors=True)
                    raise
                finally:
                    self.hashes.save()
        except OSError as exc:  # a full disk: one line
            if not no_space(exc):
                raise
            raise DiskFull(self._at, exc.filename or self.wh.root) from None

    def _run(self, targets: Sequence[str], embedded: bool) -> list[StageResult]:
        shutil.rmtree(self.wh.tmp, ignore_errors=True)  # we hold the lock: all of it is stale
        plan(self.stages, targets)
        self.params()
        corpus = self.resolve_corpus(embedded)
        dirs = self.input_dirs(reuse_last=self.opts.corpus is None and not embedded)
        todo = self.planned(targets, corpus, dirs)
        self.hashes.save()  # (the corpus's hashes, kept even if this run is killed)
        write_state(self.wh, {"corpus": str(corpus) if corpus else None, "sets": list(self.opts.sets),
                              "params_file": str(self.opts.params_file or ""),
                              "inputs": {k: [str(d) for d in v] for k, v in dirs.items()}})
        results = []
        forced = set(targets or todo) if self.opts.force else set()
        folders: dict[str, Path] = {}
        for name, p in todo.items():
            self._at = name
            res = self._stage(p, todo, folders, force=name in forced)
            folders[name] = self.wh.version_dir(name, p.version)
            results.append(res)
            self.echo(res.summary())
            for w in res.warnings:
                self.echo(f"{'':<9} warning: {w}")
        if self.opts.recordings:
            self._record_all(todo, folders)
        return results

    def _stage(self, p: Planned, todo: Mapping[str, Planned], folders: Mapping[str, Path],
               force: bool) -> StageResult:
        t0 = time.perf_counter()
        m, reason = (None, "forced") if force else complete_version(self.wh, p, self.hashes)
        if m is not None:
            set_latest(self.wh, p.stage.name, p.version)
            rows = {k: v.rows for k, v in m.tables.items()}
            return StageResult(p.stage.name, "cached", p.version, reason, rows,
                               time.perf_counter() - t0, [])
        tmp = self.wh.tmp / f"{p.stage.name}-{p.version}-{os.getpid()}"
        tmp.mkdir(parents=True)
        ctx = self._context(p, todo, folders, tmp)
        timings: dict[str, float] = {}
        t_run = time.perf_counter()
        gather = None
        if p.stage.run_item is not None:
            rows, inputs, gather = self._run_items(p, tmp, ctx)
        else:
            rows, inputs = self._run_tables(p, tmp, ctx), []
        inputs += [dict(i, input=n) for n, files in p.named.items() for i in files]
        timings["run_s"] = time.perf_counter() - t_run
        timings["total_s"] = time.perf_counter() - t0
        manifest = Manifest(
            stage=p.stage.name, version=p.version, key=p.key, code_version=p.stage.version,
            params=params_dict(p.params),
            upstream={u: folders[u].name for u in p.stage.upstream},
            inputs=inputs,
            tables={name: TableEntry(path=_table_rel(tmp, name), rows=rows[name],
                                     schema=str(schema)) for name, schema in p.stage.outputs.items()},
            files=checksum_files(tmp, gather.checksums() if gather else None, self.hashes),
            runs=gather.runs() if gather else {}, spans=gather.spans() if gather else {},
            timings=timings, warnings=ctx.warnings,
            facts=ctx.facts,
            created=datetime.now(timezone.utc).isoformat(timespec="seconds"))
        manifest.write(tmp)
        final = self.wh.version_dir(p.stage.name, p.version)
        if final.exists():
            shutil.rmtree(final)
        final.parent.mkdir(parents=True, exist_ok=True)
        os.rename(tmp, final)
        # the files this run wrote or linked, remembered last: after the links (which moved
        # their ctimes), and long enough after most writes for their stats to be trusted
        linked = set(gather.checksums()) if gather else set()
        for rel, sha in manifest.files.items():
            self.hashes.remember(final / rel, sha, linked=rel in linked)
        for path, sha, then in gather.written if gather else ():
            self.hashes.remember(path, sha, then)
        set_latest(self.wh, p.stage.name, p.version)
        return StageResult(p.stage.name, "ran", p.version, reason, rows,
                           time.perf_counter() - t0, ctx.warnings)

    def _context(self, p: Planned, todo: Mapping[str, Planned], folders: Mapping[str, Path],
                 own_dir: Path, view: bool = False) -> WarehouseContext:
        """What stage ``p`` may read: its upstream (direct or not), in a view also its
        ``view_reads`` that this run holds; their params; its named inputs."""
        readable = folders_with_transitive(self.stages, p.stage.name, folders)
        if view:
            readable.update({v: folders[v] for v in p.stage.view_reads if v in folders})
        params = {u: todo[u].params for u in readable if u in todo}
        named = {n: [Item(Path(i["path"]), i["sha256"], i["size"]) for i in files]
                 for n, files in p.named.items()}
        return WarehouseContext(self.stages, readable, p.stage.name, own_dir, self.opts.executor,
                                params, named)

    def _run_tables(self, p: Planned, tmp: Path, ctx: WarehouseContext) -> dict[str, int]:
        with self.progress.task(f"{p.stage.name}: running"):
            tables = p.stage.run(ctx, p.params)
        missing = set(p.stage.outputs) - set(tables)
        extra = set(tables) - set(p.stage.outputs)
        if missing or extra:
            raise RuntimeError(f"stage {p.stage.name} returned tables {sorted(tables)}, "
                               f"declared {sorted(p.stage.outputs)}")
        rows = {}
        for name, schema in p.stage.outputs.items():
            table = conform(tables[name], schema, f"{p.stage.name}.{name}")
            pq.write_table(table, tmp / TABLE_FILE.format(table=name), **itm.write_options(schema))
            rows[name] = table.num_rows
        return rows

    def _run_items(self, p: Planned, tmp: Path, ctx: WarehouseContext):
        st, wh = p.stage, self.wh
        unique: dict[str, dict[str, Any]] = {}
        for inp in p.inputs:
            unique.setdefault(inp["sha256"], inp)
        keys = item_keys(st.name, st.version, p.params, unique)
        metas: dict[str, dict[str, Any]] = {}
        todo = []
        for sha, inp in unique.items():
            meta = itm.read_item_meta(wh.item_dir(st.name, keys[sha]), self.hashes)
            if meta is None:
                todo.append(inp)
            else:
                metas[sha] = meta
        gather = _Gather(st, tmp, list(unique), keys, wh, metas, self.hashes)
        total = sum(i["size"] for i in todo)
        if todo:
            with open_executor(self.opts.executor, len(todo)) as ex, \
                    self.progress.bytes(f"{st.name}: {len(todo)} files", total) as bar:
                futs = {ex.submit(itm.run_item_job, st, p.params,
                                  Item(Path(i["path"]), i["sha256"], i["size"]),
                                  str(wh.item_dir(st.name, keys[i["sha256"]])), str(wh.tmp)): i
                        for i in todo}
                gather.ready()  # the cached items before the first new one
                for fut in _as_completed(futs):
                    inp = futs[fut]
                    try:
                        fut.result()
                        published = True
                    except Exception as exc:  # a bug in the stage: keep going, say so
                        if no_space(exc):  # (not the item's fault: the run stops)
                            raise
                        ctx.warn(f"{inp['path']}: {type(exc).__name__}: {exc}")
                        published = False  # (its folder, if any, is an older, rejected one)
                    gather.done(inp["sha256"], published)
                    bar.advance(inp["size"])
        rows = gather.close()
        ctx.warnings[:0] = [f"{len(todo)} of {len(unique)} files parsed, "
                            f"{len(unique) - len(todo)} from cache"] if unique else []
        if st.summarize is not None:
            st.summarize(ctx, p.params)
        inputs = [dict(i, item_key=keys[i["sha256"]], cached=i not in todo) for i in p.inputs]
        return rows, inputs, gather

    def _record_all(self, todo: Mapping[str, Planned], folders: Mapping[str, Path]) -> None:
        """Recordings, once every table of the run exists (views may read later stages).

        A version is recorded when it has never been, or when a stage its view reads
        (``view_reads``) is now another version: the view is redrawn, nothing recomputed.
        """
        for name, p in todo.items():
            if p.stage.log is None:
                continue
            folder = folders[name]
            m = read_manifest(folder)
            views_of = {v: folders[v].name for v in p.stage.view_reads if v in folders}
            if m is None or m.recording_inputs == views_of:
                continue
            self._at = f"{name} recording"
            with self.progress.task(f"{name}: recording"):
                warning = self._record(p, m, folder, self._context(p, todo, folders, folder, view=True))
            m.recording_inputs = views_of
            m.write(folder)
            if warning:
                self.echo(f"{name:<9} warning: {warning}")

    def _record(self, p: Planned, m: Manifest, folder: Path, ctx: WarehouseContext) -> str | None:
        """Write ``<stage>.rrd`` into a complete version and list it in ``m``; a failure
        is returned as a warning (a recording never costs the tables)."""
        from .recording import Recording

        name = RECORDING.format(stage=p.stage.name)
        t0 = time.perf_counter()
        try:
            rec = Recording.create(p.stage.name, folder / name)
            try:
                p.stage.log(ctx, rec, p.params)
            finally:
                rec.save()
        except Exception as exc:  # the views' boundary: report, keep the tables
            (folder / name).unlink(missing_ok=True)
            if no_space(exc):  # (not the view's fault: the run stops, the next one records)
                raise
            m.files.pop(name, None)
            m.recording = None
            m.recording_warnings = [f"recording failed: {type(exc).__name__}: {exc}"]
            return m.recording_warnings[0]
        m.recording = name
        m.files[name] = self.hashes.sha256(folder / name)[0]
        m.timings["log_s"] = time.perf_counter() - t0
        m.recording_warnings = list(ctx.warnings)
        return None


def _as_completed(futs):
    """The order items finish in (a seam: tests replay other orders)."""
    return as_completed(futs)


def _table_rel(folder: Path, name: str) -> str:
    return TABLE_FILE.format(table=name) if (folder / TABLE_FILE.format(table=name)).exists() else f"{name}/"


def folders_with_transitive(stages: Mapping[str, Stage], name: str,
                            folders: Mapping[str, Path]) -> dict[str, Path]:
    """Version folders of every stage upstream of ``name``, direct or not."""
    out, stack = {}, list(stages[name].upstream)
    while stack:
        u = stack.pop()
        if u not in out:
            out[u] = folders[u]
            stack.extend(stages[u].upstream)
    return out


def set_latest(wh: Warehouse, stage: str, version: str) -> None:
    f = wh.latest_file(stage)
    tmp = f.with_name(f".latest.{os.getpid()}")
    tmp.write_text(version + "\n")
    tmp.replace(f)


def read_state(wh: Warehouse) -> dict[str, Any]:
    try:
        return json.loads(wh.state.read_text())
    except (OSError, ValueError):
        return {}


def write_state(wh: Warehouse, state: dict[str, Any]) -> None:
    tmp = wh.state.with_name(f".state.{os.getpid()}")
    tmp.write_text(json.dumps(state, indent=1))
    tmp.replace(wh.state)


class _Gather:
    """The items' tables into the stage's parts, in corpus order, each item as soon as it
    and every item before it are done: with a pool of workers the gather overlaps their
    work instead of following it (the parts are the same, whatever order jobs end in)."""

    def __init__(self, st: Stage, tmp: Path, order: list[str], keys: Mapping[str, str],
                 wh: Warehouse, metas: dict[str, dict[str, Any]], hashes: HashCache) -> None:
        self.st, self.order, self.keys, self.wh, self.metas = st, order, keys, wh, metas
        #: the files of the items this run published: (path, sha256, (inode, size, mtime_ns)
        #: as its worker wrote it)
        self.written: list[tuple[Path, str, list[int]]] = []
        self.finished = set(metas)  # cached, or their jobs ended (published or not)
        self.next = 0
        self.rows = {name: 0 for name in st.outputs}
        reuse = _previous_runs(wh, st)
        self.writers = {name: itm.PartWriter(tmp / name, schema, reuse.get(name), hashes.holds)
                        for name, schema in st.outputs.items()}

    def done(self, sha: str, published: bool = True) -> None:
        """The job of ``sha`` ended: its item is read if it was ``published``."""
        folder = self.wh.item_dir(self.st.name, self.keys[sha])
        meta = itm.read_item_meta(folder, verify=False) if published else None
        if meta is not None:
            self.metas[sha] = meta
            # its worker hashed what it wrote: remembered once the version is published, if
            # still as it was written (an item of an older checkout says nothing: hashed)
            as_written = meta.get("written", {})
            self.written += [(folder / name, file_sha, as_written[name])
                             for name, file_sha in meta["files"].items() if name in as_written]
        self.finished.add(sha)
        self.ready()

    def ready(self) -> None:
        """Add every item up to the first one still running (item by item: each one's
        file is opened once)."""
        while self.next < len(self.order) and self.order[self.next] in self.finished:
            sha = self.order[self.next]
            self.next += 1
            meta = self.metas.get(sha)
            if meta is None:  # its job failed: said as a warning
                continue
            itm.add_item(self.writers, self.wh.item_dir(self.st.name, self.keys[sha]), meta,
                         self.next - 1)
            for name in self.st.outputs:
                self.rows[name] += meta["rows"][name]

    def close(self) -> dict[str, int]:
        """Rows per table, once every item is in."""
        self.ready()
        for w in self.writers.values():
            w.close()
        return self.rows

    def checksums(self) -> dict[str, str]:
        """The known sha256 of the parts linked from items or from the previous version,
        by path in the version."""
        return {f"{name}/{part}": sha for name, w in self.writers.items()
                for part, sha in w.checksums.items()}

    def runs(self) -> dict[str, str]:
        """The run of items of each gathered part, by path in the version."""
        return {f"{name}/{part}": run for name, w in self.writers.items()
                for part, run in w.runs.items()}

    def spans(self) -> dict[str, list[int]]:
        """The first and last item (position in ``manifest.item_order``) each part holds
        rows of, by path in the version."""
        return {f"{name}/{part}": list(span) for name, w in self.writers.items()
                for part, span in w.spans.items()}


def _previous_runs(wh: Warehouse, st: Stage) -> dict[str, dict[str, tuple[Path, str]]]:
    """The gathered parts of the stage's latest version, by table and run: (file, sha256
    as its manifest lists it)."""
    version = wh.latest_version(st.name)
    folder = wh.version_dir(st.name, version) if version else None
    m = read_manifest(folder) if folder is not None else None
    out: dict[str, dict[str, tuple[Path, str]]] = {}
    for rel, run in (m.runs if m is not None else {}).items():
        if rel in m.files:
            out.setdefault(rel.split("/", 1)[0], {})[run] = (folder / rel, m.files[rel])
    return out
