"""The live view: a replay streams its topics to a Foxglove WebSocket client.

The client is ``live_client.py`` in its own process (the ``websockets`` package, loopback only,
every wait bounded); it offers both Foxglove subprotocols (``foxglove.sdk.v1``, served by
foxglove-sdk, and ``foxglove.websocket.v1``): reads the server's ``advertise`` of channels,
subscribes to ``/control``, and decodes the binary ``messageData`` frames (opcode 1,
subscription id u32, log time u64, payload). A second client, in the test, offers only
``foxglove.websocket.v1`` (served by :mod:`vortexnav.io.live_ws`) and must get every
/control message; a client offering neither is refused with the reason.
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("foxglove")
pytest.importorskip("websockets.sync.client")

from vortexnav.io.live import LiveSink

CLIENT = Path(__file__).with_name("live_client.py")
WAIT_S = 60.0
WANT = 10  # /control messages the client must receive (of 300 streamed)


class _Gate:
    """The sink, holding the replay at its first /control message until the client (another
    process, maybe slow to get a core) has subscribed: then no wait depends on the machine's
    load."""

    def __init__(self, sink, subscribed: threading.Event) -> None:
        self.sink, self.subscribed, self.open = sink, subscribed, False

    def add_channel(self, *args) -> None:
        self.sink.add_channel(*args)

    def log(self, topic, t_ns, data) -> None:
        if topic == "/control" and not self.open:
            assert self.subscribed.wait(WAIT_S), "the client did not subscribe to /control"
            time.sleep(0.5)  # the server handles the subscription
            self.open = True
        self.sink.log(topic, t_ns, data)


def test_live_replay_streams_control(database, tmp_path):
    from vortexnav.io.reader import Recording
    from vortexnav.pipeline.replay import ReplayOptions, replay
    from vortexnav.resources import scenario

    with LiveSink(0) as sink:
        client = subprocess.Popen(
            [sys.executable, str(CLIENT), sink.url, "/control", str(WANT), str(WAIT_S)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            lines: list[str] = []
            ready, subscribed = threading.Event(), threading.Event()

            def read() -> None:
                for line in client.stdout:
                    lines.append(line.rstrip("\n"))
                    if line.startswith("ready"):
                        ready.set()
                    elif line.startswith("subscribed /control"):
                        subscribed.set()

            reader = threading.Thread(target=read, daemon=True)
            reader.start()
            assert ready.wait(30), client.stderr.read() if client.poll() is not None else ""
            opts = ReplayOptions(max_time_s=10.0)
            r = replay(
                database.path,
                scenario("A"),
                tmp_path / "A.mcap",
                options=opts,
                progress=False,
                sinks=(_Gate(sink, subscribed),),
            )
            client.wait(WAIT_S)
            reader.join(5)
        finally:
            if client.poll() is None:
                client.kill()
    assert client.returncode == 0, client.stderr.read()
    topics = {}
    control = []
    for line in lines:
        kind, rest = line.split(" ", 1) if " " in line else (line, "")
        if kind == "advertise" and rest.count(" ") == 2:
            topic, schema, encoding = rest.split(" ")
            topics[topic] = (schema, encoding)
        elif kind == "message":
            t, payload = rest.split(" ", 1)
            control.append((int(t), json.loads(payload)))
    for topic, schema in {
        "/camera/image": "foxglove.CompressedImage",
        "/scan": "foxglove.LaserScan",
        "/tf": "foxglove.FrameTransforms",
        "/grid": "foxglove.Grid",
    }.items():
        assert topics.get(topic) == (schema, "protobuf"), (topic, sorted(topics))
    assert topics["/control"][1] == "json"
    assert len(control) == WANT, (len(control), r.steps, lines[-5:])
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


def test_cli_replay_live(database, tmp_path):
    from click.testing import CliRunner

    from vortexnav.cli.main import cli
    from vortexnav.resources import shipped

    out = tmp_path / "r.mcap"
    scenario = str(shipped("datasets/scenarios/A.toml"))
    args = ["replay", "--db", str(database.path), "--scenario", scenario]
    args += ["--out", str(out), "--max-time", "0.5", "--live", "--port", "0"]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    assert "live view: open ws://127.0.0.1:" in r.output
    assert out.is_file()


class _GateV1:
    """The sink, holding the replay at its first /control message until the
    ``foxglove.websocket.v1`` client's subscription reached the server."""

    def __init__(self, sink) -> None:
        self.sink, self.open = sink, False

    def add_channel(self, *args) -> None:
        self.sink.add_channel(*args)

    def log(self, topic, t_ns, data) -> None:
        if topic == "/control" and not self.open:
            deadline = time.monotonic() + WAIT_S
            while not self.sink.subscribed("/control"):
                assert time.monotonic() < deadline, "the client did not subscribe to /control"
                time.sleep(0.01)
            self.open = True
        self.sink.log(topic, t_ns, data)


def _v1_client(url: str, got: dict, stop: threading.Event) -> None:
    """A client of the published protocol only: serverInfo, advertise, subscribe to /control
    (subscription id 3), then every messageData frame of it."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    with connect(url, subprotocols=["foxglove.websocket.v1"], open_timeout=10) as ws:
        got["subprotocol"] = ws.subprotocol
        while not stop.is_set():
            try:
                frame = ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            except ConnectionClosed:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                got.setdefault("ops", []).append(msg["op"])
                for ch in msg.get("channels", []) if msg["op"] == "advertise" else []:
                    got.setdefault("channels", {})[ch["topic"]] = ch
                    if ch["topic"] == "/control":
                        sub = {"id": 3, "channelId": ch["id"]}
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
            else:
                op, sub_id, log_ns = struct.unpack_from("<BIQ", frame)
                got.setdefault("frames", []).append((op, sub_id, log_ns, frame[13:]))


def test_a_websocket_v1_client_receives_every_control_message(database, tmp_path):
    """A client offering only ``foxglove.websocket.v1`` (Lichtblick, older Foxglove apps)
    connects, subscribes to /control and receives every /control message after its
    subscription, each field-equal to the recorded message, with the recorded log time."""
    from vortexnav.io.reader import Recording
    from vortexnav.pipeline.replay import ReplayOptions, replay
    from vortexnav.resources import scenario

    got: dict = {}
    stop = threading.Event()
    with LiveSink(0) as sink:
        client = threading.Thread(target=_v1_client, args=(sink.url, got, stop), daemon=True)
        client.start()
        opts = ReplayOptions(max_time_s=4.0)
        r = replay(
            database.path, scenario("A"), tmp_path / "A.mcap", options=opts, progress=False,
            sinks=(_GateV1(sink),),
        )  # fmt: skip
        recorded = list(Recording.open(r.path).messages(["/control"], decode=False))
        deadline = time.monotonic() + WAIT_S
        while len(got.get("frames", [])) < len(recorded) and time.monotonic() < deadline:
            time.sleep(0.05)
        stop.set()
        client.join(10)
    assert got["subprotocol"] == "foxglove.websocket.v1"
    assert got["ops"][0] == "serverInfo" and "advertise" in got["ops"]
    ch = got["channels"]["/control"]
    assert (ch["encoding"], ch["schemaName"], ch["schemaEncoding"]) == (
        "json", "vortexnav.Control", "jsonschema",
    )  # fmt: skip
    assert got["channels"]["/camera/image"]["schemaName"] == "foxglove.CompressedImage"
    frames = got["frames"]
    assert len(recorded) == r.steps == len(frames) > 100
    for (op, sub_id, log_ns, payload), (_, t_ns, data) in zip(frames, recorded, strict=True):
        assert (op, sub_id, log_ns) == (1, 3, t_ns)
        assert json.loads(payload) == json.loads(data)


def test_a_client_offering_neither_subprotocol_is_refused_with_the_reason(caplog):
    """HTTP 400 whose body names the subprotocols to offer, and one log line."""
    import logging

    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    caplog.set_level(logging.INFO, logger="vortexnav.io.live_ws")
    with LiveSink(0) as sink:
        with pytest.raises(InvalidStatus) as err:
            connect(sink.url, subprotocols=["x.v1"], open_timeout=10)
    response = err.value.response
    assert response.status_code == 400
    assert b"foxglove.websocket.v1" in response.body and b"offered: x.v1" in response.body
    lines = [r.getMessage() for r in caplog.records if r.name == "vortexnav.io.live_ws"]
    assert len(lines) == 1 and "x.v1" in lines[0], lines
