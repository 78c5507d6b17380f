"""The live view's protocol against a real closed loop, with a real WebSocket client."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from worminator.viz.protocol import (
    FLAG_PAUSED,
    HEADER_WORDS,
    MESSAGES,
    ProtocolError,
    frame_words,
    pack_frame,
    parse_message,
    unpack_frame,
)

# -- units --------------------------------------------------------------------------------------


def test_frame_round_trip_and_layout():
    poses = np.array([[1.5, -2.0, 0.25], [0.0, 3.0, -3.0]])
    act = np.linspace(0, 1, 5, dtype=np.float32)
    fired = np.array([0, 1, 0, 0, 1], bool)
    raw = pack_frame(12.4, 62, 2.0, FLAG_PAUSED, 1, poses, [True, False], [2, 4], act, fired)
    assert len(raw) == 4 * frame_words(2, 5) == 4 * (HEADER_WORDS + 5 * 2 + 2 * 5)
    words = np.frombuffer(raw, "<f4")
    assert words[:HEADER_WORDS].tolist() == pytest.approx([1, 12.4, 2, 5, 1, 62, 2.0, FLAG_PAUSED])
    f = unpack_frame(raw)
    assert f.paused and f.tick == 62 and f.focus_robot == 1
    np.testing.assert_allclose(f.poses, poses, rtol=1e-6)
    assert f.touch.tolist() == [1, 0] and f.action.tolist() == [2, 4]
    np.testing.assert_array_equal(f.activity, act)
    assert f.fired.tolist() == [0, 1, 0, 0, 1]
    # a replay frame has no cells
    assert unpack_frame(pack_frame(0, 0, 1, 0, 0, poses[:1], [0], [0], None, None)).n_cells == 0
    with pytest.raises(ValueError):
        unpack_frame(raw[:-4])


@pytest.mark.parametrize("raw, needle", [
    ("{", "not JSON"),
    ("[1, 2]", "JSON object"),
    ('"pause"', "JSON object"),
    ('{"kind": "pause"}', "\"type\""),
    ('{"type": 3}', "\"type\""),
    ('{"type": "explode"}', "unknown message type"),
    ('{"type": "pause", "now": true}', "unknown field 'now'"),
    ('{"type": "speed"}', "missing field 'factor'"),
    ('{"type": "speed", "factor": "fast"}', "finite number"),
    ('{"type": "speed", "factor": true}', "finite number"),
    ('{"type": "speed", "factor": NaN}', "finite number"),
    ('{"type": "speed", "factor": 1e9}', "factor must be in"),
    ('{"type": "stimulate", "cells": "AVAL"}', "list of at most"),
    ('{"type": "stimulate", "cells": []}', "non-empty list"),
    ('{"type": "stimulate", "cells": [1]}', "cell names"),
    ('{"type": "stimulate", "cells": ["AVAL"], "robot": 0.5}', "robot index"),
    ('{"type": "ablate", "target": "table1-gaba", "on": "yes"}', "true or false"),
    ('{"type": "ablate", "target": "", "on": true}', "non-empty string"),
    ('{"type": "focus", "robot": "0"}', "an integer"),
    ('{"type": "step", "ticks": 0}', "ticks must be in"),
    ('{"type": "seek", "t_s": -1}', "t_s must be >= 0"),
])
def test_parse_message_refuses(raw, needle):
    with pytest.raises(ProtocolError) as exc:
        parse_message(raw)
    assert needle in str(exc.value)


def test_parse_message_accepts_every_type():
    examples = {"pause": {}, "resume": {}, "step": {"ticks": 2}, "speed": {"factor": 2.5}, "reset": {},
                "stimulate": {"cells": ["AVAL"], "robot": None}, "ablate": {"target": "x", "on": False},
                "focus": {"robot": 0}, "seek": {"t_s": 1.0}, "status": {}, "ping": {"id": 7}}
    assert set(examples) == set(MESSAGES)
    for t, fields in examples.items():
        assert parse_message(json.dumps({"type": t, **fields})) == {"type": t, **fields}
    with pytest.raises(ProtocolError):
        parse_message(b'{"type": "pause"}')


def test_a_viewer_that_drops_frames_keeps_their_spikes():
    from worminator.viz.driver import Snapshot
    from worminator.viz.server import _Viewer

    def snap(tick, fired_cells):
        fired = np.zeros((2, 4), bool)
        fired[1, fired_cells] = True
        return Snapshot(0.2 * tick, tick, 1.0, 0, np.zeros((2, 3)), np.zeros(2, bool), np.zeros(2, np.int8),
                        np.full((2, 4), 0.5, np.float32), fired, 0)

    v = _Viewer(ws=None, focus=1)
    for tick, cells in ((1, [0]), (2, []), (3, [3])):
        v.offer(snap(tick, cells))
    f = unpack_frame(v.take_frame())
    assert v.dropped_frames == 2 and f.tick == 3 and f.focus_robot == 1
    assert f.fired.tolist() == [1, 0, 0, 1]
    v.offer(snap(4, []))
    assert unpack_frame(v.take_frame()).fired.tolist() == [0, 0, 0, 0]


# -- live ----------------------------------------------------------------------------------------


def test_hello_describes_the_run(make_server, client_for, celegans):
    srv = make_server()
    c = client_for(srv)
    h = c.hello
    loop = srv.server.driver.loop
    assert h["mode"] == "live" and h["protocol"] == 1 and h["n_robots"] == 1
    assert h["cells"] == list(loop.network.cells) and len(h["cells"]) == 397
    assert h["kinds"] == [celegans.info[n].kind for n in h["cells"]]
    assert h["brain_dt_s"] == pytest.approx(loop.brain_dt_s)
    assert set(h["layouts"]) == {"arbitrary", "class", "body"}
    for lay in h["layouts"].values():
        pos = np.array(lay["positions"])
        assert pos.shape == (397, 2) and pos.min() >= 0 and pos.max() <= 1
    # the arena: the paper's 9.5 m ring
    assert h["arena"]["circles"] == [[0.0, 0.0, 9.5]]
    assert h["arena"]["bounds_m"] == [-9.5, -9.5, 9.5, 9.5]
    assert h["sensor"]["sector_rad"] == pytest.approx([-math.pi / 6, math.pi / 6])
    assert h["sensor"]["range_m"] == pytest.approx(0.5)
    # groups: Table 1 first, as cell indices
    assert h["table1_groups"] == ["table1-gaba", "table1-serotonin", "table1-dopamine"]
    assert list(h["groups"])[:3] == h["table1_groups"]
    assert {h["cells"][i] for i in h["groups"]["table1-dopamine"]} == {"ADEL", "ADER"}
    assert h["removed"] == [] and h["ablated"] == []
    assert h["status"]["paused"] is False and h["status"]["speed"] == 1.0


def test_frames_stream_at_about_30_per_second(make_server, client_for):
    srv = make_server(speed=2.0)
    c = client_for(srv)
    raw = c.raw_frame()
    assert len(raw) == 4 * (HEADER_WORDS + 5 * 1 + 2 * 397)
    t0, n = time.monotonic(), 0
    frames = []
    while time.monotonic() - t0 < 1.5:
        frames.append(c.frame())
        n += 1
    rate = n / (time.monotonic() - t0)
    assert 15 <= rate <= 45, rate
    last = frames[-1]
    assert last.n_robots == 1 and last.n_cells == 397 and not last.paused
    assert last.tick > frames[0].tick  # the run advances on its own
    assert np.all((last.activity >= 0) & (last.activity <= 1))
    assert set(np.unique(last.fired)) <= {0.0, 1.0}
    assert np.all(np.isfinite(last.poses))


def test_pause_step_resume_and_speed(make_server, client_for):
    srv = make_server(speed=1.0)
    c = client_for(srv)
    assert c.request(type="pause")["request"] == "pause"
    st = c.text(lambda t: t["type"] == "status" and t["paused"])
    time.sleep(0.1)
    a = c.frames_until(lambda f: f.paused)
    time.sleep(0.6)
    b = c.frame()
    assert b.paused and b.tick == a.tick and b.t_s == a.t_s
    assert c.request(type="step", ticks=3)["tick"] == st["tick"] + 3 == a.tick + 3
    assert c.frames_until(lambda f: f.tick == a.tick + 3).t_s == pytest.approx(a.t_s + 3 * 0.2, abs=1e-4)
    # speed: simulated seconds per wall second
    assert c.request(type="speed", factor=4.0)["request"] == "speed"
    assert c.request(type="resume")["request"] == "resume"
    c.frames_until(lambda f: not f.paused)
    w0 = time.monotonic()
    frames = c.drain(1.5)
    rate = (frames[-1].t_s - frames[0].t_s) / (time.monotonic() - w0)
    assert frames[-1].speed == 4.0
    assert 1.5 < rate < 5.0, rate  # x4, or what a busy machine manages (well above x1)
    err = c.request(type="step")
    assert err["type"] == "error" and "pause" in err["message"]


def test_stimulate_fires_the_cell_in_the_stream(make_server, client_for):
    srv = make_server(paused=True)
    c = client_for(srv)
    idx = c.hello["cells"].index("AVM")
    ack = c.request(type="stimulate", cells=["AVM"])
    assert ack["type"] == "ack" and ack["cells"] == ["AVM"]
    # it fires at the robot's next brain tick (a robot running a motor program skips ticks)
    fired_at = None
    for _ in range(30):
        c.request(type="step")
        f = c.frame()
        while f.tick == 0:
            f = c.frame()
        if f.fired[idx]:
            fired_at = f.tick
            break
    assert fired_at is not None
    # one-shot: the following frames do not repeat it
    c.request(type="step")
    f = c.frames_until(lambda f: f.tick == fired_at + 1)
    assert f.fired[idx] == 0
    # a group name stimulates its cells
    ack = c.request(type="stimulate", cells=["table1-dopamine"], robot=0)
    assert sorted(ack["cells"]) == ["ADEL", "ADER"]


def test_ablation_toggles_the_network_live(make_server, client_for):
    srv = make_server(speed=5.0)
    c = client_for(srv)
    gaba = c.hello["groups"]["table1-gaba"]
    ack = c.request(type="ablate", target="table1-gaba", on=True)
    assert ack["type"] == "ack" and ack["n_removed"] == len(gaba) == 26
    st = c.text(lambda t: t["type"] == "status" and t["removed"])
    assert st["removed"] == sorted(gaba) and st["ablated"] == ["table1-gaba"]
    assert srv.server.driver.loop.network.removed.sum() == 26
    # a viewer arriving now is told in its hello
    other = client_for(srv)
    assert other.hello["removed"] == sorted(gaba) and other.hello["ablated"] == ["table1-gaba"]
    # ablated cells stay silent while the run goes on, even when stimulated
    c.request(type="stimulate", cells=["DD1", "VD1"])
    t_end = time.monotonic() + 1.5
    while time.monotonic() < t_end:
        f = c.frame()
        assert np.all(f.activity[gaba] == 0) and np.all(f.fired[gaba] == 0)
    assert f.tick > 3
    # both toggles compose; turning one off restores only its cells
    c.request(type="ablate", target="table1-dopamine", on=True)
    st = c.text(lambda t: t["type"] == "status" and len(t["removed"]) == 28)
    assert c.request(type="ablate", target="table1-gaba", on=False)["n_removed"] == 2
    st = c.text(lambda t: t["type"] == "status" and len(t["removed"]) == 2)
    assert [c.hello["cells"][i] for i in st["removed"]] == ["ADEL", "ADER"]
    # single cells too
    assert c.request(type="ablate", target="AVAL", on=True)["n_removed"] == 3


def test_reset_goes_back_to_the_start(make_server, client_for):
    srv = make_server(speed=20.0)
    c = client_for(srv)
    moved = c.frames_until(lambda f: f.tick > 20 and np.hypot(*f.poses[0, :2]) > 0.1, timeout_s=20)
    assert moved.t_s > 3.9
    # a viewer joining now gets the path so far
    late = client_for(srv)
    trail = late.hello["history"]["trails"][0]
    assert len(trail) >= 2 and trail[0] == [0.0, 0.0]
    assert np.hypot(*(np.array(trail[-1]) - late.frame().poses[0, :2])) < 0.5
    assert c.request(type="reset")["request"] == "reset"
    st = c.text(lambda t: t["type"] == "status" and t["resets"] == 1)
    assert st["t_s"] < 1.0
    f = c.frames_until(lambda f: f.tick < moved.tick)
    assert f.t_s < 1.5
    c.request(type="pause")
    c.request(type="reset")
    f = c.frames_until(lambda f: f.tick == 0 and f.paused)
    assert f.t_s == 0.0 and f.poses[0].tolist() == pytest.approx([0.0, 0.0, 0.0])
    assert client_for(srv).hello["history"]["trails"] == [[[0.0, 0.0]]]


def test_malformed_messages_get_errors_and_the_connection_stays(make_server, client_for):
    srv = make_server(speed=5.0)
    c = client_for(srv)
    cases = [
        "not json at all",
        "{\"type\": \"pause\"",
        "[]",
        json.dumps({"type": "launch"}),
        json.dumps({"type": "speed", "factor": "fast"}),
        json.dumps({"type": "stimulate", "cells": "AVAL"}),
        json.dumps({"type": "ablate", "target": "table1-gaba", "on": 1}),
        json.dumps({"type": "stimulate", "cells": ["NOSUCHCELL"]}),
        json.dumps({"type": "stimulate", "cells": ["AVAL"], "robot": 5}),
        json.dumps({"type": "ablate", "target": "no-such-group", "on": True}),
        json.dumps({"type": "focus", "robot": 3}),
        json.dumps({"type": "seek", "t_s": 1.0}),
        b"\x00\x01binary",
        "{" * 5000,
    ]
    for raw in cases:
        reply = c.request_raw(raw)
        assert reply["type"] == "error", (raw, reply)
        assert isinstance(reply["message"], str) and reply["message"]
    assert "NOSUCHCELL" in c.request(type="stimulate", cells=["NOSUCHCELL"])["message"]
    # still connected, still streaming, and the run was not disturbed
    assert c.request(type="ping", id=3) == {"type": "ack", "request": "ping", "id": 3,
                                            "sent_frames": pytest.approx(0, abs=10**6),
                                            "dropped_frames": pytest.approx(0, abs=10**6)}
    f0 = c.frame()
    f1 = c.frames_until(lambda f: f.tick > f0.tick)
    assert f1.n_cells == 397
    assert srv.server.driver.status()["error"] == ""


def test_several_viewers_and_a_slow_one_does_not_stall_the_run(make_server, client_for):
    srv = make_server(speed=5.0)
    fast = client_for(srv)
    slow = client_for(srv)  # connected but never reads
    slow.request(type="focus", robot=0)
    t0 = fast.frame()
    time0 = time.monotonic()
    n = 0
    while time.monotonic() - time0 < 2.0:
        fast.frame()
        n += 1
    t1 = fast.frame()
    assert n / 2.0 > 15  # the reading viewer keeps its frame rate
    assert t1.t_s - t0.t_s > 2.0  # the run keeps going (x5; well above x1 even on a busy machine)
    assert srv.server.viewers == 2
    # the slow viewer was sent what it could take and then dropped frames, not queued them
    ping = slow.request(type="ping")
    assert ping["type"] == "ack"
