"""The project's own commands (``pipeline synth``, ``play``, ``export``, ``demonstrate``), added to the framework's CLI."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from pipeline.cli import DEFAULT_WAREHOUSE, WarehouseOpt, fail
from pipeline.errors import PipelineError

HELP = "Quake II demos -> imitation models, in cached, versioned stages."


def add_commands(app: typer.Typer) -> None:
    """Register the project's commands on the framework's ``app``, and its help text."""
    app.info.help = HELP
    app.command()(synth)
    app.command()(play)
    app.command()(export)
    app.command()(demonstrate)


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
    if repeats is not None and tasks is None:
        fail(PipelineError("--repeats needs --tasks"))
    if tasks is not None and (tasks < 1 or (repeats is not None and repeats < 1)):
        fail(PipelineError("--tasks and --repeats must be >= 1"))
    if demos < (0 if tasks else 1) or frames < 2 or workers < 1:
        fail(PipelineError("--demos, --workers must be >= 1 (--demos 0 with --tasks) and --frames >= 2"))
    if format_ not in ("dm2", "mvd2"):
        fail(PipelineError(f"--format {format_!r}: expected dm2 or mvd2"))
    from .synth.corpus import write_corpus

    extra = {"tasks": tasks, "repeats": repeats or 4} if tasks else {}
    paths = write_corpus(out, demos=demos, seed=seed, frames=frames, workers=workers, fmt=format_,
                         compress=gzip, **extra)
    typer.echo(f"wrote {len(paths)} demos to {out}")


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
        fail(PipelineError(f"--server {server!r}: expected HOST:PORT"))
    if seconds <= 0:
        fail(PipelineError("--seconds must be > 0"))
    try:
        summary = play_model(model_dir, host, int(port_s), name=name, seconds=seconds,
                             record=record, motion=motion,
                             note=lambda msg: typer.echo(f"note: {msg}", err=True))
    except ValueError as exc:
        fail(exc)
    typer.echo(json.dumps(summary))


def play_model(model_dir, host: str, port: int, *, name: str, seconds: float, record, motion: str,
               note=lambda msg: None) -> dict:
    """One bot driven by a model on a server; ValueError on any failure."""
    from .client.bot import BotParams
    from .client.connection import ClientError
    from .client.knowledge import beside_model
    from .client.play import play_session

    try:
        knowledge = beside_model(model_dir)
        bot = BotParams(motion=motion)
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"{model_dir}: not a model folder ({exc})") from None
    for msg in knowledge.notes:
        note(msg)
    try:
        return play_session(knowledge, host, port, name=name, seconds=seconds, record=record,
                            bot_params=bot)
    except ClientError as exc:
        raise ValueError(str(exc)) from None


def export(
    out: Annotated[Path, typer.Option(help="Folder to write (must not exist, or be empty).")],
    format_: Annotated[str, typer.Option("--format", help="lerobot (LeRobot v3.0) | episodes (episodes.parquet, steps.parquet).")] = "lerobot",
    warehouse: WarehouseOpt = DEFAULT_WAREHOUSE,
    corpus: Annotated[Optional[Path], typer.Option(help="The corpus the warehouse was built from (default: the last run's).")] = None,
    maps: Annotated[Optional[list[Path]], typer.Option(help="Folder of maps, as given to run (default: the last run's).")] = None,
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="STAGE.PARAM=VALUE, as given to run.")] = None,
    params: Annotated[Optional[Path], typer.Option(help="Parameter file (default: the repo's params.toml).")] = None,
    workers: Annotated[Optional[int], typer.Option(help="Processes building data files, this one among them (default: one per core).")] = None,
) -> None:
    """Export the warehouse as an imitation-learning dataset, an episode per trajectory.

    An episode is a player's life in a demo, cut at teleports and frame gaps as
    extract cuts it; its task is the items picked up in it, or "free play".

    Reads the latest versions of ingest, extract and cluster, and refuses when one
    is missing or stale (run `pipeline run cluster` first). --format lerobot writes a
    LeRobot v3.0 folder that `rerun OUT` opens; --format episodes writes plain
    parquet tables. See docs/export.md.

    Example: pipeline export --format lerobot --out /tmp/q2-lerobot --warehouse warehouse
    """
    from pipeline.params import REPO_PARAMS
    from pipeline.project import load_project
    from pipeline.runner import RunOptions, Runner

    from .export.run import export as run_export

    opts = RunOptions(warehouse=warehouse, corpus=corpus.expanduser().resolve() if corpus else None,
                      sets=tuple(set_ or ()), quiet=True, inputs={"maps": list(maps or [])},
                      params_file=params or (REPO_PARAMS if REPO_PARAMS.is_file() else None))
    try:
        stages = load_project().STAGES  # (this package, as the framework loaded it)
        done = run_export(Runner(stages, opts, echo=lambda msg: None), out, format_, workers,
                          echo=lambda msg: typer.echo(msg, err=True))
    except PipelineError as exc:
        fail(exc)
    typer.echo(f"wrote {done.episodes:,} episodes, {done.steps:,} steps, {done.tasks:,} tasks "
               f"({done.format}, {done.files} data files) to {done.out} in {done.seconds:.1f} s")


def demonstrate(
    maps: Annotated[Path, typer.Option(help="Folder of .bsp maps.")],
    out: Annotated[Path, typer.Option(help="Folder to write the demos and demonstrations.json into.")],
    tasks: Annotated[int, typer.Option(help="Pickup tasks per map.")] = 10,
    repeats: Annotated[int, typer.Option(help="Runs of each task, each from a spawn point.")] = 3,
    map_: Annotated[Optional[list[str]], typer.Option("--map", help="Only this map (repeatable; default: every .bsp).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the tasks, spawns and motion noise.")] = 0,
    timescale: Annotated[float, typer.Option(help="Server speed over real time (game time is unchanged).")] = 10.0,
    limit_s: Annotated[float, typer.Option(help="Game seconds a run may take per goal item.")] = 45.0,
    max_minutes: Annotated[float, typer.Option(help="Wall-clock budget of the whole command.")] = 30.0,
) -> None:
    """Record scripted item-pickup demonstrations on a local q2ded, one .dm2 per run.

    A scripted stand-in for the 2004 paper's human demonstrations, not human play:
    a client routes on each map's navigation graph to the task's items in turn,
    with varied speed, lagging turns and pauses, from the map's spawn points. Each
    demo starts with the print "task J repeat R spawn S: Item > Item". Prints a
    JSON summary (goals reached, demos that ingest ok, wall time).

    Example: pipeline demonstrate --maps ../shared/maps --map terminal --out /tmp/demos --tasks 10 --repeats 3
    """
    if tasks < 1 or repeats < 1 or timescale <= 0 or limit_s <= 0 or max_minutes <= 0:
        fail(PipelineError("--tasks, --repeats must be >= 1; --timescale, --limit-s, --max-minutes > 0"))
    if not maps.is_dir():
        fail(PipelineError(f"--maps {maps}: not a folder"))
    found = {p.stem.lower(): p for p in sorted(maps.glob("*.bsp"))}
    wanted = [m.lower().removesuffix(".bsp") for m in map_] if map_ else sorted(found)
    missing = [m for m in wanted if m not in found]
    if not found or missing:
        fail(PipelineError(f"--maps {maps}: no {', '.join(missing) or '*'}.bsp there"))
    from .client.demonstrator import demonstrate as run_demonstrations
    from .client.server import available
    from .maps.errors import MapError

    why = available()
    if why:
        fail(PipelineError(why))
    try:
        summary = run_demonstrations([found[m] for m in wanted], out, tasks=tasks, repeats=repeats,
                                     seed=seed, timescale=timescale, limit_s=limit_s,
                                     max_minutes=max_minutes,
                                     note=lambda msg: typer.echo(f"note: {msg}", err=True))
    except (ValueError, MapError, OSError) as exc:
        fail(exc)
    typer.echo(json.dumps(summary))
