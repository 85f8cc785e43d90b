"""A Foxglove WebSocket client for the live-view test, run as its own process (no GIL shared
with the replay): ``python live_client.py URL TOPIC N TIMEOUT_S``.

Prints ``ready`` once connected, ``advertise TOPIC SCHEMA ENCODING`` for each channel,
``subscribed TOPIC`` once it asked for TOPIC, then one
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
    channel, sub_ids, asked = None, set(), 0.0
    with connect(
        url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], open_timeout=10
    ) as ws:
        print("ready", flush=True)
        while got < want and time.monotonic() < deadline:
            if channel is not None and got == 0 and time.monotonic() - asked > 1.0:
                # foxglove-sdk 0.30 may drop a subscription sent right after the advertise
                # ("subscribe to unknown channel"): ask again until a message comes
                sub_ids.add(len(sub_ids) + 7)
                sub = {"id": max(sub_ids), "channelId": channel}
                ws.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
                asked = time.monotonic()
                print("subscribed", topic, flush=True)
            try:
                frame = ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") != "advertise":
                    continue
                for ch in msg["channels"]:
                    print("advertise", ch["topic"], ch["schemaName"], ch["encoding"], flush=True)
                    if ch["topic"] == topic:
                        channel = ch["id"]
            elif frame[0] == 1 and struct.unpack_from("<I", frame, 1)[0] in sub_ids:
                log_ns = struct.unpack_from("<Q", frame, 5)[0]
                print("message", log_ns, frame[13:].decode(), flush=True)
                got += 1


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
