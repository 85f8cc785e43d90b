"""A live view: every message a :class:`~vortexnav.io.writer.Recorder` writes, also streamed
to the Foxglove app over its WebSocket protocol (``vortexnav replay --live``).

The sink gets the bytes the recorder has already serialized, with the same schemas (Foxglove's
protobuf schemas, the JSON schema of ``/control``), so messages are built and encoded once,
in one way, for the file and the live view alike. It needs the optional extra
``pip install 'vortexnav[live]'`` (``foxglove-sdk``). Open the Foxglove app, *Open connection*,
``ws://localhost:8765``, and import the shipped layout (``vortexnav data`` lists it).

The server listens on ``host`` (loopback by default). Messages to a slow client are dropped by
the server (its backlog is bounded), never slowing the replay down.
"""

from __future__ import annotations

import logging

from vortexnav.errors import ConfigError

log = logging.getLogger(__name__)


class LiveSink:
    """A Foxglove WebSocket server fed by a recorder.

    Args:
        port: TCP port (0: any free port; :attr:`port` tells which).
        host: address to bind (``127.0.0.1``: this machine only).
        name: the server name shown in the Foxglove app.
    """

    def __init__(self, port: int = 8765, *, host: str = "127.0.0.1", name: str = "vortexnav"):
        try:
            import foxglove
        except ImportError:
            raise ConfigError("--live needs the extra: pip install 'vortexnav[live]'") from None
        if not 0 <= int(port) <= 65535:
            raise ConfigError(f"--port must be in 0..65535, got {port}")
        self._fg = foxglove
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name=name, host=host, port=int(port), context=self._context
            )
        except Exception as err:  # the SDK raises its own error types (e.g. port in use)
            raise ConfigError(f"--live: cannot listen on {host}:{port} ({err})") from None
        self._channels: dict[str, object] = {}
        self.host = host
        log.info("live view on ws://%s:%d", host, self.port)

    @property
    def port(self) -> int:
        return int(self._server.port)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def add_channel(
        self,
        topic: str,
        schema_name: str,
        schema_encoding: str,
        schema_data: bytes,
        message_encoding: str,
    ) -> None:
        """Advertise ``topic`` (called by the recorder when it registers the channel)."""
        schema = self._fg.Schema(name=schema_name, encoding=schema_encoding, data=schema_data)
        self._channels[topic] = self._fg.Channel(
            topic, schema=schema, message_encoding=message_encoding, context=self._context
        )

    def log(self, topic: str, t_ns: int, data: bytes) -> None:
        """Send one serialized message of ``topic`` with log time ``t_ns``."""
        self._channels[topic].log(data, log_time=int(t_ns))

    def close(self) -> None:
        for ch in self._channels.values():
            ch.close()
        self._server.stop()

    def __enter__(self) -> LiveSink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
