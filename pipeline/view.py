"""Open a stage's recording: the native Rerun viewer, or the bundled web viewer.

Both go through the ``rerun`` executable shipped with rerun-sdk (run as
``python -m rerun_cli``, the wheel's launcher of its bundled binary: the venv's
copy, without importing the SDK first). The web viewer is served by
``rerun --serve-web`` with an explicit ``--bind``: rerun's own default listens
on every interface, ours on 127.0.0.1 only, unless the caller says otherwise.
Nothing is fetched from the internet: the web viewer's files are in the wheel.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import quote

DEFAULT_BIND = "127.0.0.1"
DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876


def rerun_command() -> list[str]:
    """The argv prefix that runs this environment's rerun CLI.

    The wheel's bundled binary itself when it is there, so that stopping the
    process stops the server (the ``rerun_cli`` launcher would leave its child
    running); else the launcher.
    """
    try:
        import rerun_cli
    except ImportError:
        return [sys.executable, "-m", "rerun"]
    exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun")
    if sys.platform != "darwin" and exe.is_file():
        return [str(exe)]
    return [sys.executable, "-m", "rerun_cli"]


def _stop(proc: subprocess.Popen) -> None:
    """Stop ``proc`` and whatever it started (it leads its own process group)."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except (OSError, AttributeError):
        proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10)


def _check(rrd_path: str | Path) -> Path:
    path = Path(rrd_path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}")
    return path


def native_args(rrd_path: str | Path, *, extra: Sequence[str] = ()) -> list[str]:
    """argv of the native viewer on ``rrd_path`` (``--port auto``: never reuse a viewer)."""
    return [*rerun_command(), str(_check(rrd_path)), "--port", "auto", *extra]


def open_native(rrd_path: str | Path, *, extra: Sequence[str] = (), wait: bool = False
                ) -> subprocess.Popen:
    """Spawn the native Rerun viewer on a recording; returns the process.

    ``extra`` passes more CLI flags (e.g. ``["--window-size", "1280x800"]``).
    """
    proc = subprocess.Popen(native_args(rrd_path, extra=extra))
    if wait:
        proc.wait()
    return proc


def web_url(bind: str = DEFAULT_BIND, web_port: int = DEFAULT_WEB_PORT,
            grpc_port: int = DEFAULT_GRPC_PORT) -> str:
    """The address a browser opens: the viewer page, pointed at the gRPC proxy."""
    host = "127.0.0.1" if bind in ("0.0.0.0", "::", "") else bind
    if ":" in host and not host.startswith("["):
        host = f"[{host}]"
    proxy = f"rerun+http://{host}:{grpc_port}/proxy"
    return f"http://{host}:{web_port}/?url={quote(proxy, safe='')}"


def web_args(rrd_path: str | Path, *, bind: str = DEFAULT_BIND, web_port: int = DEFAULT_WEB_PORT,
             grpc_port: int = DEFAULT_GRPC_PORT) -> list[str]:
    """argv of ``rerun --serve-web`` on one recording, bound to ``bind``."""
    return [*rerun_command(), "--serve-web", "--bind", bind,
            "--web-viewer-port", str(web_port), "--port", str(grpc_port), str(_check(rrd_path))]


def _say(message: str) -> None:
    print(message, flush=True)


def serve_web(rrd_path: str | Path, bind: str = DEFAULT_BIND, port: int = DEFAULT_WEB_PORT, *,
              grpc_port: int = DEFAULT_GRPC_PORT, block: bool = True,
              echo=_say) -> subprocess.Popen:
    """Serve the bundled web viewer on ``bind:port`` with the recording loaded.

    Prints the URL to open. With ``block`` (the CLI) it runs until Ctrl-C and
    then stops the server; otherwise it returns the running process (stop it
    with :func:`stop`).
    """
    proc = subprocess.Popen(web_args(rrd_path, bind=bind, web_port=port, grpc_port=grpc_port),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    time.sleep(0.3)
    if proc.poll() is not None:
        raise RuntimeError(f"rerun --serve-web exited: {proc.stderr.read().strip()[-500:]}")
    if bind in ("0.0.0.0", "::"):
        echo(f"warning: listening on every interface ({bind})")
    echo(f"Rerun web viewer: {web_url(bind, port, grpc_port)}  (Ctrl-C to stop)")
    if not block:
        return proc

    def _terminated(signum, frame):  # SIGTERM (e.g. `timeout`) stops the server too
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _terminated)
    try:
        proc.wait()
    except KeyboardInterrupt:
        pass
    finally:
        _stop(proc)
        signal.signal(signal.SIGTERM, previous)
    return proc


def stop(proc: subprocess.Popen) -> None:
    """Stop a server started by ``serve_web(..., block=False)``."""
    _stop(proc)
