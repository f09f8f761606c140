"""NI mate's skeleton OSC protocol: decode one message, encode frames, send frames.

NI mate (Delicode) "Skeleton tracking" with the joint OSC format **Basic** sends one OSC
message per tracked joint per frame, address = the joint's name, arguments = its three
world-space coordinates (metres, Kinect camera space: y up, z away from the sensor).
**Basic + orientation** adds the joint's quaternion (seven numbers). With "Sync frames"
on (Preferences > General) every frame ends with a message `/NI_mate_sync` carrying one
value. Several tracked users are told apart by a numeric suffix on the joint name.
Sources: NI mate's "Skeleton tracking" and "OSC and parameter tags" documentation, and
the receivers that shipped for it (Delicode's Blender and Cinema 4D add-ons, Vuo's
"Filter Skeleton" node): they match joint addresses *without* a leading slash
(`Right_Hand`, `Right_Hand_1`) and the sync message as `/NI_mate_sync` (one add-on without
the slash). A receiver must therefore not insist on OSC's leading "/" — which python-osc's
`OscPacket` and dispatcher do; `console.sources.osc_listener` parses packets itself for that reason.

Accepted addresses (the leading "/" is optional in every form; joint names and the word
"user" are matched case-insensitively; N is 1-4 decimal digits):

=============================  ==========  =============================================
address                        user id     where it comes from
=============================  ==========  =============================================
`Right_Hand`                   0           NI mate, one user (no number)
`Right_Hand_N`                 N           NI mate, several users (its numeric suffix)
`N/Right_Hand`                 N           a custom OSC path `/[U]/Right_Hand`
`userN/Right_Hand`             N           a custom path `/user[U]/Right_Hand`
`user_N/Right_Hand`            N           ... `/user_[U]/Right_Hand`
`userN_Right_Hand`             N           ... `/user[U]_Right_Hand`
`user_N_Right_Hand`            N           ... `/user_[U]_Right_Hand`
`NI_mate_sync`                 —           end of frame; 0 or 1 argument of any type
=============================  ==========  =============================================

A user number in front *and* behind the joint name is rejected (ambiguous). Joint messages
need exactly 3 (Basic) or 7 (Basic + orientation; the quaternion is ignored) numeric
arguments (OSC `i`, `h`, `f` or `d`). NI mate's other formats (Animata, OSCeleton, Omni,
Orientation only) are not accepted. The joints are the 15 of NI mate's skeleton, mapped to
the project's snake_case names by lower-casing (`Right_Hand` -> `right_hand`).
"""

from __future__ import annotations

import math
import re
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Literal, Self

import numpy as np
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.parsing import osc_types
from pythonosc.udp_client import UDPClient

from estimators.geometry.frames import BodiesFrame, seconds_of
from estimators.io.recordings import Recording

# NI mate's skeleton joints (OpenNI-style, as its receivers list them), in its order.
NI_MATE_JOINTS: tuple[str, ...] = (
    "Head",
    "Neck",
    "Torso",
    "Right_Shoulder",
    "Left_Shoulder",
    "Right_Elbow",
    "Left_Elbow",
    "Right_Hand",
    "Left_Hand",
    "Right_Hip",
    "Left_Hip",
    "Right_Knee",
    "Left_Knee",
    "Right_Foot",
    "Left_Foot",
)
JOINT_OF_NI_MATE: dict[str, str] = {name: name.lower() for name in NI_MATE_JOINTS}
"""NI mate joint name -> project joint name (`Right_Hand` -> `right_hand`)."""
NI_MATE_OF_JOINT: dict[str, str] = {ours: theirs for theirs, ours in JOINT_OF_NI_MATE.items()}
"""Project joint name -> NI mate joint name."""

SYNC_ADDRESS = "/NI_mate_sync"
BUNDLE_PREFIX = b"#bundle\x00"
UNNUMBERED_USER = 0
"""User id given to joints whose address carries no user number (NI mate's single-user form)."""
MAX_ABS_COORD_M = 100.0
"""Coordinates beyond this (metres) are not tracking output; a Kinect sees at most ~8 m."""
MAX_USER_ID = 9999

RejectReason = Literal["not_osc", "too_large", "unknown_address", "wrong_args", "non_finite", "out_of_range", "internal_error"]
REJECT_REASONS: tuple[RejectReason, ...] = (
    "not_osc",  # packet: bytes that do not parse as an OSC message or bundle
    "too_large",  # packet: longer than the listener's limit
    "unknown_address",  # message: not a known joint or the sync
    "wrong_args",  # message: wrong number or types of arguments
    "non_finite",  # message: a NaN or infinite coordinate (the joint is dropped)
    "out_of_range",  # message: |coordinate| > MAX_ABS_COORD_M (the joint is dropped)
    "internal_error",  # packet: a bug in the listener; counted, never raised
)

Naming = Literal["plain", "suffix", "prefix", "user_prefix"]
Layout = Literal["messages", "bundle"]

_JOINT_BY_LOWER = {name.lower(): name.lower() for name in NI_MATE_JOINTS}
_ADDRESS = re.compile(
    r"""^/?
    (?: (?P<num_prefix>\d{1,4})/                      # N/Joint
      | (?i:user)_?(?P<user_prefix>\d{1,4})[/_]       # userN/Joint, user_N_Joint, ...
    )?
    (?P<joint>[A-Za-z]+(?:_[A-Za-z]+)*)
    (?:_(?P<suffix>\d{1,4}))?                         # Joint_N
    $""",
    re.VERBOSE,
)
_SYNC_NAMES = ("/NI_mate_sync", "NI_mate_sync")


@dataclass(frozen=True)
class JointMessage:
    """One joint of one user, decoded.

    Attributes:
        user: tracker user id.
        joint: project joint name (e.g. `right_hand`).
        xyz: position in the sensor frame, shape (3,), metres, finite.
    """

    user: int
    joint: str
    xyz: np.ndarray


@dataclass(frozen=True)
class SyncMessage:
    """NI mate's end-of-frame marker (`/NI_mate_sync`)."""


@dataclass(frozen=True)
class Rejected:
    """A message that carries nothing usable.

    Attributes:
        reason: one of REJECT_REASONS.
        detail: a short human-readable explanation.
    """

    reason: RejectReason
    detail: str = ""


Decoded = JointMessage | SyncMessage | Rejected


def _is_number(value: object) -> bool:
    # bool is an int subclass; OSC's T/F are not coordinates.
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def user_joint_of_address(address: str) -> tuple[int, str] | None:
    """The (user id, project joint name) an address names, or None if it names no joint."""
    m = _ADDRESS.fullmatch(address)
    if m is None:
        return None
    joint = _JOINT_BY_LOWER.get(m["joint"].lower())
    if joint is None:
        return None
    numbers = [m[g] for g in ("num_prefix", "user_prefix", "suffix") if m[g] is not None]
    if len(numbers) > 1:
        return None  # a user number both in front and behind: ambiguous
    return (int(numbers[0]) if numbers else UNNUMBERED_USER), joint


def decode_message(address: str, args: Sequence[object]) -> Decoded:
    """Decode one OSC message of NI mate's skeleton output.

    Args:
        address: the OSC address (leading "/" optional).
        args: the message's arguments as python-osc parses them.

    Returns:
        JointMessage (finite, |coord| <= MAX_ABS_COORD_M), SyncMessage, or Rejected with
        the reason.
    """
    if address in _SYNC_NAMES:
        if len(args) > 1:
            return Rejected("wrong_args", f"{address}: expected 0 or 1 argument, got {len(args)}")
        return SyncMessage()
    target = user_joint_of_address(address)
    if target is None:
        return Rejected("unknown_address", f"{address[:64]!r} is not an NI mate joint or sync address")
    if len(args) not in (3, 7) or not all(_is_number(a) for a in args):
        kinds = ",".join(type(a).__name__ for a in args[:8])
        return Rejected("wrong_args", f"{address}: expected 3 or 7 numbers, got {len(args)} ({kinds})")
    try:
        xyz = np.array([float(a) for a in args[:3]], dtype=float)  # type: ignore[arg-type]  # _is_number checked every argument above
    except OverflowError:  # an OSC int64 too big for a float
        return Rejected("out_of_range", f"{address}: coordinate beyond float range")
    if not np.all(np.isfinite(xyz)):
        return Rejected("non_finite", f"{address}: non-finite coordinate")
    if np.any(np.abs(xyz) > MAX_ABS_COORD_M):
        return Rejected("out_of_range", f"{address}: |coordinate| > {MAX_ABS_COORD_M} m")
    return JointMessage(target[0], target[1], xyz)


# --------------------------------------------------------------------------- encoding


def address_of(user: int, joint: str, naming: Naming = "plain", slash: bool = False) -> str:
    """NI mate's OSC address of one joint of one user.

    Args:
        user: tracker user id (ignored by "plain").
        joint: project joint name (e.g. `right_hand`).
        naming: "plain" `Right_Hand`, "suffix" `Right_Hand_N`, "prefix" `/N/Right_Hand`,
            "user_prefix" `/userN/Right_Hand`.
        slash: start plain and suffix addresses with "/" (NI mate itself does not; the
            prefix forms are custom OSC paths, which always start with "/").

    Raises:
        ValueError: for a joint NI mate does not send or a user id out of 0..MAX_USER_ID.
    """
    name = NI_MATE_OF_JOINT.get(joint)
    if name is None:
        raise ValueError(f"joint {joint!r}: NI mate sends no such joint, expected one of {', '.join(NI_MATE_OF_JOINT)}")
    if not 0 <= int(user) <= MAX_USER_ID:
        raise ValueError(f"user {user!r}: expected a user id from 0 to {MAX_USER_ID}")
    lead = "/" if slash else ""
    if naming == "plain":
        return lead + name
    if naming == "suffix":
        return f"{lead}{name}_{int(user)}"
    if naming == "prefix":
        return f"/{int(user)}/{name}"
    if naming == "user_prefix":
        return f"/user{int(user)}/{name}"
    raise ValueError(f"naming {naming!r}: expected 'plain', 'suffix', 'prefix' or 'user_prefix'")


def _message(address: str, values: Iterable[float]) -> bytes:
    builder = OscMessageBuilder(address)
    for v in values:
        builder.add_arg(float(v), OscMessageBuilder.ARG_TYPE_FLOAT)  # OSC 'f': float32, as NI mate sends
    return builder.build().dgram


def sync_datagram() -> bytes:
    """`/NI_mate_sync` with one int argument, as NI mate ends a frame."""
    builder = OscMessageBuilder(SYNC_ADDRESS)
    builder.add_arg(1, OscMessageBuilder.ARG_TYPE_INT)
    return builder.build().dgram


def joint_datagrams(frame: BodiesFrame, naming: Naming = "plain", slash: bool = False) -> list[bytes]:
    """One OSC message (datagram) per tracked joint of every body, in NI mate's joint order.

    Joints with a NaN or infinite coordinate are untracked and not sent (as NI mate does).

    Raises:
        ValueError: "plain" naming with more than one body, or an unknown joint name.
    """
    if naming == "plain" and len(frame.bodies) > 1:
        raise ValueError(
            f"naming 'plain' carries no user number but the frame has {len(frame.bodies)} bodies; use 'suffix' or 'prefix'"
        )
    out: list[bytes] = []
    for user, joints in frame.bodies.items():
        unknown = [j for j in joints if j not in NI_MATE_OF_JOINT]
        if unknown:
            raise ValueError(f"joint {unknown[0]!r}: NI mate sends no such joint, expected one of {', '.join(NI_MATE_OF_JOINT)}")
        for joint in NI_MATE_OF_JOINT:
            if joint not in joints:
                continue
            xyz = np.asarray(joints[joint], dtype=float).reshape(3)
            if np.all(np.isfinite(xyz)):
                out.append(_message(address_of(user, joint, naming, slash), xyz))
    return out


def encode_frame(
    frame: BodiesFrame, layout: Layout = "messages", naming: Naming = "plain", slash: bool = False, sync: bool = True
) -> list[bytes]:
    """The UDP datagrams NI mate would send for one frame.

    Args:
        frame: sensor-frame bodies (user id -> joint -> position, shape (3,)).
        layout: "messages": one datagram per joint, then the sync datagram; "bundle": one
            OSC bundle (time tag "immediately") holding the joint messages and the sync.
        naming: how users are numbered in addresses (see `address_of`).
        slash: start plain / suffix joint addresses with "/".
        sync: end the frame with `/NI_mate_sync`.

    Returns:
        Datagrams to send in order. A frame without tracked joints gives just the sync.
    """
    joints = joint_datagrams(frame, naming, slash)
    if sync:
        joints.append(sync_datagram())
    if layout == "messages":
        return joints
    if layout != "bundle":
        raise ValueError(f"layout {layout!r}: expected 'messages' or 'bundle'")
    return [bundle_datagram(joints)]


def bundle_datagram(contents: Sequence[bytes]) -> bytes:
    """An OSC bundle (time tag "immediately") of pre-built message datagrams.

    Written with python-osc's type writers rather than its OscBundleBuilder, which re-parses
    the result and warns about NI mate's slash-less joint addresses.
    """
    out = [BUNDLE_PREFIX, osc_types.write_date(osc_types.IMMEDIATELY)]
    for dgram in contents:
        out += [osc_types.write_int(len(dgram)), dgram]
    return b"".join(out)


def bodies_frames_of(rec: Recording, user: int = UNNUMBERED_USER) -> Iterator[BodiesFrame]:
    """A recording as the sensor-frame BodiesFrames a live tracker would deliver, one per row.

    Joints with a NaN coordinate in a row are left out of that row's frame (untracked).

    Args:
        rec: the recording (skeleton joints in the sensor frame).
        user: the user id of its one giver.
    """
    times = seconds_of(rec)
    names = [j for j in rec.joints if j in NI_MATE_OF_JOINT]
    for i, t in enumerate(times):
        body = {j: rec.joints[j][i].astype(float) for j in names if np.all(np.isfinite(rec.joints[j][i]))}
        yield BodiesFrame(float(t), {user: body} if body else {}, "sensor")


# --------------------------------------------------------------------------- sending


class _Datagram:
    """Raw bytes in the shape UDPClient.send reads (it only uses `.dgram`)."""

    def __init__(self, dgram: bytes) -> None:
        self.dgram = dgram


@dataclass(frozen=True)
class SenderStats:
    """What a NiMateSender has done.

    Attributes:
        frames: frames encoded and handed to the socket.
        datagrams: datagrams sent.
        send_errors: datagrams the OS refused (full buffer, no route); UDP drops them anyway.
        late_frames: frames sent more than one period after their slot (the pacer fell behind).
    """

    frames: int = 0
    datagrams: int = 0
    send_errors: int = 0
    late_frames: int = 0


@dataclass
class _SenderCounts:
    frames: int = 0
    datagrams: int = 0
    send_errors: int = 0
    late_frames: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)


class NiMateSender:
    """Sends BodiesFrames over UDP as NI mate would (a simulated NI mate, or a replay).

    Args:
        host: receiver address.
        port: receiver UDP port (NI mate's default is 7000).
        layout: "messages" or "bundle" (see `encode_frame`).
        naming: user numbering in addresses (see `address_of`).
        slash: start plain / suffix joint addresses with "/".
        sync: end each frame with `/NI_mate_sync`.

    Example:
        >>> with NiMateSender("127.0.0.1", 7000) as sender:  # doctest: +SKIP
        ...     sender.play(bodies_frames_of(read_recording("walk.csv")), rate_hz=30.0)
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 7000,
        layout: Layout = "messages",
        naming: Naming = "plain",
        slash: bool = False,
        sync: bool = True,
    ) -> None:
        self.host, self.port = host, int(port)
        self.layout, self.naming, self.slash, self.sync = layout, naming, slash, sync
        # A short timeout rather than python-osc's non-blocking default: a momentarily full
        # send buffer waits a little instead of dropping the datagram.
        self._client = UDPClient(host, self.port, timeout=0.05)
        self._counts = _SenderCounts()

    @property
    def stats(self) -> SenderStats:
        c = self._counts
        with c.lock:
            return SenderStats(c.frames, c.datagrams, c.send_errors, c.late_frames)

    def send_datagram(self, dgram: bytes) -> bool:
        """Send raw bytes (also malformed ones, for tests). Returns False if the OS refused."""
        try:
            self._client.send(_Datagram(dgram))  # type: ignore[arg-type]  # python-osc's send reads only .dgram; _Datagram carries raw bytes
        except OSError:
            with self._counts.lock:
                self._counts.send_errors += 1
            return False
        with self._counts.lock:
            self._counts.datagrams += 1
        return True

    def send(self, frame: BodiesFrame) -> int:
        """Send one frame now. Returns the number of datagrams sent."""
        sent = sum(self.send_datagram(d) for d in encode_frame(frame, self.layout, self.naming, self.slash, self.sync))
        with self._counts.lock:
            self._counts.frames += 1
        return sent

    def play(self, frames: Iterable[BodiesFrame], rate_hz: float = 30.0, stop: threading.Event | None = None) -> int:
        """Send frames at a fixed rate (absolute schedule, so sleep jitter does not accumulate).

        Args:
            frames: what to send (their own `t` is ignored; NI mate stamps nothing).
            rate_hz: frames per second.
            stop: set it to end early (from another thread).

        Returns:
            The number of frames sent.
        """
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz {rate_hz!r}: expected a positive number of frames per second")
        period = 1.0 / rate_hz
        start = time.monotonic()
        n = 0
        for frame in frames:
            if stop is not None and stop.is_set():
                break
            slot = start + n * period
            delay = slot - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif -delay > period:
                with self._counts.lock:
                    self._counts.late_frames += 1
            self.send(frame)
            n += 1
        return n

    def close(self) -> None:
        self._client.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = [
    "BUNDLE_PREFIX",
    "JOINT_OF_NI_MATE",
    "MAX_ABS_COORD_M",
    "NI_MATE_JOINTS",
    "NI_MATE_OF_JOINT",
    "REJECT_REASONS",
    "SYNC_ADDRESS",
    "UNNUMBERED_USER",
    "Decoded",
    "JointMessage",
    "Layout",
    "Naming",
    "NiMateSender",
    "RejectReason",
    "Rejected",
    "SenderStats",
    "SyncMessage",
    "address_of",
    "bodies_frames_of",
    "bundle_datagram",
    "decode_message",
    "encode_frame",
    "joint_datagrams",
    "sync_datagram",
    "user_joint_of_address",
]
