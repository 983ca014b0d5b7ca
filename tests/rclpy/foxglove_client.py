"""A minimal Foxglove WebSocket client (protocol `foxglove.sdk.v1`) on the standard library only: RFC 6455 client
handshake and framing, the JSON `serverInfo`/`advertise` messages, `subscribe`/`unsubscribe`, and the binary
`messageData` frames (opcode 0x01, u32 subscription id, u64 log time ns, payload; little-endian).

Standard library on purpose: the tests need a client that can also *stop reading* with a tiny receive buffer
(the slow-client test), which a library with its own reader thread would hide, and no package is added to the
shared ROS venv. Decoding the payloads is left to rclpy (`deserialize_message`).
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import socket
import struct
import time
from dataclasses import dataclass
from typing import Optional

SUBPROTOCOL = "foxglove.sdk.v1"
_GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11"


class ProtocolError(AssertionError):
    pass


@dataclass
class MessageData:
    subscription: int
    log_time_ns: int
    payload: bytes


class FoxgloveClient:
    """One connection. `recv_event(timeout)` returns a JSON dict (text frame), a MessageData (binary messageData)
    or None on timeout; `advertised` maps topic -> channel dict (from every `advertise` seen so far)."""

    def __init__(self, host: str, port: int, timeout: float = 10.0, rcvbuf: Optional[int] = None):
        self.sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf is not None:
            # before connect, so the window advertised in the handshake is already the small one
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(timeout)
        self.sock.connect((host, port))
        key = base64.b64encode(os.urandom(16)).decode()
        req = (
            f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
            f"Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n"
        )
        self.sock.sendall(req.encode())
        self.buf = b""
        while b"\r\n\r\n" not in self.buf:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ProtocolError(f"connection closed during the handshake: {self.buf!r}")
            self.buf += chunk
        head, self.buf = self.buf.split(b"\r\n\r\n", 1)
        lines = head.decode("latin-1").split("\r\n")
        if " 101 " not in lines[0] + " ":
            raise ProtocolError(f"handshake refused: {lines[0]}")
        headers = {k.strip().lower(): v.strip() for k, v in (ln.split(":", 1) for ln in lines[1:] if ":" in ln)}
        want = base64.b64encode(hashlib.sha1((key + _GUID).encode()).digest()).decode()
        if headers.get("sec-websocket-accept") != want:
            raise ProtocolError(f"bad Sec-WebSocket-Accept in {headers}")
        self.subprotocol = headers.get("sec-websocket-protocol")
        self.advertised: dict[str, dict] = {}
        self.server_info: Optional[dict] = None
        self._next_sub = 1

    # --- framing -------------------------------------------------------------------------------------------
    def _send_frame(self, opcode: int, data: bytes) -> None:
        head = bytes([0x80 | opcode])
        n = len(data)
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 1 << 16:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        mask = os.urandom(4)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(data))
        self.sock.sendall(head + mask + masked)

    def _read_exact(self, n: int, deadline: float) -> Optional[bytes]:
        while len(self.buf) < n:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                chunk = self.sock.recv(1 << 16)
            except socket.timeout:
                return None
            if not chunk:
                raise ProtocolError("connection closed by the server")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def _recv_frame(self, timeout: float) -> Optional[tuple[int, bytes]]:
        deadline = time.monotonic() + timeout
        h = self._read_exact(2, deadline)
        if h is None:
            return None
        # once a frame has started, finish it (a generous deadline: the rest is already on its way)
        deadline = max(deadline, time.monotonic() + 10.0)
        opcode, n = h[0] & 0x0F, h[1] & 0x7F
        if n == 126:
            n = struct.unpack(">H", self._read_exact(2, deadline))[0]
        elif n == 127:
            n = struct.unpack(">Q", self._read_exact(8, deadline))[0]
        data = self._read_exact(n, deadline) if n else b""
        if data is None:
            raise ProtocolError("frame cut off")
        return opcode, data

    # --- protocol -----------------------------------------------------------------------------------------
    def send_json(self, obj: dict) -> None:
        self._send_frame(0x1, json.dumps(obj).encode())

    def recv_event(self, timeout: float):
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            f = self._recv_frame(max(left, 0.0))
            if f is None:
                return None
            opcode, data = f
            if opcode == 0x1:
                msg = json.loads(data)
                if msg.get("op") == "advertise":
                    for ch in msg["channels"]:
                        self.advertised[ch["topic"]] = ch
                elif msg.get("op") == "serverInfo":
                    self.server_info = msg
                return msg
            if opcode == 0x2:
                if data[0] == 0x01:
                    sub, t = struct.unpack_from("<IQ", data, 1)
                    return MessageData(sub, t, data[13:])
                continue  # other binary ops (time, ...)
            if opcode == 0x9:  # ping
                self._send_frame(0xA, data)
                continue
            if opcode == 0x8:
                raise ProtocolError(f"server closed the connection: {data!r}")

    def wait_advertised(self, topics, timeout: float) -> dict[str, dict]:
        deadline = time.monotonic() + timeout
        while not all(t in self.advertised for t in topics):
            left = deadline - time.monotonic()
            if left <= 0:
                raise ProtocolError(f"not advertised within {timeout} s: "
                                    f"{[t for t in topics if t not in self.advertised]}; got {sorted(self.advertised)}")
            self.recv_event(left)
        return {t: self.advertised[t] for t in topics}

    def subscribe(self, channel_ids) -> dict[int, int]:
        """Subscribe to channels; returns channel id -> subscription id."""
        subs = {}
        for cid in channel_ids:
            subs[cid] = self._next_sub
            self._next_sub += 1
        self.send_json({"op": "subscribe",
                        "subscriptions": [{"id": s, "channelId": c} for c, s in subs.items()]})
        return subs

    def unsubscribe(self, sub_ids) -> None:
        self.send_json({"op": "unsubscribe", "subscriptionIds": list(sub_ids)})

    def send_raw_text(self, text: str) -> None:
        self._send_frame(0x1, text.encode())

    def send_raw_binary(self, data: bytes) -> None:
        self._send_frame(0x2, data)

    def close(self) -> None:
        try:
            self._send_frame(0x8, struct.pack(">H", 1000))
        except OSError:
            pass
        try:
            self.sock.close()
        except OSError:
            pass
