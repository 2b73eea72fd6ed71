"""The recording layer and the viewer launchers.

Recordings are written, verified with ``rerun rrd verify`` and read back with
``recording.summary``; the web viewer is started on free ports and must answer
on 127.0.0.1 and listen nowhere else.
"""

from __future__ import annotations

import socket
import subprocess
import time
import urllib.request

import numpy as np
import pytest

from pipeline import recording as R
from pipeline import view
from pipeline.view import rerun_command


def _verify(path) -> None:
    out = subprocess.run([*rerun_command(), "rrd", "verify", str(path)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]


def test_create_save_layout(tmp_path):
    rec = R.Recording.create("ingest", tmp_path / "v1")
    assert rec.path == tmp_path / "v1" / "ingest.rrd"
    n = 25
    frames = np.arange(100, 100 + n)
    rec.points("/world/p", np.random.default_rng(0).normal(size=(n, 3)), frames=frames,
               times=(frames - 100) * 0.1)
    rec.scalars("/plots/h", np.where(frames % 5 == 0, np.nan, 1.0), frames=frames)
    rec.text_log("/log", ["a", "b"], frames=[100, 110], levels=["INFO", "WARN"])
    rec.static_strips("/world/path", [np.zeros((3, 3)), np.ones((2, 3))])
    rec.set_blueprint(R.layout(R.row(R.view_3d("/world"), R.view_series("/plots"))))
    assert not rec.path.exists() and rec.path.with_name("ingest.rrd.part").exists()
    out = rec.save()
    assert out.exists() and not out.with_name("ingest.rrd.part").exists()
    _verify(out)
    s = R.summary(out)
    assert s["/world/p"]["rows"] == n and s["/world/p"]["timelines"] == {"frame", "time"}
    assert s["/plots/h"]["rows"] == n - 5                    # NaNs are gaps, not points
    assert s["/plots/h"]["timelines"] == {"frame"}
    assert s["/log"]["rows"] == 2
    assert s["/world/path"]["instances"]["LineStrips3D:strips"] == 2
    assert s["/"]["static_rows"] == 1                        # z-up view coordinates


def test_points_partitioned_per_frame(tmp_path):
    with R.Recording.create("x", tmp_path) as rec:
        rec.points("/e", np.zeros((6, 3)), frames=[1, 2, 3], lengths=[0, 4, 2])
    s = R.summary(tmp_path / "x.rrd")
    assert s["/e"]["rows"] == 3 and s["/e"]["instances"]["Points3D:positions"] == 6


def test_empty_sends_are_skipped(tmp_path):
    """An empty chunk makes the 0.41 viewer's time panel panic: nothing is sent."""
    with R.Recording.create("x", tmp_path) as rec:
        rec.points("/e", np.zeros((0, 3)), frames=[])
        rec.scalars("/s", [np.nan], frames=[1])
        rec.text_log("/t", [], frames=[])
    s = R.summary(tmp_path / "x.rrd")
    assert not {"/e", "/s", "/t"} & set(s)


def test_close_drops_partial_file(tmp_path):
    rec = R.Recording.create("x", tmp_path)
    rec.points("/e", np.zeros((1, 3)), frames=[1])
    rec.close()
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(RuntimeError):
        with R.Recording.create("y", tmp_path):
            raise RuntimeError("log failed")
    assert list(tmp_path.iterdir()) == []


def test_time_needs_an_index(tmp_path):
    rec = R.Recording.create("x", tmp_path)
    with pytest.raises(ValueError):
        rec.scalars("/s", [1.0])
    rec.close()


def test_palette_and_colormap():
    c = R.palette([3, 1, 3, 2])
    assert c.dtype == np.uint8 and c.shape == (4, 3)
    assert (c[0] == c[2]).all() and not (c[0] == c[1]).all()
    m = R.colormap([0.0, 0.5, 1.0, np.nan])
    assert m[0].tolist() == [68, 1, 84] and m[2].tolist() == [253, 231, 37]
    assert m[3].tolist() == [128, 128, 128]
    assert R.colormap([2.0, 2.0]).tolist() == [[68, 1, 84]] * 2   # constant -> low end


def test_downsample_keeps_order_and_bound():
    idx = R.downsample(1000, 7)
    assert len(idx) == 7 and idx[0] == 0 and idx[-1] == 999 and (np.diff(idx) > 0).all()
    assert (R.downsample(5, 7) == np.arange(5)).all()


def test_eye_over_looks_at_centre():
    pos, target = R.eye_over(np.array([[0, 0, 0], [1000, 1000, 100]]))
    assert target.tolist() == [500, 500, 50]
    assert pos[2] > target[2]                                 # from above


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_web_args_bind_loopback_by_default(tmp_path):
    rrd = tmp_path / "x.rrd"
    rrd.write_bytes(b"")
    args = view.web_args(rrd)
    assert args[args.index("--bind") + 1] == "127.0.0.1"
    assert "--serve-web" in args
    assert view.web_url("0.0.0.0", 1, 2) == \
        "http://127.0.0.1:1/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A2%2Fproxy"
    with pytest.raises(FileNotFoundError):
        view.native_args(tmp_path / "missing.rrd")


def test_serve_web_answers_on_loopback_only(tmp_path):
    psutil = pytest.importorskip("psutil")
    with R.Recording.create("x", tmp_path) as rec:
        rec.points("/e", np.zeros((1, 3)), frames=[1])
    web, grpc = _free_port(), _free_port()
    lines: list[str] = []
    proc = view.serve_web(tmp_path / "x.rrd", port=web, grpc_port=grpc, block=False,
                          echo=lines.append)
    try:
        assert f"http://127.0.0.1:{web}/" in lines[-1]
        deadline = time.time() + 30
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=2) as r:
                    assert r.status == 200 and b"<html" in r.read(4096).lower()
                break
            except OSError:
                if time.time() > deadline:
                    raise
                time.sleep(0.3)
        procs = [psutil.Process(proc.pid), *psutil.Process(proc.pid).children(recursive=True)]
        listening = {(c.laddr.ip, c.laddr.port) for p in procs for c in p.net_connections("inet")
                     if c.status == psutil.CONN_LISTEN}
        assert {("127.0.0.1", web), ("127.0.0.1", grpc)} <= listening
        assert all(ip == "127.0.0.1" for ip, _ in listening)
    finally:
        view.stop(proc)
    assert not procs[0].is_running() and not any(p.is_running() for p in procs[1:])
