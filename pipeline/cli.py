"""The ``pipeline`` command: thin typer wrappers over the library, and the project's own commands
(added through the hook in :mod:`pipeline.project`)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Annotated, Optional

import typer

from .errors import PipelineError
from .executor import ExecutorSpec
from .project import load_project

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Cached, versioned stages.")

WarehouseOpt = Annotated[Path, typer.Option("--warehouse", "-w", envvar="PIPELINE_WAREHOUSE",
                                            help="Output root.")]
DEFAULT_WAREHOUSE = Path("warehouse")
VERIFY_HELP = ("Hash every file checked, also those whose size, mtime and ctime say they are "
               "unchanged since they were hashed.")


def _project():
    """The project's stages and corpus (see ``pipeline.project``); one line if there is none."""
    try:
        return load_project()
    except PipelineError as exc:
        fail(exc)


def _runner(warehouse: Path, corpus: Path | None = None, sets: list[str] | None = None,
            params: Path | None = None, force: bool = False, workers: int | None = None,
            executor: str = "process", scheduler: str | None = None, quiet: bool = False,
            wait: float = 0.0, maps: list[Path] | None = None, verify: bool = False):
    from .runner import RunOptions, Runner

    from .params import REPO_PARAMS

    project = _project()
    if params is None and REPO_PARAMS.is_file():
        params = REPO_PARAMS
    opts = RunOptions(warehouse=warehouse, corpus=corpus, sets=tuple(sets or ()), params_file=params,
                      force=force, executor=ExecutorSpec(executor, workers, scheduler), quiet=quiet,
                      wait_s=wait, inputs={"maps": list(maps or [])}, verify=verify)
    return Runner(project.STAGES, opts, default_corpus=getattr(project, "default_corpus", None))


def fail(exc: Exception) -> None:
    """Exit 2 with one line on stderr: what a project's commands do on bad input too."""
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
        fail(exc)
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
        fail(exc)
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
    names = [s.name for s in _project().STAGES]
    if stage not in names:
        fail(PipelineError(f"unknown stage {stage!r} (stages: {', '.join(names)})"))
    version = wh.latest_version(stage)
    rrd = wh.version_dir(stage, version) / RECORDING.format(stage=stage) if version else None
    if rrd is None or not rrd.is_file():
        fail(PipelineError(f"no recording of {stage} in {warehouse}: run `pipeline run {stage}` first"))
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
        removed = collect(Warehouse(warehouse), [s.name for s in _project().STAGES], dry_run)
    except PipelineError as exc:
        fail(exc)
    for p in removed:
        typer.echo(f"{'would remove' if dry_run else 'removed'} {p}")
    typer.echo(f"{len(removed)} {'to remove' if dry_run else 'removed'}")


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

    st = _project().STAGES
    params_file = params_file or (REPO_PARAMS if REPO_PARAMS.is_file() else None)
    if defaults:
        typer.echo(to_toml(st), nl=False)
        return
    try:
        eff = resolve(st, load_toml(params_file), {})
    except PipelineError as exc:
        fail(exc)
    typer.echo(json.dumps({k: params_dict(v) for k, v in eff.items()}, indent=1))


def _add_project_commands() -> None:
    try:
        project = load_project()
    except PipelineError:
        return  # no project: the framework's commands still load, and each says so when run
    if hasattr(project, "add_commands"):
        project.add_commands(app)


_add_project_commands()


def main() -> None:
    os.environ.setdefault("PYTHONHASHSEED", "0")
    app()
