"""The ``pipeline`` command: thin typer wrappers over the library."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Annotated, Optional

import typer

from .errors import PipelineError
from .executor import ExecutorSpec

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Quake II demos -> imitation models, in cached, versioned stages.")

WarehouseOpt = Annotated[Path, typer.Option("--warehouse", "-w", envvar="PIPELINE_WAREHOUSE",
                                            help="Output root.")]
DEFAULT_WAREHOUSE = Path("warehouse")
VERIFY_HELP = ("Hash every file checked, also those whose size, mtime and ctime say they are "
               "unchanged since they were hashed.")


def _stages():
    import stages

    return stages


def _runner(warehouse: Path, corpus: Path | None = None, sets: list[str] | None = None,
            params: Path | None = None, force: bool = False, workers: int | None = None,
            executor: str = "process", scheduler: str | None = None, quiet: bool = False,
            wait: float = 0.0, maps: list[Path] | None = None, verify: bool = False):
    from .runner import RunOptions, Runner

    from .params import REPO_PARAMS

    st = _stages()
    if params is None and REPO_PARAMS.is_file():
        params = REPO_PARAMS
    opts = RunOptions(warehouse=warehouse, corpus=corpus, sets=tuple(sets or ()), params_file=params,
                      force=force, executor=ExecutorSpec(executor, workers, scheduler), quiet=quiet,
                      wait_s=wait, inputs={"maps": list(maps or [])}, verify=verify)
    return Runner(st.STAGES, opts, default_corpus=st.default_corpus)


def _fail(exc: Exception) -> None:
    typer.echo(f"error: {exc}", err=True)
    raise typer.Exit(2)


@app.command()
def run(
    stage: Annotated[Optional[list[str]], typer.Argument(help="Stages to bring up to date (default: all).")] = None,
    corpus: Annotated[Optional[Path], typer.Option(help="Folder of demos (searched recursively).")] = None,
    warehouse: WarehouseOpt = DEFAULT_WAREHOUSE,
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="STAGE.PARAM=VALUE, repeatable.")] = None,
    params: Annotated[Optional[Path], typer.Option(help="Parameter file (default: the repo's params.toml).")] = None,
    force: Annotated[bool, typer.Option(help="Rerun the named stages even if cached.")] = False,
    workers: Annotated[Optional[int], typer.Option(help="Processes working, this one among them (default: one per core).")] = None,
    executor: Annotated[str, typer.Option(help="process | dask")] = "process",
    scheduler: Annotated[Optional[str], typer.Option(help="Dask scheduler, e.g. tcp://HOST:8786 (default: a LocalCluster).")] = None,
    maps: Annotated[Optional[list[Path]], typer.Option(help="Folder of maps (.bsp, .pak; e.g. baseq2/), repeatable.")] = None,
    embedded: Annotated[bool, typer.Option(help="Use the embedded synthetic corpus.")] = False,
    wait: Annotated[float, typer.Option(help="Seconds to wait for another run's warehouse lock.")] = 0.0,
    quiet: Annotated[bool, typer.Option(help="No progress bars.")] = False,
    verify: Annotated[bool, typer.Option(help=VERIFY_HELP)] = False,
) -> None:
    """Run stages, reusing every cached result whose inputs did not change.

    Example: pipeline run cluster --corpus ~/demos --maps ~/quake2/baseq2 --set cluster.waypoints=1100
    """
    try:
        r = _runner(warehouse, corpus, set_, params, force, workers, executor, scheduler, quiet, wait,
                    maps, verify)
        results = r.run(stage or [], embedded=embedded and corpus is None)
    except PipelineError as exc:
        _fail(exc)
    ran = sum(x.state == "ran" for x in results)
    typer.echo(f"{ran} ran, {len(results) - ran} cached; warehouse {warehouse}")


@app.command()
def status(
    warehouse: WarehouseOpt = DEFAULT_WAREHOUSE,
    corpus: Annotated[Optional[Path], typer.Option(help="Compare against this corpus (default: the last run's).")] = None,
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="STAGE.PARAM=VALUE, as for run.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")] = False,
    verify: Annotated[bool, typer.Option(help=VERIFY_HELP)] = False,
) -> None:
    """Show each stage's latest version and whether it is fresh, stale or missing.

    Example: pipeline status --json
    """
    from .status import status as get_status

    try:
        data = get_status(_runner(warehouse, corpus, set_, quiet=True, verify=verify))
    except PipelineError as exc:
        _fail(exc)
    if as_json:
        typer.echo(json.dumps(data, indent=1))
        return
    typer.echo(f"warehouse {data['warehouse']}  corpus {data['corpus']}")
    for s in data["stages"]:
        rows = ", ".join(f"{k}={v['rows']:,}" for k, v in s["tables"].items())
        typer.echo(f"{s['name']:<9} {s['state']:<8} {s['version'] or '-':<17} {s['reason']}")
        if rows:
            typer.echo(f"{'':<9} {rows}")
        if s.get("report"):
            typer.echo(f"{'':<9} report: {s['report']}")


@app.command()
def view(
    stage: Annotated[str, typer.Argument(help="Stage whose recording to open.")],
    warehouse: WarehouseOpt = DEFAULT_WAREHOUSE,
    web: Annotated[bool, typer.Option(help="Serve the web viewer instead of the native one.")] = False,
    bind: Annotated[str, typer.Option(help="Address the web viewer listens on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Web viewer port.")] = 9090,
) -> None:
    """Open a stage's Rerun recording in the viewer.

    Example: pipeline view cluster --web
    """
    from . import view as viewer
    from .layout import RECORDING, Warehouse

    wh = Warehouse(warehouse)
    names = [s.name for s in _stages().STAGES]
    if stage not in names:
        _fail(PipelineError(f"unknown stage {stage!r} (stages: {', '.join(names)})"))
    version = wh.latest_version(stage)
    rrd = wh.version_dir(stage, version) / RECORDING.format(stage=stage) if version else None
    if rrd is None or not rrd.is_file():
        _fail(PipelineError(f"no recording of {stage} in {warehouse}: run `pipeline run {stage}` first"))
    if web:
        viewer.serve_web(rrd, bind=bind, port=port)
    else:
        viewer.open_native(rrd)


@app.command()
def gc(
    warehouse: WarehouseOpt = DEFAULT_WAREHOUSE,
    dry_run: Annotated[bool, typer.Option(help="List what would go, remove nothing.")] = False,
) -> None:
    """Remove every stage version but the latest, and unreferenced cached items.

    Example: pipeline gc --dry-run
    """
    from .gc import collect
    from .layout import Warehouse

    try:
        removed = collect(Warehouse(warehouse), [s.name for s in _stages().STAGES], dry_run)
    except PipelineError as exc:
        _fail(exc)
    for p in removed:
        typer.echo(f"{'would remove' if dry_run else 'removed'} {p}")
    typer.echo(f"{len(removed)} {'to remove' if dry_run else 'removed'}")


@app.command()
def synth(
    out: Annotated[Path, typer.Option(help="Folder to write the demos into.")],
    demos: Annotated[int, typer.Option(help="Number of demos.")] = 10,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    frames: Annotated[int, typer.Option(help="Server frames per demo (10 per second).")] = 1500,
    format_: Annotated[str, typer.Option("--format", help="dm2 (client recordings) | mvd2 (server, every player).")] = "dm2",
    gzip: Annotated[bool, typer.Option(help="Write .gz files.")] = False,
    workers: Annotated[int, typer.Option(help="Parallel writer processes.")] = 1,
    tasks: Annotated[Optional[int], typer.Option(help="Also write N task demos: one player repeats a pickup task (0 match demos allowed).")] = None,
    repeats: Annotated[Optional[int], typer.Option(help="Repeats of each task, each from a new spawn point (needs --tasks; default 4).")] = None,
) -> None:
    """Write a synthetic corpus of demos on a small generated map (synth1).

    With --tasks N it adds N task demos (synth1-s<seed>-task<j>.dm2), as in the 2004
    paper's experiments: one player performs a 1-3 item pickup task --repeats times,
    and prints "task J repeat R spawn S: Item > Item" at the start of each repeat.

    Example: pipeline synth --out /tmp/synth --demos 1000 --frames 300 --workers 2
    Example: pipeline synth --out /tmp/tasks --demos 0 --tasks 10 --repeats 4
    """
    write_corpus = _stages().write_corpus
    if repeats is not None and tasks is None:
        _fail(PipelineError("--repeats needs --tasks"))
    if tasks is not None and (tasks < 1 or (repeats is not None and repeats < 1)):
        _fail(PipelineError("--tasks and --repeats must be >= 1"))
    if demos < (0 if tasks else 1) or frames < 2 or workers < 1:
        _fail(PipelineError("--demos, --workers must be >= 1 (--demos 0 with --tasks) and --frames >= 2"))
    if format_ not in ("dm2", "mvd2"):
        _fail(PipelineError(f"--format {format_!r}: expected dm2 or mvd2"))
    extra = {"tasks": tasks, "repeats": repeats or 4} if tasks else {}
    paths = write_corpus(out, demos=demos, seed=seed, frames=frames, workers=workers, fmt=format_,
                         compress=gzip, **extra)
    typer.echo(f"wrote {len(paths)} demos to {out}")


@app.command()
def play(
    model_dir: Annotated[Path, typer.Argument(help="A model folder (warehouse/model/<version>/<map>).")],
    server: Annotated[str, typer.Option(help="HOST:PORT of a protocol-34 Quake II server.")] = "127.0.0.1:27910",
    name: Annotated[str, typer.Option(help="Player name.")] = "q2imitate",
    seconds: Annotated[float, typer.Option(help="Game seconds to play.")] = 60.0,
    record: Annotated[Optional[Path], typer.Option(help="Write what the bot receives as a .dm2.")] = None,
    motion: Annotated[str, typer.Option(help="primitives | eq4 | direct")] = "primitives",
) -> None:
    """Play one bot driven by a model on a Quake II server.

    It connects to whatever server it is given and plays there as a normal client:
    point it only at servers you run or may play on.

    Example: pipeline play warehouse/model/<version>/terminal --server 127.0.0.1:27910 --seconds 60
    """
    host, _, port_s = server.rpartition(":") if ":" in server else (server, "", "27910")
    if not port_s.isdigit() or not 0 < int(port_s) < 65536 or not host:
        _fail(PipelineError(f"--server {server!r}: expected HOST:PORT"))
    if seconds <= 0:
        _fail(PipelineError("--seconds must be > 0"))
    try:
        summary = _stages().play(model_dir, host, int(port_s), name=name, seconds=seconds,
                                 record=record, motion=motion,
                                 note=lambda msg: typer.echo(f"note: {msg}", err=True))
    except ValueError as exc:
        _fail(exc)
    typer.echo(json.dumps(summary))


@app.command()
def params(
    params_file: Annotated[Optional[Path], typer.Option("--params", help="Parameter file to read.")] = None,
    defaults: Annotated[bool, typer.Option(help="Print params.toml text with every default.")] = False,
) -> None:
    """Print the effective parameters of every stage.

    Example: pipeline params --defaults > params.toml
    """
    from .keys import params_dict
    from .params import load_toml, resolve, to_toml

    from .params import REPO_PARAMS

    st = _stages().STAGES
    params_file = params_file or (REPO_PARAMS if REPO_PARAMS.is_file() else None)
    if defaults:
        typer.echo(to_toml(st), nl=False)
        return
    try:
        eff = resolve(st, load_toml(params_file), {})
    except PipelineError as exc:
        _fail(exc)
    typer.echo(json.dumps({k: params_dict(v) for k, v in eff.items()}, indent=1))


def main() -> None:
    os.environ.setdefault("PYTHONHASHSEED", "0")
    app()
