"""Fixtures for the live view: real closed loops served on free ports, a WebSocket client."""

from __future__ import annotations

import json
import time

import pytest

pytest.importorskip("websockets")

from worminator.viz.protocol import unpack_frame  # noqa: E402


@pytest.fixture(scope="session")
def celegans():
    from worminator.connectome import load

    return load()


@pytest.fixture(scope="session")
def warm_kernels(celegans):
    """Compile the loop's kernels once (seconds when the numba cache is cold), so the first
    server's first tick is not mistaken for a stalled run."""
    from worminator.loop import ClosedLoop, LoopConfig

    loop = ClosedLoop(LoopConfig(n_robots=1), connectome=celegans)
    loop.want_fired = True
    loop.step()
    return True


@pytest.fixture
def make_server(celegans, warm_kernels):
    """make_server(n_robots=1, speed=1.0, paused=False) -> a started ServerThread on a free
    port, serving a LiveDriver over a real ClosedLoop; stopped after the test."""
    from worminator.loop import ClosedLoop, LoopConfig
    from worminator.viz.driver import LiveDriver
    from worminator.viz.server import ServerThread

    started = []

    def make(n_robots: int = 1, speed: float = 1.0, paused: bool = False, **kwargs):
        loop = ClosedLoop(LoopConfig(n_robots=n_robots, seed=0), connectome=celegans)
        srv = ServerThread(LiveDriver(loop, speed=speed, paused=paused), port=0, **kwargs).start()
        started.append(srv)
        return srv

    yield make
    for srv in started:
        srv.stop()


class Client:
    """A real WebSocket client (websockets.sync) speaking the view's protocol."""

    def __init__(self, ws_url: str, origin: str | None = None) -> None:
        from websockets.sync.client import connect

        self._cm = connect(ws_url, origin=origin, open_timeout=10, close_timeout=1, compression=None)
        self.ws = self._cm.__enter__()
        self.texts: list[dict] = []
        first = json.loads(self.ws.recv(10))
        assert first["type"] == "hello"
        self.hello = first

    def close(self) -> None:
        self._cm.__exit__(None, None, None)

    def drain(self, duration_s: float) -> list:
        """Read every frame for duration_s (keeps the client caught up); returns them."""
        out, end = [], time.monotonic() + duration_s
        while time.monotonic() < end:
            out.append(self.frame())
        return out

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def send(self, **msg) -> None:
        self.ws.send(json.dumps(msg))

    def _recv(self, timeout_s: float):
        m = self.ws.recv(timeout_s)
        if isinstance(m, str):
            self.texts.append(json.loads(m))
        return m

    def frame(self, timeout_s: float = 5.0):
        """The next state frame (decoded); text messages meanwhile go to ``texts``."""
        deadline = time.monotonic() + timeout_s
        while True:
            m = self._recv(max(deadline - time.monotonic(), 0.01))
            if isinstance(m, bytes):
                return unpack_frame(m)

    def raw_frame(self, timeout_s: float = 5.0) -> bytes:
        deadline = time.monotonic() + timeout_s
        while True:
            m = self._recv(max(deadline - time.monotonic(), 0.01))
            if isinstance(m, bytes):
                return m

    def text(self, pred, timeout_s: float = 5.0) -> dict:
        """The first text message (already received or next) for which pred(msg) holds."""
        deadline = time.monotonic() + timeout_s
        seen = 0
        while True:
            for k in range(seen, len(self.texts)):
                if pred(self.texts[k]):
                    return self.texts.pop(k)
            seen = len(self.texts)
            self._recv(max(deadline - time.monotonic(), 0.01))

    def request(self, timeout_s: float = 10.0, **msg) -> dict:
        """Send a control; return its ack or error (replies to one client come in order)."""
        self.texts = [t for t in self.texts if t["type"] not in ("ack", "error")]
        self.send(**msg)
        return self.text(lambda t: t["type"] in ("ack", "error"), timeout_s)

    def request_raw(self, raw, timeout_s: float = 10.0) -> dict:
        self.texts = [t for t in self.texts if t["type"] not in ("ack", "error")]
        self.ws.send(raw)
        return self.text(lambda t: t["type"] in ("ack", "error"), timeout_s)

    def frames_until(self, pred, timeout_s: float = 10.0):
        """Frames until pred(frame) holds; returns that frame (TimeoutError otherwise)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            f = self.frame(max(deadline - time.monotonic(), 0.01))
            if pred(f):
                return f
        raise TimeoutError("no frame matched")


@pytest.fixture
def client_for():
    opened = []

    def make(srv, origin: str | None = None) -> Client:
        c = Client(srv.ws_url, origin=origin)
        opened.append(c)
        return c

    yield make
    for c in opened:
        try:
            c.close()
        except Exception:
            pass
