"""A Foxglove WebSocket client for the live-view test, run as its own process (no GIL shared
with the replay): ``python live_client.py URL TOPIC N TIMEOUT_S``.

Prints ``ready`` once connected, ``advertise TOPIC SCHEMA ENCODING`` for each channel, then one
``message LOG_TIME_NS PAYLOAD`` line per message of TOPIC, until N messages or the timeout.
Loopback only; every wait is bounded."""

from __future__ import annotations

import json
import struct
import sys
import time

from websockets.sync.client import connect


def main(url: str, topic: str, want: int, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    got = 0
    with connect(
        url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], open_timeout=10
    ) as ws:
        print("ready", flush=True)
        while got < want and time.monotonic() < deadline:
            try:
                frame = ws.recv(timeout=max(0.01, deadline - time.monotonic()))
            except TimeoutError:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") != "advertise":
                    continue
                for ch in msg["channels"]:
                    print("advertise", ch["topic"], ch["schemaName"], ch["encoding"], flush=True)
                    if ch["topic"] == topic:
                        sub = {"id": 7, "channelId": ch["id"]}
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
            elif frame[0] == 1 and struct.unpack_from("<I", frame, 1)[0] == 7:
                log_ns = struct.unpack_from("<Q", frame, 5)[0]
                print("message", log_ns, frame[13:].decode(), flush=True)
                got += 1


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
