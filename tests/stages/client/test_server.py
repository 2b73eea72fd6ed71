"""The local q2ded: it starts, its clock moves, and it never outlives its owner."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stages.client.connection import Connection
from stages.client.server import LocalServer, ServerError, query_status


def _q2ded_pids() -> set[int]:
    out = subprocess.run(["pgrep", "-x", "q2ded"], capture_output=True, text=True).stdout
    return {int(p) for p in out.split()}


def test_server_starts_answers_and_its_clock_moves(q2ded, maps_dir):
    with LocalServer(maps_dir / "terminal.bsp", timescale=5) as srv:
        info = query_status(srv.port)
        assert info["mapname"] == "terminal" and info["deathmatch"] == "1"
        with Connection("127.0.0.1", srv.port) as c:
            c.connect()
            f0 = c.frame.serverframe
            t0 = time.monotonic()
            for _ in range(20):
                c.next_frame()
            rate = (c.frame.serverframe - f0) / (time.monotonic() - t0)
        assert rate > 10  # frames per wall second: faster than real time at timescale 5
        base = srv.basedir
    assert not srv.running and not base.exists()


def test_no_stray_server_on_errors_and_interrupts(q2ded, maps_dir):
    before = _q2ded_pids()
    with pytest.raises(KeyboardInterrupt):
        with LocalServer(maps_dir / "terminal.bsp") as srv:
            assert srv.running
            raise KeyboardInterrupt
    with pytest.raises(ServerError, match="no map file"):
        LocalServer(maps_dir / "missing.bsp").start()
    assert _q2ded_pids() <= before


def test_a_killed_owner_takes_its_server_along(q2ded, maps_dir, tmp_path):
    before = _q2ded_pids()
    code = ("import os, sys; from stages.client.server import LocalServer; "
            f"s = LocalServer({str(maps_dir / 'terminal.bsp')!r}); s.start(); "
            "print(s.proc.pid, s.basedir, flush=True); os._exit(0)")  # no cleanup: like SIGKILL
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         cwd=Path(__file__).resolve().parents[3])
    pid, basedir = out.stdout.split()[:2]
    pid = int(pid)
    for _ in range(50):
        if not Path(f"/proc/{pid}").exists() or _q2ded_pids() <= before:
            break
        time.sleep(0.1)
    assert _q2ded_pids() <= before, "q2ded outlived the process that started it"
    shutil.rmtree(basedir)  # the temporary basedir is the one thing a killed owner leaves
