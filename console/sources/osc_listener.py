"""A live NI mate source: an OSC-over-UDP listener that assembles skeleton frames.

One receive thread reads datagrams from a plain UDP socket, parses each with python-osc's
message parser (`pythonosc.osc_message.OscMessage`, bundles walked here), decodes NI mate's
addresses with `console.sources.ni_mate.decode_message`, and assembles frames. Why not python-osc's
`ThreadingOSCUDPServer` + dispatcher: it handles each packet on a new thread (so the joints
and the sync of a frame can be processed out of order), and its `OscPacket` refuses
addresses without a leading "/", which is how NI mate sends joints.

Frame-closing rule (in this order of precedence):

1. `/NI_mate_sync` closes the open frame (NI mate's "Sync frames" preference; primary).
2. The end of a packet that is an OSC bundle closes the open frame (a bundle is a frame).
3. A packet arriving more than `frame_timeout_s` after the open frame's last joint closes
   that frame first; `poll()` also closes a frame left open that long (a lost sync).
4. Only while no sync and no bundle has ever been seen (a sender without frame markers): a
   joint of a user that the open frame already holds closes the frame first. Once markers
   have been seen, a repeated joint in one frame replaces the earlier value (last wins).

A close with no joints pending emits nothing (so a bundle that ends in a sync gives one
frame, and a sync with nobody tracked gives none). A frame's `t` is the receive clock at
the packet that closed it (rules 1-2) or at its last joint (rules 3-4).

Robustness: a packet never raises out of the listener. Packets longer than
`max_packet_bytes` or that do not parse as OSC are counted and dropped whole; within a good
packet, each message that is not a joint or sync, has the wrong arguments, or a non-finite
or absurd coordinate (|c| > 100 m) is counted and dropped alone — so no NaN or inf ever
reaches a frame. Frames wait in a bounded queue; when it is full the oldest is dropped and
counted.
"""

from __future__ import annotations

import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Self

import numpy as np
from pythonosc.osc_message import OscMessage
from pythonosc.parsing import osc_types

from console.sources.ni_mate import BUNDLE_PREFIX, REJECT_REASONS, JointMessage, RejectReason, SyncMessage, decode_message
from estimators.geometry.frames import BodiesFrame

MAX_BUNDLE_DEPTH = 4
"""Bundles nested deeper than this are rejected (NI mate nests none; bounds recursion)."""
MAX_UDP_PAYLOAD = 65507
_TYPE_TAGS = frozenset("ihfdsbrmtTFN[]")  # what python-osc parses; others would shift the arguments
_FIXED_BYTES = {"i": 4, "f": 4, "r": 4, "m": 4, "h": 8, "d": 8, "t": 8}


class NotOscError(ValueError):
    """A datagram that does not parse as an OSC message or bundle."""


@dataclass(frozen=True)
class OscPacketContents:
    """What one datagram holds.

    Attributes:
        is_bundle: the datagram is an OSC bundle (it then closes a frame).
        messages: (address, arguments) of every message, bundles flattened in order.
    """

    is_bundle: bool
    messages: tuple[tuple[str, tuple[object, ...]], ...]


def _parse_message(dgram: bytes) -> tuple[str, tuple[object, ...]]:
    if not dgram or dgram[0] == 0:
        raise NotOscError("empty OSC address")
    try:
        address, index = osc_types.get_string(dgram, 0)
        if index < len(dgram):
            tags, args_start = osc_types.get_string(dgram, index)
            if not tags.startswith(","):
                raise NotOscError("type tag string does not start with ','")
            if not set(tags[1:]) <= _TYPE_TAGS:
                raise NotOscError(f"unsupported type tags in {tags[:32]!r}")
            # python-osc zero-pads a cut-off float (for Reaktor); a cut-off coordinate must not read as 0.
            if len(dgram) - args_start < sum(_FIXED_BYTES.get(c, 0) for c in tags[1:]):
                raise NotOscError("arguments cut off")
        message = OscMessage(dgram)
    except NotOscError:
        raise
    except Exception as err:  # noqa: BLE001 -- python-osc's ParseError, but also UnicodeDecodeError, struct.error, ...
        raise NotOscError(f"unparsable OSC message: {type(err).__name__}") from None
    return address, tuple(message.params)


def _walk(data: bytes, depth: int, out: list[tuple[str, tuple[object, ...]]]) -> None:
    if not data.startswith(BUNDLE_PREFIX):
        out.append(_parse_message(data))
        return
    if depth >= MAX_BUNDLE_DEPTH:
        raise NotOscError(f"bundles nested deeper than {MAX_BUNDLE_DEPTH}")
    if len(data) < 16:
        raise NotOscError("bundle shorter than its 16-byte header")
    index = 16  # "#bundle\0" + 8-byte time tag (ignored: NI mate sends "immediately")
    while index < len(data):
        if index + 4 > len(data):
            raise NotOscError("bundle element size cut off")
        size = int.from_bytes(data[index : index + 4], "big", signed=True)
        index += 4
        if size <= 0 or size % 4 or index + size > len(data):
            raise NotOscError(f"bundle element size {size} does not fit the {len(data) - index} bytes left")
        _walk(data[index : index + size], depth + 1, out)
        index += size


def parse_packet(data: bytes) -> OscPacketContents:
    """Parse one datagram into its messages.

    Args:
        data: the raw UDP payload.

    Raises:
        NotOscError: if any part of it is not OSC (the whole packet is then unusable).
    """
    out: list[tuple[str, tuple[object, ...]]] = []
    _walk(bytes(data), 0, out)
    return OscPacketContents(bytes(data).startswith(BUNDLE_PREFIX), tuple(out))


@dataclass(frozen=True)
class ListenerStats:
    """A snapshot of what an OscListener has seen since it was made.

    Attributes:
        packets: datagrams handled (good or not).
        messages: OSC messages in the datagrams that parsed.
        joints: joint positions accepted into frames (a repeated joint counts each time).
        frames: frames closed and queued.
        dropped_frames: queued frames dropped because nobody polled in time (oldest first).
        receive_errors: socket errors while receiving (the thread keeps going).
        rejected: reason -> count, for every reason in `console.sources.ni_mate.REJECT_REASONS`.
            Packet-level reasons (not_osc, too_large, internal_error) count datagrams; the
            others count messages.
    """

    packets: int = 0
    messages: int = 0
    joints: int = 0
    frames: int = 0
    dropped_frames: int = 0
    receive_errors: int = 0
    rejected: Mapping[str, int] = field(default_factory=lambda: MappingProxyType({r: 0 for r in REJECT_REASONS}))

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())


class OscListener:
    """Receives NI mate's skeleton OSC stream and delivers sensor-frame BodiesFrames.

    Args:
        host: address to bind; the default accepts only this machine.
        port: UDP port (NI mate's default 7000; 0 picks a free one, see `address`).
        clock: receive clock for frame times, seconds.
        max_frames: frames kept for `poll()`; more drop the oldest.
        max_packet_bytes: longer datagrams are rejected unread (a frame of 6 users x 15
            joints as a bundle is about 3.5 kB).
        frame_timeout_s: an open frame older than this is closed (see the module docstring).

    Example:
        >>> with OscListener(port=7000) as listener:  # doctest: +SKIP
        ...     for frame in listener.poll():
        ...         print(frame.t, sorted(frame.bodies))
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 7000,
        clock: Callable[[], float] = time.monotonic,
        max_frames: int = 256,
        max_packet_bytes: int = 16384,
        frame_timeout_s: float = 0.1,
    ) -> None:
        if max_frames < 1:
            raise ValueError(f"max_frames {max_frames!r}: expected at least 1")
        if not 0 < max_packet_bytes <= MAX_UDP_PAYLOAD:
            raise ValueError(f"max_packet_bytes {max_packet_bytes!r}: expected 1 to {MAX_UDP_PAYLOAD}")
        if not frame_timeout_s > 0:
            raise ValueError(f"frame_timeout_s {frame_timeout_s!r}: expected a positive number of seconds")
        self.host, self.port = host, int(port)
        self.max_packet_bytes = int(max_packet_bytes)
        self.frame_timeout_s = float(frame_timeout_s)
        self._clock = clock
        self._lock = threading.Lock()
        self._queue: deque[BodiesFrame] = deque()
        self._max_frames = int(max_frames)
        self._pending: dict[int, dict[str, np.ndarray]] = {}
        self._pending_t: float | None = None  # receive time of the open frame's last joint
        self._framed = False  # a sync or bundle has been seen
        self._counts = {"packets": 0, "messages": 0, "joints": 0, "frames": 0, "dropped_frames": 0, "receive_errors": 0}
        self._rejected: dict[str, int] = {r: 0 for r in REJECT_REASONS}
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    # ----------------------------------------------------------------- lifecycle

    def start(self) -> OscListener:
        """Bind the socket and start the receive thread.

        Raises:
            OSError: if the address cannot be bound (e.g. the port is taken).
            RuntimeError: if already started.
        """
        if self._thread is not None:
            raise RuntimeError("OscListener already started")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            # Room for bursts (a whole frame arrives within a millisecond) while the thread is descheduled.
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            sock.bind((self.host, self.port))
            sock.settimeout(0.1)  # how often the thread checks for close()
        except OSError:
            sock.close()
            raise
        self._sock = sock
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"osc-listener:{self.address[1]}", daemon=True)
        self._thread.start()
        return self

    @property
    def address(self) -> tuple[str, int]:
        """The bound (host, port); the requested ones before `start()`."""
        if self._sock is not None:
            host, port = self._sock.getsockname()[:2]
            return str(host), int(port)
        return self.host, self.port

    @property
    def alive(self) -> bool:
        """The receive thread is running."""
        return self._thread is not None and self._thread.is_alive()

    def close(self) -> None:
        """Stop the thread and release the port (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._sock is not None:
            self._sock.close()

    def __enter__(self) -> Self:
        return self if self._thread is not None else self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> None:
        buf = bytearray(MAX_UDP_PAYLOAD + 1)
        sock = self._sock
        assert sock is not None
        while not self._stop.is_set():
            try:
                n = sock.recv_into(buf)
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    break
                with self._lock:
                    self._counts["receive_errors"] += 1
                time.sleep(0.01)  # e.g. ICMP-induced errors: do not spin
                continue
            self.handle_packet(bytes(buf[:n]))

    # ----------------------------------------------------------------- packets and frames

    def handle_packet(self, data: bytes, t: float | None = None) -> None:
        """Take one datagram (what the receive thread calls; tests may call it directly).

        Never raises: anything wrong with `data` is counted in `stats.rejected`.

        Args:
            data: the raw UDP payload.
            t: its receive time in seconds; None reads the clock.
        """
        try:
            t = float(self._clock() if t is None else t)
        except Exception:  # noqa: BLE001 -- a broken clock must not lose the packet
            t = time.monotonic()
        with self._lock:
            self._counts["packets"] += 1
            try:
                self._handle_locked(data, t)
            except Exception:  # noqa: BLE001 -- a bug here must not kill the thread or the frame stream
                self._rejected["internal_error"] += 1
                self._pending, self._pending_t = {}, None

    def _reject(self, reason: RejectReason) -> None:
        self._rejected[reason] += 1

    def _handle_locked(self, data: bytes, t: float) -> None:
        if len(data) > self.max_packet_bytes:
            self._reject("too_large")
            return
        try:
            packet = parse_packet(data)
        except NotOscError:
            self._reject("not_osc")
            return
        self._counts["messages"] += len(packet.messages)
        if self._pending_t is not None and t - self._pending_t > self.frame_timeout_s:
            self._close_frame(None)  # rule 3: the sender paused; that frame is over
        for address, args in packet.messages:
            decoded = decode_message(address, args)
            if isinstance(decoded, JointMessage):
                if not self._framed and decoded.joint in self._pending.get(decoded.user, {}):
                    self._close_frame(None)  # rule 4: no markers, a repeat starts a new frame
                self._pending.setdefault(decoded.user, {})[decoded.joint] = decoded.xyz
                self._pending_t = t
                self._counts["joints"] += 1
            elif isinstance(decoded, SyncMessage):
                self._framed = True
                self._close_frame(t)  # rule 1
            else:
                self._reject(decoded.reason)
        if packet.is_bundle:
            self._framed = True
            self._close_frame(t)  # rule 2

    def _close_frame(self, t: float | None) -> None:
        if self._pending:
            frame_t = t if t is not None else self._pending_t
            assert frame_t is not None
            if len(self._queue) >= self._max_frames:
                self._queue.popleft()
                self._counts["dropped_frames"] += 1
            self._queue.append(BodiesFrame(frame_t, self._pending, "sensor"))
            self._counts["frames"] += 1
        self._pending, self._pending_t = {}, None

    def poll(self) -> list[BodiesFrame]:
        """The frames completed since the last call, oldest first (sensor frame, receive-clock t).

        Also closes a frame left open longer than `frame_timeout_s` (a lost sync).
        """
        now = self._clock()
        with self._lock:
            if self._pending_t is not None and now - self._pending_t > self.frame_timeout_s:
                self._close_frame(None)
            out = list(self._queue)
            self._queue.clear()
        return out

    frames = poll

    @property
    def stats(self) -> ListenerStats:
        """A consistent snapshot of the counters."""
        with self._lock:
            return ListenerStats(**self._counts, rejected=MappingProxyType(dict(self._rejected)))


__all__ = ["MAX_BUNDLE_DEPTH", "ListenerStats", "NotOscError", "OscListener", "OscPacketContents", "parse_packet"]
