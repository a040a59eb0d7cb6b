"""A Foxglove WebSocket client for the tests, from the protocol's text (subprotocol
``foxglove.sdk.v1``) and nothing of the server's code: the ``websockets`` package for the
socket, ``protobuf`` to decode a message from the schema its channel advertised.

The protocol as checked here: the server's first message is a JSON ``serverInfo``, then an
``advertise`` with its channels (``id``, ``topic``, ``encoding``, ``schemaName``, ``schema``,
``schemaEncoding``); the client sends ``{"op": "subscribe", "subscriptions": [{"id": k,
"channelId": n}]}``; data arrives as binary frames: byte 0x01, the subscription id (u32 LE), the
log time in ns (u64 LE), the payload. The server's time is a binary frame of opcode 0x02 with a
u64 LE timestamp.
"""

from __future__ import annotations

import base64
from collections.abc import Callable
from dataclasses import dataclass, field
import json
import re
import struct
import time
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA = 0x01
TIME = 0x02
URL = re.compile(r'serving ws://([^:\s]+):(\d+)')


def view_port(log_text: str) -> int | None:
    """The port the view said it serves on in its log, or None before it said so."""
    found = URL.findall(log_text)
    return int(found[-1][1]) if found else None


@dataclass
class Message:
    """One message the server sent on a subscribed channel."""

    topic: str
    log_time_ns: int
    payload: bytes
    data: Any
    """Decoded: the JSON object, or the protobuf message (fields as in the schema)."""


@dataclass
class FoxgloveClient:
    """A connected client: the server's info and channels, and what it has received."""

    ws: ClientConnection
    server_info: dict[str, Any]
    channels: dict[str, dict[str, Any]] = field(default_factory=dict)
    """topic -> the advertised channel."""
    times_ns: list[int] = field(default_factory=list)
    """The server's time messages, in order."""
    _subs: dict[int, str] = field(default_factory=dict)
    _decoders: dict[str, Callable[[bytes], Any]] = field(default_factory=dict)

    @classmethod
    def open(cls, port: int, host: str = '127.0.0.1', timeout_s: float = 10.0,
             want: tuple[str, ...] = ()) -> FoxgloveClient:
        """Connect, read ``serverInfo`` and the advertisements (until every topic of ``want``
        is advertised, or ``timeout_s``)."""
        # No keepalive pings: a test that pauses between reads must not be disconnected for it.
        ws = connect(f'ws://{host}:{port}', subprotocols=[SUBPROTOCOL], open_timeout=timeout_s,
                     max_size=None, ping_interval=None, legacy=True)
        assert ws.subprotocol == SUBPROTOCOL, ws.subprotocol
        first = json.loads(ws.recv(timeout=timeout_s))
        assert first['op'] == 'serverInfo', first
        client = cls(ws, first)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not (client.channels and
                                                   all(t in client.channels for t in want)):
            client._receive(max(0.01, deadline - time.monotonic()))
        return client

    def subscribe(self, topics: list[str]) -> None:
        """Subscribe to ``topics`` (each must be advertised)."""
        subs = []
        for topic in topics:
            channel = self.channels[topic]
            sub_id = len(self._subs) + 1
            self._subs[sub_id] = topic
            subs.append({'id': sub_id, 'channelId': channel['id']})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    def receive(self, until: Callable[[list[Message]], bool], timeout_s: float) -> list[Message]:
        """Messages on the subscribed channels until ``until(messages)`` holds or ``timeout_s``
        wall seconds pass (then whatever came)."""
        got: list[Message] = []
        deadline = time.monotonic() + timeout_s
        while not until(got) and time.monotonic() < deadline:
            msg = self._receive(max(0.01, deadline - time.monotonic()))
            if msg is not None:
                got.append(msg)
        return got

    def close(self) -> None:
        self.ws.close()

    # --- frames --------------------------------------------------------------------------------

    def _receive(self, timeout_s: float) -> Message | None:
        try:
            frame = self.ws.recv(timeout=timeout_s)
        except TimeoutError:
            return None
        except ConnectionClosed:
            raise
        if isinstance(frame, str):
            self._on_text(json.loads(frame))
            return None
        if frame[0] == TIME:
            self.times_ns.append(struct.unpack_from('<Q', frame, 1)[0])
            return None
        assert frame[0] == MESSAGE_DATA, f'opcode {frame[0]}'
        sub_id, log_time = struct.unpack_from('<IQ', frame, 1)
        topic = self._subs[sub_id]
        payload = bytes(frame[13:])
        return Message(topic, log_time, payload, self._decode(topic, payload))

    def _on_text(self, msg: dict[str, Any]) -> None:
        if msg['op'] == 'advertise':
            for channel in msg['channels']:
                self.channels[channel['topic']] = channel
        elif msg['op'] == 'unadvertise':
            gone = set(msg['channelIds'])
            self.channels = {t: c for t, c in self.channels.items() if c['id'] not in gone}

    def _decode(self, topic: str, payload: bytes) -> Any:
        decoder = self._decoders.get(topic)
        if decoder is None:
            decoder = self._decoders[topic] = decoder_of(self.channels[topic])
        return decoder(payload)


def decoder_of(channel: dict[str, Any]) -> Callable[[bytes], Any]:
    """How to decode a channel's payloads: JSON, or protobuf from its advertised
    FileDescriptorSet (base64 in the advertisement)."""
    if channel['encoding'] == 'json':
        return lambda payload: json.loads(payload)
    assert channel['encoding'] == 'protobuf', channel['encoding']
    assert channel.get('schemaEncoding') == 'protobuf', channel
    return protobuf_decoder(base64.b64decode(channel['schema']), channel['schemaName'])


def protobuf_decoder(descriptor_set: bytes, name: str) -> Callable[[bytes], Any]:
    """Decode a protobuf message of type ``name`` described by a FileDescriptorSet."""
    files = descriptor_pb2.FileDescriptorSet.FromString(descriptor_set)
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
    return cls.FromString


def time_ns(stamp: Any) -> int:
    """A decoded ``google.protobuf.Timestamp`` in ns."""
    return int(stamp.seconds) * 1_000_000_000 + int(stamp.nanos)
