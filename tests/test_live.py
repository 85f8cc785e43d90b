"""The live view: a replay streams its topics to a Foxglove WebSocket client (issue 13).

The client is the test itself (the ``websockets`` package, loopback only, every wait bounded):
it speaks the Foxglove WebSocket protocol (``foxglove.sdk.v1``, or ``.websocket.v1``): reads the
server's ``advertise`` of channels, subscribes to ``/control``, and decodes the binary
``messageData`` frames (opcode 1, subscription id u32, log time u64, payload).
"""

from __future__ import annotations

import json
import struct
import threading
import time

import pytest

pytest.importorskip("foxglove")
ws_client = pytest.importorskip("websockets.sync.client")

from vortexnav.io.live import LiveSink  # noqa: E402

WAIT_S = 60.0


def _collect(url: str, want: int, got: dict, ready: threading.Event) -> None:
    """Subscribe to /control as soon as it is advertised; keep `want` messages."""
    deadline = time.monotonic() + WAIT_S
    with ws_client.connect(
        url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], open_timeout=10
    ) as ws:
        ready.set()
        sub_id = 7
        while time.monotonic() < deadline and len(got.setdefault("control", [])) < want:
            try:
                frame = ws.recv(timeout=max(0.01, deadline - time.monotonic()))
            except TimeoutError:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    for ch in msg["channels"]:
                        got.setdefault("topics", {})[ch["topic"]] = ch
                        if ch["topic"] == "/control":
                            sub = {
                                "op": "subscribe",
                                "subscriptions": [{"id": sub_id, "channelId": ch["id"]}],
                            }
                            ws.send(json.dumps(sub))
            elif frame[0] == 1:
                sid, log_ns = struct.unpack_from("<IQ", frame, 1)
                if sid == sub_id:
                    got["control"].append((log_ns, json.loads(frame[13:])))


def test_live_replay_streams_control(database, tmp_path):
    from vortexnav.replay import ReplayOptions, replay
    from vortexnav.resources import scenario

    got: dict = {}
    ready = threading.Event()
    with LiveSink(0) as sink:
        client = threading.Thread(target=_collect, args=(sink.url, 20, got, ready), daemon=True)
        client.start()
        assert ready.wait(15)
        time.sleep(0.2)  # the client is connected before the first channel is advertised
        opts = ReplayOptions(max_time_s=6.0)
        r = replay(
            database.path,
            scenario("A"),
            tmp_path / "A.mcap",
            options=opts,
            progress=False,
            sinks=(sink,),
        )
        client.join(WAIT_S)
    assert not client.is_alive()
    topics = got["topics"]
    for topic, schema in {
        "/camera/image": "foxglove.CompressedImage",
        "/scan": "foxglove.LaserScan",
        "/tf": "foxglove.FrameTransforms",
        "/grid": "foxglove.Grid",
        "/control": None,
    }.items():
        assert topic in topics, sorted(topics)
        if schema:
            assert topics[topic]["schemaName"] == schema
            assert topics[topic]["encoding"] == "protobuf"
    assert topics["/control"]["encoding"] == "json"
    control = got["control"]
    assert len(control) == 20, (len(control), r.steps)
    from vortexnav.io.reader import Recording

    df = Recording.open(r.path).control_frame()
    by_step = {int(s): row for s, row in zip(df.step, df.to_dict("records"), strict=True)}
    for log_ns, msg in control:  # what was streamed is what was recorded
        row = by_step[msg["step"]]
        assert log_ns == row["t_ns"]
        for key in ("v", "omega", "phi_dot", "e_px", "H", "key_index"):
            assert msg[key] == row[key], key


def test_port_in_use_is_an_error():
    from vortexnav.errors import ConfigError

    with LiveSink(0) as first, pytest.raises(ConfigError, match="cannot listen"):
        LiveSink(first.port)
