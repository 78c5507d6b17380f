"""Replaying a saved run, and the `worminator viz` command."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest

from worminator.cli import main


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory, celegans):
    from worminator.loop import ClosedLoop, LoopConfig

    loop = ClosedLoop(LoopConfig(n_robots=2, duration_s=6.0, seed=3), connectome=celegans)
    traj = loop.run()
    path = tmp_path_factory.mktemp("run") / "run.parquet"
    traj.save(path)
    return path, traj


def test_replay_plays_the_saved_poses(saved_run, client_for, warm_kernels):
    from worminator.viz.driver import ReplayDriver
    from worminator.viz.server import ServerThread

    path, traj = saved_run
    drv = ReplayDriver.from_file(path, speed=1.0, paused=True)
    assert drv.warnings == []
    with ServerThread(drv, port=0) as srv:
        c = client_for(srv)
        h = c.hello
        assert h["mode"] == "replay" and h["activity"] is False and h["n_robots"] == 2
        assert h["replay"]["n_ticks"] == traj.n_ticks == 30
        assert h["replay"]["t_end_s"] == pytest.approx(traj.t_s[-1])
        assert h["arena"]["circles"] == [[0.0, 0.0, 9.5]] and len(h["cells"]) == 397
        f = c.frame()
        assert f.n_cells == 0 and f.n_robots == 2 and f.tick == 0 and f.paused
        np.testing.assert_allclose(f.poses[:, 0], traj.x_m[0], atol=1e-5)
        # step and seek
        assert c.request(type="step", ticks=5)["tick"] == 5
        f = c.frames_until(lambda f: f.tick == 5)
        np.testing.assert_allclose(f.poses[:, 1], traj.y_m[5], atol=1e-5)
        assert f.t_s == pytest.approx(traj.t_s[5], abs=1e-5)
        assert c.request(type="seek", t_s=float(traj.t_s[20]))["tick"] == 20
        f = c.frames_until(lambda f: f.tick == 20)
        np.testing.assert_allclose(f.poses[:, 2], traj.heading_rad[20], atol=1e-5)
        assert f.touch.tolist() == traj.touch[20].astype(float).tolist()
        # it plays at real time x speed to the end, then stops there
        c.request(type="speed", factor=20.0)
        c.request(type="resume")
        end = c.frames_until(lambda f: f.flags & 4, timeout_s=10)
        assert end.tick == traj.n_ticks - 1
        # a replay has no brain to stimulate or ablate
        for msg in ({"type": "stimulate", "cells": ["AVAL"]}, {"type": "ablate", "target": "table1-gaba", "on": True}):
            reply = c.request(**msg)
            assert reply["type"] == "error" and "replay" in reply["message"]
        c.request(type="pause")
        assert c.request(type="reset")["type"] == "ack"
        assert c.frames_until(lambda f: f.tick == 0).t_s == pytest.approx(traj.t_s[0], abs=1e-5)


def run_cli(*argv):
    return subprocess.run([sys.executable, "-m", "worminator.cli", *argv], capture_output=True, text=True,
                          timeout=60, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def test_cli_errors_are_one_line(tmp_path, capsys):
    cases = [
        (["viz", "--replay", str(tmp_path / "missing.parquet")], "no such file"),
        (["viz", "--replay", str(tmp_path / "x.parquet"), "--robots", "2"], "drop --robots"),
        (["viz", "--speed", "0"], "--speed must be in"),
        (["viz", "--port", "70000"], "--port must be in"),
        (["viz", "--robots", "0"], "--robots must be >= 1"),
    ]
    for argv, needle in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith("worminator viz: error: ") and needle in err and "\n" not in err, err
    (tmp_path / "bad.parquet").write_text("not parquet")
    assert main(["viz", "--replay", str(tmp_path / "bad.parquet")]) == 2
    assert "not a readable trajectory file" in capsys.readouterr().err


def test_cli_port_in_use_is_a_one_line_error(capsys, warm_kernels):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["viz", "--port", str(port)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("worminator viz: error: cannot listen on 127.0.0.1:") and "--port" in err


def test_cli_serves_the_live_view(warm_kernels):
    proc = subprocess.Popen([sys.executable, "-m", "worminator.cli", "viz", "--port", "0", "--robots", "2",
                             "--layout", "class", "--speed", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            m = re.search(r"open (http://127\.0\.0\.1:\d+/)", line)
            url = m.group(1) if m else None
        assert url, proc.stderr.read() if proc.poll() is not None else "no URL printed"
        with urllib.request.urlopen(url, timeout=10) as resp:
            assert resp.status == 200 and b"<title>Worminator live view</title>" in resp.read()
        from websockets.sync.client import connect

        with connect(url.replace("http://", "ws://") + "ws", open_timeout=10) as ws:
            hello = json.loads(ws.recv(10))
            assert hello["n_robots"] == 2 and hello["layout"] == "class" and hello["status"]["speed"] == 2.0
            # status messages may interleave with the stream: the first frame still comes
            messages = [ws.recv(10) for _ in range(5)]
            assert any(isinstance(m, bytes) for m in messages)
    finally:
        proc.terminate()
        proc.wait(10)
