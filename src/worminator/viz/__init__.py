"""The live web view: the closed loop in a browser, as in the paper's Figure 1.

Neurons on the left (a grid in arbitrary order, by class, or by body position; motor
neurons and muscles red; depolarisation as expanding pale-blue highlights), the arena on the
right (robots in cyan leaving gray trails, the laser's frontal sector, touch events), with
controls to pause, change speed, stimulate cells by electrode, toggle ablations, trace cells,
reset, and replay runs saved by ``worminator run``.

    from worminator.loop import ClosedLoop, LoopConfig
    from worminator.viz import LiveDriver, ServerThread

    with ServerThread(LiveDriver(ClosedLoop(LoopConfig(n_robots=1))), port=8765) as srv:
        print(srv.url)      # open it in a browser
        ...

``worminator viz`` does the same from the command line. The page is served by the same
process (``websockets``) with p5.js vendored in ``static/vendor`` (pinned below); it makes
no request outside this server. Protocol and security: ``docs/viz.md``.
"""

from __future__ import annotations

#: the vendored p5.js (``static/vendor/p5.min.js``; refresh with ``scripts/refresh_p5.sh``).
P5_VERSION = "1.11.13"

__all__ = ["P5_VERSION", "LiveDriver", "ReplayDriver", "ServerThread", "VizError", "VizServer"]


def __getattr__(name: str):
    # the server imports websockets; keep `import worminator.viz` light
    if name in ("LiveDriver", "ReplayDriver"):
        from worminator.viz import driver

        return getattr(driver, name)
    if name in ("ServerThread", "VizError", "VizServer"):
        from worminator.viz import server

        return getattr(server, name)
    raise AttributeError(f"module 'worminator.viz' has no attribute {name!r}")
