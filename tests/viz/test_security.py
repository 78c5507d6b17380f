"""What the server serves and to whom: static files only, same-origin WebSockets, loopback."""

from __future__ import annotations

import http.client
import socket

import pytest

from worminator.viz.server import STATIC_DIR


def get(srv, path: str, headers: dict | None = None):
    """GET ``path`` byte for byte (no client-side normalisation of ``..``)."""
    conn = http.client.HTTPConnection("127.0.0.1", srv.server.port, timeout=10)
    try:
        conn.putrequest("GET", path, skip_host=bool(headers and "Host" in headers), skip_accept_encoding=True)
        for k, v in (headers or {}).items():
            conn.putheader(k, v)
        conn.endheaders()
        resp = conn.getresponse()
        return resp.status, dict(resp.getheaders()), resp.read()
    finally:
        conn.close()


@pytest.fixture
def srv(make_server):
    return make_server(paused=True)


def test_serves_its_own_files(srv):
    status, headers, body = get(srv, "/")
    assert status == 200 and headers["Content-Type"].startswith("text/html")
    assert body == (STATIC_DIR / "index.html").read_bytes()
    csp = headers["Content-Security-Policy"]
    assert "default-src 'none'" in csp and "connect-src 'self'" in csp and "script-src 'self'" in csp
    assert headers["X-Content-Type-Options"] == "nosniff"
    for path, ctype in [("/app.js", "text/javascript"), ("/style.css", "text/css"),
                        ("/vendor/p5.min.js", "text/javascript"), ("/vendor/p5.LICENSE.txt", "text/plain"),
                        ("/index.html?v=1", "text/html")]:
        status, headers, body = get(srv, path)
        assert status == 200 and headers["Content-Type"].startswith(ctype), path
    status, _, body = get(srv, "/vendor/p5.LICENSE.txt")
    assert b"GNU LESSER GENERAL PUBLIC LICENSE" in body and b"Version 2.1" in body


def test_vendored_p5_is_the_pinned_1x():
    from worminator.viz import P5_VERSION

    assert P5_VERSION.startswith("1.")
    assert (STATIC_DIR / "vendor" / "p5.VERSION").read_text().strip() == P5_VERSION
    head = (STATIC_DIR / "vendor" / "p5.min.js").read_bytes()[:80]
    assert f"p5.js v{P5_VERSION}".encode() in head
    # the page itself names nothing outside its server
    for name in ("index.html", "app.js", "style.css"):
        text = (STATIC_DIR / name).read_text()
        assert "http://" not in text.replace("http://www.w3.org", "") and "https://" not in text, name
        assert "@import" not in text and "fonts.googleapis" not in text


@pytest.mark.parametrize("path", [
    "/../pyproject.toml",
    "/../server.py",
    "/../../../../../../etc/passwd",
    "/%2e%2e/server.py",
    "/%2E%2E/server.py",
    "/%2e%2e%2fserver.py",
    "/%2E%2E%2F%2E%2E%2Fcli%2Fviz_cmd.py",
    "/vendor/..%2f..%2fserver.py",
    "/vendor/%2e%2e/%2e%2e/server.py",
    "/..%5cserver.py",
    "/%5c..%5cserver.py",
    "/%252e%252e/server.py",
    "/.%2e/server.py",
    "/static/../server.py",
    "/./../server.py",
    "//etc/passwd",
    "/etc/passwd",
    "/%00index.html",
    "/index.html%00.js",
    "/%c0%ae%c0%ae/server.py",
    "/%ff",
    "/vendor/",
    "/nope.html",
])
def test_path_traversal_and_unknown_paths_are_refused(srv, path):
    status, headers, body = get(srv, path)
    assert status == 404, (path, status)
    assert b"def " not in body and b"root:" not in body and b"[project]" not in body


def test_non_path_targets_are_refused(srv):
    # an absolute-form request target (proxy style) is not a path of this server
    with socket.create_connection(("127.0.0.1", srv.server.port), timeout=10) as s:
        s.sendall(f"GET http://127.0.0.1:{srv.server.port}/ HTTP/1.1\r\nHost: 127.0.0.1:{srv.server.port}\r\n\r\n".encode())
        assert s.recv(100).startswith(b"HTTP/1.1 400")


def test_host_header_must_be_this_server(srv):
    port = srv.server.port
    for host in (f"127.0.0.1:{port}", f"localhost:{port}"):
        assert get(srv, "/", {"Host": host})[0] == 200
    for host in ("evil.example", f"evil.example:{port}", "127.0.0.1:1", f"127.0.0.1.evil.example:{port}"):
        assert get(srv, "/", {"Host": host})[0] == 421, host


def test_websocket_origin_must_be_the_page(srv, client_for):
    from websockets.exceptions import InvalidStatus

    port = srv.server.port
    # the page's own origin (and no origin: scripts) may connect
    assert client_for(srv, origin=f"http://127.0.0.1:{port}").hello["type"] == "hello"
    assert client_for(srv).hello["type"] == "hello"
    for origin in ("http://evil.example", f"http://evil.example:{port}", "http://127.0.0.1:1",
                   f"https://127.0.0.1:{port}", "null", f"http://localhost:{port}"):
        with pytest.raises(InvalidStatus) as exc:
            client_for(srv, origin=origin)
        assert exc.value.response.status_code == 403, origin


def test_websocket_path_needs_an_upgrade(srv):
    assert get(srv, "/ws")[0] == 426


def test_binds_loopback_by_default():
    from worminator.viz.server import VizServer

    assert VizServer(driver=None).host == "127.0.0.1"
    import inspect

    from worminator.cli import build_parser

    args = build_parser().parse_args(["viz"])
    assert args.host == "127.0.0.1" and args.port == 8765
    assert inspect.signature(VizServer).parameters["host"].default == "127.0.0.1"


def test_listens_only_on_loopback(srv):
    sockets = srv.server._server.sockets
    assert sockets and all(s.getsockname()[0] == "127.0.0.1" for s in sockets)
