"""A local ``q2ded`` for the arena and the tests: started on 127.0.0.1, always stopped.

    >>> with LocalServer("../shared/maps/terminal.bsp", timescale=5) as srv:   # doctest: +SKIP
    ...     Connection("127.0.0.1", srv.port).connect()

Debian's ``yamagi-quake2-core`` (``make q2ded``) ships the dedicated server and
``baseq2/game.so``; the server reads nothing else of Quake II's data for a map
whose items use baseq2 class names. Each server gets a fresh temporary
basedir (``baseq2/game.so``, ``baseq2/maps/<map>.bsp``, and its HOME) and a
free UDP port on 127.0.0.1. ``q2ded`` refuses to run as root, so under root it
runs as ``nobody`` through ``setpriv``; ``--pdeathsig`` makes it die with the
process that started it, so even a killed pipeline leaves no stray server.
:meth:`stop` (also on ``__exit__``, on SIGINT's ``KeyboardInterrupt`` and on
errors) terminates it, waits, kills it if needed and removes the basedir.

Game time: yquake2 8.20's dedicated loop sleeps 0.85 ms per pass and adds
``usec / 1000`` whole milliseconds to the server clock, so on a machine where
a pass takes under a millisecond the clock nearly stands still (0.42 frames per
second measured at timescale 1 on this project's machines). ``timescale`` T
multiplies each pass's time before the truncation: T = 10 gave 96 frames/s,
T = 4 gave 32 (``tests/stages/client/test_server.py`` checks the clock moves).
The game itself is unchanged (100 ms frames, usercmd msec), only faster than
real time.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

from ..demo.netprotocol import OOB_HEADER

Q2DED = Path("/usr/lib/yamagi-quake2/q2ded")
GAME_SO = Q2DED.parent / "baseq2" / "game.so"
INSTALL_HINT = "run `make q2ded` (as root) to install Debian's yamagi-quake2-core"
DF_WEAPONS_STAY, DF_INSTANT_ITEMS = 4, 16
STOP_WAIT_S = 3.0


class ServerError(Exception):
    """The server could not be started (missing, crashed, never answered)."""


def available() -> str | None:
    """None when a server can be started here, else why not (for skips and errors)."""
    if not Q2DED.is_file() or not os.access(Q2DED, os.X_OK):
        return f"q2ded not installed ({Q2DED}): {INSTALL_HINT}"
    if not GAME_SO.is_file():
        return f"{GAME_SO} missing: {INSTALL_HINT}"
    if os.geteuid() == 0 and shutil.which("setpriv") is None:
        return "q2ded refuses root and setpriv (util-linux) is missing"
    return None


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def query_status(port: int, timeout_s: float = 0.5) -> dict[str, str] | None:
    """The server's ``status`` infostring as a dict, None when nothing answers."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(timeout_s)
        try:
            s.sendto(OOB_HEADER + b"status\n", ("127.0.0.1", port))
            data = s.recv(4096)
        except OSError:
            return None
    if not data.startswith(OOB_HEADER + b"print\n"):
        return None
    line = data[len(OOB_HEADER) + 6:].decode("latin-1").split("\n", 1)[0]
    parts = line.split("\\")[1:]
    return dict(zip(parts[::2], parts[1::2]))


class LocalServer:
    """One ``q2ded`` on 127.0.0.1 playing ``bsp`` (see the module docstring)."""

    def __init__(self, bsp: str | Path, *, timescale: float = 5.0,
                 dmflags: int = DF_WEAPONS_STAY | DF_INSTANT_ITEMS, maxclients: int = 4,
                 startup_timeout_s: float = 15.0, cvars: dict[str, str] | None = None) -> None:
        self.bsp = Path(bsp)
        self.map = self.bsp.stem.lower()
        self.timescale = timescale
        self.dmflags = dmflags
        self.maxclients = maxclients
        self.startup_timeout_s = startup_timeout_s
        self.cvars = dict(cvars or {})
        self.port = 0
        self.basedir: Path | None = None
        self.proc: subprocess.Popen | None = None

    def __enter__(self) -> LocalServer:
        self.start()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.stop()

    # -- starting -----------------------------------------------------------------
    def _basedir(self) -> Path:
        base = Path(tempfile.mkdtemp(prefix="q2imitate-q2ded-"))
        maps = base / "baseq2" / "maps"
        maps.mkdir(parents=True)
        shutil.copy2(GAME_SO, base / "baseq2" / "game.so")
        shutil.copy2(self.bsp, maps / f"{self.map}.bsp")
        if os.geteuid() == 0:  # the server runs as nobody and writes its HOME (.yq2) here
            for p in [base, *base.rglob("*")]:
                p.chmod(0o777 if p.is_dir() else 0o666)
        return base

    def command(self) -> list[str]:
        sets = {"basedir": str(self.basedir), "ip": "127.0.0.1", "port": str(self.port),
                "deathmatch": "1", "dmflags": str(self.dmflags), "maxclients": str(self.maxclients),
                "timescale": f"{self.timescale:g}", "public": "0", **self.cvars}
        cmd = [str(Q2DED)]
        for k, v in sets.items():
            cmd += ["+set", k, v]
        cmd += ["+map", self.map]
        if os.geteuid() == 0:
            return ["setpriv", "--reuid=nobody", "--regid=nogroup", "--clear-groups",
                    "--pdeathsig", "TERM", "--", *cmd]
        return ["setpriv", "--pdeathsig", "TERM", "--", *cmd] if shutil.which("setpriv") else cmd

    def start(self) -> None:
        why = available()
        if why:
            raise ServerError(why)
        if not self.bsp.is_file():
            raise ServerError(f"no map file {self.bsp}")
        for _attempt in range(3):  # a port taken between choosing and binding: choose again
            self.basedir = self._basedir()
            self.port = free_udp_port()
            log = open(self.basedir / "q2ded.log", "wb")
            try:
                self.proc = subprocess.Popen(self.command(), cwd=self.basedir, stdin=subprocess.DEVNULL,
                                             stdout=log, stderr=subprocess.STDOUT,
                                             env={"HOME": str(self.basedir), "PATH": "/usr/bin:/bin"},
                                             start_new_session=True)
            finally:
                log.close()
            if self._wait_ready():
                return
            tail = self.log_tail()
            self.stop()
        raise ServerError(f"q2ded did not answer on 127.0.0.1 within {self.startup_timeout_s:g} s; "
                          f"its log ends: {tail}")

    def _wait_ready(self) -> bool:
        deadline = time.monotonic() + self.startup_timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                return False
            info = query_status(self.port)
            if info and info.get("mapname", "").lower() == self.map:
                return True
            time.sleep(0.1)
        return False

    def log_tail(self, n: int = 400) -> str:
        try:
            text = (self.basedir / "q2ded.log").read_bytes()[-n:].decode("latin-1")
        except (OSError, TypeError):
            return "(no log)"
        return " | ".join(line.strip() for line in text.splitlines() if line.strip()) or "(empty)"

    # -- stopping -----------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def kill(self) -> None:
        """SIGKILL at once (a test of what a client does when its server dies)."""
        if self.running:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()

    def stop(self) -> None:
        """Terminate, wait, kill if needed; remove the basedir. Safe to call twice."""
        proc, self.proc = self.proc, None
        if proc is not None and proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGTERM)
                proc.wait(STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            except ProcessLookupError:
                proc.wait()
        if self.basedir is not None:
            shutil.rmtree(self.basedir, ignore_errors=True)
            self.basedir = None
