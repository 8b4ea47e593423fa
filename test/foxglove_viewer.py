"""A Foxglove viewer for tests: a real WebSocket client of the Foxglove protocol (subprotocol
``foxglove.sdk.v1``), written from the protocol's documentation: ``serverInfo`` and ``advertise``
come as JSON text, the client ``subscribe``s by channel id, and each message arrives as a binary
frame (opcode 0x01, subscription id uint32 LE, log time uint64 LE, payload), decoded with the
protobuf schema the server advertised.

It also misbehaves on purpose: :func:`send_garbage` and :func:`raw_tcp_garbage`.
"""

from __future__ import annotations

import asyncio
import base64
import json
import socket
import struct
import time
from dataclasses import dataclass, field
from typing import Any

import websockets
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory

SUBPROTOCOL = 'foxglove.sdk.v1'
_MESSAGE_DATA = 0x01
_HEAD = struct.Struct('<BIQ')


@dataclass
class Received:
    topic: str
    received_s: float        # time.monotonic() when it arrived
    log_time_ns: int
    message: Any             # decoded protobuf, or a dict for JSON channels


@dataclass
class ViewerLog:
    server_info: dict = field(default_factory=dict)
    channels: dict[str, dict] = field(default_factory=dict)      # topic -> advertised channel
    received: list[Received] = field(default_factory=list)

    def of(self, topic: str) -> list[Received]:
        return [r for r in self.received if r.topic == topic]


async def view(url: str, topics: list[str], log: ViewerLog, seconds: float, count: int | None = None,
               abort: bool = False, max_queue: int | None = 64) -> None:
    """Watch ``topics`` for ``seconds`` (or until ``count`` messages, or the server closes).

    ``abort``: end by dropping the TCP connection without a close handshake.
    """
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None, max_queue=max_queue,
                                  open_timeout=10) as ws:
        assert ws.subprotocol == SUBPROTOCOL, ws.subprotocol
        decoders: dict[int, tuple[str, Any]] = {}
        deadline = time.monotonic() + seconds
        try:
            while time.monotonic() < deadline and (count is None or len(log.received) < count):
                try:
                    frame = await asyncio.wait_for(ws.recv(), timeout=max(0.01, deadline - time.monotonic()))
                except asyncio.TimeoutError:
                    break
                if isinstance(frame, str):
                    await _on_text(ws, json.loads(frame), topics, log, decoders)
                    continue
                op, sub, log_time = _HEAD.unpack_from(frame)
                if op != _MESSAGE_DATA or sub not in decoders:
                    continue
                topic, decode = decoders[sub]
                payload = frame[_HEAD.size:]
                log.received.append(Received(topic, time.monotonic(), log_time, decode(payload)))
        except websockets.ConnectionClosed:
            return
        if abort:
            ws.transport.abort()


async def _on_text(ws, msg: dict, topics: list[str], log: ViewerLog, decoders: dict) -> None:
    if msg.get('op') == 'serverInfo':
        log.server_info = msg
    elif msg.get('op') == 'advertise':
        subscriptions = []
        for channel in msg['channels']:
            log.channels[channel['topic']] = channel
            if channel['topic'] in topics:
                sub = len(decoders) + 1
                decoders[sub] = (channel['topic'], _decoder(channel))
                subscriptions.append({'id': sub, 'channelId': channel['id']})
        if subscriptions:
            await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subscriptions}))


def _decoder(channel: dict):
    if channel['encoding'] == 'json':
        return lambda data: json.loads(data)
    schema = Schema(id=channel['id'], name=channel['schemaName'], encoding=channel['schemaEncoding'],
                    data=base64.b64decode(channel['schema']))
    return DecoderFactory().decoder_for(channel['encoding'], schema)


async def send_garbage(url: str) -> None:
    """A client that speaks the protocol badly: text that is no JSON, unknown ops, subscriptions to
    channels that do not exist, binary frames of no known opcode, then a close."""
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None, open_timeout=10) as ws:
        for text in ('not json', '{"op": "no such op"}', '{"op": "subscribe", "subscriptions": "x"}',
                     json.dumps({'op': 'subscribe', 'subscriptions': [{'id': 1, 'channelId': 99999}]}),
                     json.dumps({'op': 'unsubscribe', 'subscriptionIds': [12345]}), '[' * 10000):
            await ws.send(text)
        for data in (b'\xff' * 64, b'\x01' + b'\x00' * 3, bytes(range(256)) * 64):
            await ws.send(data)
        await asyncio.sleep(0.5)


def raw_tcp_garbage(url: str) -> None:
    """Bytes that are not even an HTTP upgrade, then a reset."""
    host, port = url.removeprefix('ws://').rsplit(':', 1)
    with socket.create_connection((host, int(port)), timeout=5) as s:
        s.sendall(b'\x16\x03\x01 GET garbage \r\n\r\n' + bytes(range(256)) * 16)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack('ii', 1, 0))   # RST on close
