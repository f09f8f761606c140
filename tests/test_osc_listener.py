"""NI mate OSC: real UDP round trips of the Kinect study stream, the frame rules, and fuzzing.

The acceptance tests send the shipped Kinect session as NI mate would (30 Hz, real UDP
packets on 127.0.0.1) and check that the listener hands back exactly the recording's frames
(to float32, OSC's float). The fuzz tests feed the packet handler random bytes and broken
OSC and check that it never raises, never delivers a non-finite coordinate, and counts
what it rejected.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import pytest
from conftest import KINECT_STUDY
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal
from pythonosc.osc_message_builder import OscMessageBuilder

from console.sources import osc_listener as osc_listener_module
from console.sources.ni_mate import (
    MAX_ABS_COORD_M,
    NI_MATE_JOINTS,
    REJECT_REASONS,
    JointMessage,
    NiMateSender,
    Rejected,
    SyncMessage,
    address_of,
    bodies_frames_of,
    bundle_datagram,
    decode_message,
    encode_frame,
    sync_datagram,
    user_joint_of_address,
)
from console.sources.osc_listener import ListenerStats, NotOscError, OscListener, parse_packet
from estimators.geometry.frames import BodiesFrame
from estimators.io.recordings import Recording, read_recording

RATE_HZ = 30.0
STUDY = KINECT_STUDY / "subject01_collaborative.csv"


class FakeClock:
    """A clock the test moves by hand."""

    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


@pytest.fixture(scope="module")
def study() -> Recording:
    """The Kinect session with a few joints blanked (NaN), as real tracking output has."""
    rec = read_recording(STUDY)
    joints = {k: v.copy() for k, v in rec.joints.items()}
    rng = np.random.default_rng(5)
    for xyz in joints.values():
        xyz[rng.choice(rec.n_rows, size=rec.n_rows // 10, replace=False)] = np.nan
    joints["right_hand"][:, :] = np.where(np.arange(rec.n_rows)[:, None] % 17 == 3, np.nan, joints["right_hand"])
    return replace(rec, joints=joints)


def _f32(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float32)


def _assert_same_bodies(received: Sequence[BodiesFrame], expected: Sequence[BodiesFrame]) -> None:
    """Same frames in the same order, joints equal to float32 (what OSC 'f' carries)."""
    assert len(received) == len(expected)
    for i, (got, want) in enumerate(zip(received, expected)):
        assert got.frame == "sensor"
        assert sorted(got.bodies) == sorted(want.bodies), f"frame {i}"
        for uid, joints in want.bodies.items():
            assert sorted(got.bodies[uid]) == sorted(joints), f"frame {i}, user {uid}"
            for name, xyz in joints.items():
                assert got.bodies[uid][name].shape == (3,)
                assert_array_equal(_f32(got.bodies[uid][name]), _f32(xyz), err_msg=f"frame {i}, user {uid}, {name}")


def _round_trip(
    frames: list[BodiesFrame], layout: str, naming: str, slash: bool = False
) -> tuple[list[BodiesFrame], ListenerStats, float]:
    """Send frames over real UDP at RATE_HZ; return what the listener delivered, its stats, the send time."""
    received: list[BodiesFrame] = []
    with OscListener(port=0, max_frames=len(frames) + 8) as listener:
        host, port = listener.address
        assert host == "127.0.0.1"
        with NiMateSender(host, port, layout=layout, naming=naming, slash=slash) as sender:  # type: ignore[arg-type]
            start = time.monotonic()
            sent = sender.play(frames, rate_hz=RATE_HZ)
            elapsed = time.monotonic() - start
            assert sent == len(frames)
            assert sender.stats.send_errors == 0
        deadline = time.monotonic() + 2.0
        while listener.stats.frames < len(frames) and time.monotonic() < deadline:
            time.sleep(0.01)
        received = listener.poll()
        assert listener.alive
        stats = listener.stats
    assert not listener.alive
    return received, stats, elapsed


# --------------------------------------------------------------------------- acceptance over UDP


@pytest.mark.parametrize(("layout", "start", "n_frames", "slash"), [("messages", 0, 200, False), ("bundle", 900, 100, True)])
def test_study_stream_round_trips_over_udp(study: Recording, layout: str, start: int, n_frames: int, slash: bool) -> None:
    expected = list(bodies_frames_of(study))[start : start + n_frames]
    assert sum(len(f.bodies[0]) for f in expected) < 5 * n_frames  # some joints are NaN, hence not sent
    received, stats, elapsed = _round_trip(expected, layout, "plain", slash)
    _assert_same_bodies(received, expected)
    assert stats.frames == n_frames and stats.dropped_frames == 0
    assert stats.rejected_total == 0
    assert stats.joints == sum(len(f.bodies[0]) for f in expected)
    times = np.array([f.t for f in received])
    assert np.all(np.diff(times) > 0)
    # Received at the rate sent (loose: a loaded CI machine delays both ends).
    assert abs(np.median(np.diff(times)) - 1 / RATE_HZ) < 0.02
    assert elapsed == pytest.approx((n_frames - 1) / RATE_HZ, abs=2.0)


@pytest.mark.parametrize(("naming", "layout"), [("suffix", "messages"), ("prefix", "bundle"), ("user_prefix", "messages")])
def test_two_users_round_trip_over_udp(study: Recording, naming: str, layout: str) -> None:
    frames = list(bodies_frames_of(study))
    n = 50
    expected = []
    for a, b in zip(frames[300 : 300 + n], frames[1200 : 1200 + n]):
        # A second giver: another part of the session, one metre to the side.
        second = {k: v + np.array([1.0, 0.0, 0.2]) for k, v in b.bodies.get(0, {}).items()}
        expected.append(BodiesFrame(a.t, {1: a.bodies[0], 2: second}))
    received, stats, _ = _round_trip(expected, layout, naming)
    _assert_same_bodies(received, expected)
    assert stats.rejected_total == 0


def test_plain_naming_refuses_two_users() -> None:
    frame = BodiesFrame(0.0, {1: {"head": np.zeros(3)}, 2: {"head": np.ones(3)}})
    with pytest.raises(ValueError, match="plain"):
        encode_frame(frame, naming="plain")


# --------------------------------------------------------------------------- addresses and decoding

ACCEPTED = [
    ("Right_Hand", 0, "right_hand"),
    ("/Right_Hand", 0, "right_hand"),
    ("right_hand", 0, "right_hand"),
    ("Left_Shoulder_1", 1, "left_shoulder"),
    ("/Head_12", 12, "head"),
    ("/3/Torso", 3, "torso"),
    ("7/Neck", 7, "neck"),
    ("/user2/Left_Hand", 2, "left_hand"),
    ("/User_4/Right_Elbow", 4, "right_elbow"),
    ("/user5_Left_Knee", 5, "left_knee"),
    ("/USER_6_Right_Foot", 6, "right_foot"),
    ("/Left_Hip_9999", 9999, "left_hip"),
]
REJECTED_ADDRESSES = [
    "",
    "/",
    "/Hand",
    "/Right_Hand_Tip",
    "/Right_Hand_",
    "/Right_Hand_12345",
    "/1/Right_Hand_2",
    "/user1/Right_Hand_2",
    "/user/Head",
    "//Head",
    "/Head/",
    "/skeleton/Head",
    "/joint",
    "Right Hand",
    "/Right_Hand\n",
]


@pytest.mark.parametrize(("address", "user", "joint"), ACCEPTED)
def test_accepted_address_forms(address: str, user: int, joint: str) -> None:
    assert user_joint_of_address(address) == (user, joint)
    decoded = decode_message(address, [0.5, -1.0, 2.0])
    assert isinstance(decoded, JointMessage)
    assert (decoded.user, decoded.joint) == (user, joint)
    assert_array_equal(decoded.xyz, [0.5, -1.0, 2.0])


@pytest.mark.parametrize("address", REJECTED_ADDRESSES)
def test_rejected_address_forms(address: str) -> None:
    assert user_joint_of_address(address) is None
    decoded = decode_message(address, [0.0, 0.0, 1.0])
    assert isinstance(decoded, Rejected) and decoded.reason == "unknown_address"


def test_every_ni_mate_joint_maps_to_snake_case_and_back() -> None:
    for name in NI_MATE_JOINTS:
        ours = name.lower()
        for naming in ("plain", "suffix", "prefix", "user_prefix"):
            user = 0 if naming == "plain" else 3
            assert user_joint_of_address(address_of(user, ours, naming)) == (user, ours)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="left_wrist"):
        address_of(1, "left_wrist")


@pytest.mark.parametrize(
    ("address", "args", "reason"),
    [
        ("/Right_Hand", [1.0, 2.0], "wrong_args"),
        ("/Right_Hand", [1.0, 2.0, 3.0, 4.0], "wrong_args"),
        ("/Right_Hand", ["1", "2", "3"], "wrong_args"),
        ("/Right_Hand", [True, False, True], "wrong_args"),
        ("/Right_Hand", [1.0, None, 3.0], "wrong_args"),
        ("/Right_Hand", [], "wrong_args"),
        ("/Right_Hand", [math.nan, 0.0, 1.0], "non_finite"),
        ("/Right_Hand", [0.0, math.inf, 1.0], "non_finite"),
        ("/Right_Hand", [0.0, 0.0, -math.inf, 1.0, 0.0, 0.0, 0.0], "non_finite"),
        ("/Right_Hand", [1e9, 0.0, 1.0], "out_of_range"),
        ("/Right_Hand", [0.0, -100.5, 1.0], "out_of_range"),
        ("/Right_Hand", [0, 0, 2**62], "out_of_range"),
        ("/NI_mate_sync", [1, 2], "wrong_args"),
        ("/NI_mate", [1], "unknown_address"),
    ],
)
def test_decode_rejections(address: str, args: list[object], reason: str) -> None:
    decoded = decode_message(address, args)
    assert isinstance(decoded, Rejected) and decoded.reason == reason


def test_decode_accepts_basic_and_orientation_and_sync_forms() -> None:
    assert isinstance(decode_message("/NI_mate_sync", []), SyncMessage)
    assert isinstance(decode_message("NI_mate_sync", ["x"]), SyncMessage)
    with_quat = decode_message("Head", [0.1, 0.6, 1.6, 1.0, 0.0, 0.0, 0.0])
    assert isinstance(with_quat, JointMessage)
    assert_array_equal(with_quat.xyz, [0.1, 0.6, 1.6])
    ints = decode_message("Head", [0, 1, 2])
    assert isinstance(ints, JointMessage) and ints.xyz.dtype == float
    edge = decode_message("Head", [MAX_ABS_COORD_M, -MAX_ABS_COORD_M, 0.0])
    assert isinstance(edge, JointMessage)


def test_ni_mate_bare_addresses_parse() -> None:
    """NI mate sends joints without OSC's leading slash; python-osc's OscPacket would refuse them."""
    (dgram,) = encode_frame(BodiesFrame(0.0, {0: {"right_hand": np.array([0.25, 0.5, 1.5])}}), sync=False)
    assert dgram.startswith(b"Right_Hand\x00")
    packet = parse_packet(dgram)
    assert not packet.is_bundle and packet.messages == (("Right_Hand", (0.25, 0.5, 1.5)),)


# --------------------------------------------------------------------------- frame rules (no sockets)


def _joint(address: str, xyz: Sequence[float]) -> bytes:
    b = OscMessageBuilder(address)
    for v in xyz:
        b.add_arg(float(v), OscMessageBuilder.ARG_TYPE_FLOAT)
    return b.build().dgram


def test_sync_closes_frame_and_last_repeated_joint_wins() -> None:
    clock = FakeClock()
    listener = OscListener(clock=clock)
    listener.handle_packet(sync_datagram())  # markers seen; an empty close emits nothing
    assert listener.poll() == []
    listener.handle_packet(_joint("Head", [0, 1, 2]))
    listener.handle_packet(_joint("Head", [0, 1, 3]))  # same joint again before the sync: last wins
    listener.handle_packet(_joint("Right_Hand_2", [1, 1, 1]))
    assert listener.poll() == []  # still open
    clock.t += 0.01
    listener.handle_packet(sync_datagram())
    (frame,) = listener.poll()
    assert frame.t == clock.t
    assert sorted(frame.bodies) == [0, 2]
    assert_array_equal(frame.bodies[0]["head"], [0, 1, 3])


def test_bundle_closes_frame_once_even_with_a_sync_inside() -> None:
    listener = OscListener(clock=FakeClock())
    frame = BodiesFrame(0.0, {0: {"head": np.array([0.0, 0.5, 2.0]), "left_hand": np.array([-0.2, 0.0, 1.8])}})
    for sync in (True, False):
        (dgram,) = encode_frame(frame, layout="bundle", sync=sync)
        listener.handle_packet(dgram)
    out = listener.poll()
    assert len(out) == 2
    _assert_same_bodies(out, [frame, frame])


def test_without_markers_a_repeated_joint_starts_the_next_frame() -> None:
    clock = FakeClock()
    listener = OscListener(clock=clock)
    for k in range(3):
        clock.t += 1 / 30
        listener.handle_packet(_joint("Head", [0, 0, k]))
        listener.handle_packet(_joint("Left_Hand", [0, 1, k]))
    first, second = listener.poll()  # the third is still open
    assert_array_equal(first.bodies[0]["head"], [0, 0, 0])
    assert_array_equal(second.bodies[0]["left_hand"], [0, 1, 1])
    assert second.t == pytest.approx(100 + 2 / 30)  # time of the frame's last joint
    clock.t += 0.2  # no more packets: poll closes the open frame after the timeout
    (third,) = listener.poll()
    assert_array_equal(third.bodies[0]["head"], [0, 0, 2])


def test_a_lost_sync_does_not_merge_frames_across_a_pause() -> None:
    clock = FakeClock()
    listener = OscListener(clock=clock, frame_timeout_s=0.1)
    listener.handle_packet(sync_datagram())
    listener.handle_packet(_joint("Head", [0, 0, 1]))  # its sync is lost
    clock.t += 0.5
    listener.handle_packet(_joint("Neck", [0, 0, 2]))
    listener.handle_packet(sync_datagram())
    first, second = listener.poll()
    assert list(first.bodies[0]) == ["head"] and first.t == 100.0
    assert list(second.bodies[0]) == ["neck"] and second.t == 100.5


def test_full_queue_drops_oldest_and_counts() -> None:
    listener = OscListener(clock=FakeClock(), max_frames=3)
    for k in range(5):
        listener.handle_packet(_joint("Torso", [0, 0, k]))
        listener.handle_packet(sync_datagram())
    out = listener.poll()
    assert [f.bodies[0]["torso"][2] for f in out] == [2, 3, 4]
    s = listener.stats
    assert (s.frames, s.dropped_frames) == (5, 2)
    assert listener.poll() == []


def test_stats_count_each_rejection_reason() -> None:
    listener = OscListener(clock=FakeClock(), max_packet_bytes=4096)
    bad = {
        "not_osc": [
            b"",
            b"\x00\x00\x00\x00",
            b"hello",
            b"#bundle\x00\x00",
            b"/Head\x00\x00\x00fff\x00",
            b"/Head\x00\x00\x00,fff\x00\x00\x00\x00",
        ],
        "too_large": [b"/Head\x00\x00\x00,fff" + b"\x00" * 5000],
        "unknown_address": [_joint("/Spine", [0, 0, 1]), _joint("/Right_Hand_Tip", [0, 0, 1])],
        "wrong_args": [_joint("/Head", [0, 1]), OscMessageBuilder("/Head").build().dgram],
        "non_finite": [_joint("/Head", [math.nan, 0, 1]), _joint("/Head", [0, math.inf, 1])],
        "out_of_range": [_joint("/Head", [0, 0, 1e9])],
    }
    for dgrams in bad.values():
        for d in dgrams:
            listener.handle_packet(d)
    listener.handle_packet(sync_datagram())
    s = listener.stats
    assert listener.poll() == []
    assert s.packets == sum(map(len, bad.values())) + 1
    for reason, dgrams in bad.items():
        assert s.rejected[reason] == len(dgrams), reason
    assert s.rejected["internal_error"] == 0 and s.joints == 0 and s.frames == 0
    assert set(s.rejected) == set(REJECT_REASONS)


def test_an_internal_error_is_counted_not_raised(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(address: str, args: Sequence[object]) -> object:
        if address == "Neck":
            raise RuntimeError("bug")
        return decode_message(address, args)

    monkeypatch.setattr(osc_listener_module, "decode_message", broken)
    listener = OscListener(clock=FakeClock())
    listener.handle_packet(_joint("Head", [0, 0, 1]))
    listener.handle_packet(_joint("Neck", [0, 0, 1]))
    listener.handle_packet(_joint("Torso", [0, 0, 1]))
    listener.handle_packet(sync_datagram())
    (frame,) = listener.poll()
    assert list(frame.bodies[0]) == ["torso"]  # the frame broken by the bug is dropped, the next is fine
    assert listener.stats.rejected["internal_error"] == 1


# --------------------------------------------------------------------------- fuzzing

_ADDRESSES = st.sampled_from([a for a, _, _ in ACCEPTED] + REJECTED_ADDRESSES[2:] + ["/NI_mate_sync", "NI_mate_sync"]) | st.text(
    alphabet=st.characters(min_codepoint=33, max_codepoint=126), min_size=1, max_size=24
)
_COORDS = st.floats(allow_nan=True, allow_infinity=True, width=32) | st.sampled_from([1e9, -1e9, 100.0, -100.0, 100.5])
_ARG = st.one_of(
    st.tuples(st.just("f"), _COORDS),
    st.tuples(st.just("d"), st.floats(allow_nan=True, allow_infinity=True)),
    st.tuples(st.just("i"), st.integers(-(2**31), 2**31 - 1)),
    st.tuples(st.just("h"), st.integers(-(2**63), 2**63 - 1)),
    st.tuples(st.just("s"), st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), max_size=8)),
    st.tuples(st.just("b"), st.binary(min_size=1, max_size=12)),
    st.tuples(st.sampled_from(["T", "F", "N"]), st.none()),
)


@st.composite
def osc_messages(draw: st.DrawFn) -> bytes:
    """Well-formed OSC messages with joint-like or random addresses and arguments of any type."""
    builder = OscMessageBuilder(draw(_ADDRESSES))
    for kind, value in draw(st.lists(_ARG, max_size=9)):
        builder.add_arg(value, kind)
    return builder.build().dgram


@st.composite
def joint_messages(draw: st.DrawFn) -> bytes:
    """Joint and sync messages with 2-8 coordinates drawn to include NaN, inf and 1e9."""
    builder = OscMessageBuilder(draw(st.sampled_from([a for a, _, _ in ACCEPTED] + ["/NI_mate_sync"])))
    for _ in range(draw(st.sampled_from([3, 3, 3, 7, 2, 4, 8, 0, 1]))):
        kind = draw(st.sampled_from(["f", "f", "d", "i"]))
        value = draw(st.integers(-200, 200) if kind == "i" else _COORDS if kind == "f" else st.floats())
        builder.add_arg(value, kind)
    return builder.build().dgram


@st.composite
def mangled(draw: st.DrawFn, inner: st.SearchStrategy[bytes]) -> bytes:
    """A datagram cut short, with flipped bytes, or with junk appended."""
    data = bytearray(draw(inner))
    how = draw(st.sampled_from(["as_is", "truncate", "flip", "append"]))
    if how == "truncate" and data:
        del data[draw(st.integers(0, len(data) - 1)) :]
    elif how == "flip" and data:
        for _ in range(draw(st.integers(1, 4))):
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
    elif how == "append":
        data += draw(st.binary(max_size=16))
    return bytes(data)


_MESSAGES = osc_messages() | joint_messages()
_BUNDLES = st.lists(_MESSAGES, max_size=6).map(bundle_datagram)
_NESTED = st.recursive(_BUNDLES, lambda inner: st.lists(inner | _MESSAGES, max_size=3).map(bundle_datagram), max_leaves=8)
_HUGE = st.integers(16385, 20000).map(lambda n: _joint("/Head", [0, 0, 1])[:-12] + b"\x00" * n)
PACKETS = st.one_of(
    st.binary(max_size=512), osc_messages(), joint_messages(), _BUNDLES, _NESTED, mangled(_MESSAGES), mangled(_NESTED), _HUGE
)
# No example database: the tree is shared, and the seeds below are what matter.
FUZZ = settings(
    max_examples=400, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large]
)


def _assert_sane(frames: Sequence[BodiesFrame]) -> None:
    for f in frames:
        assert math.isfinite(f.t) and f.frame == "sensor"
        for joints in f.bodies.values():
            assert joints
            for xyz in joints.values():
                assert xyz.shape == (3,) and np.all(np.isfinite(xyz)) and np.all(np.abs(xyz) <= MAX_ABS_COORD_M)


@FUZZ
@given(st.lists(PACKETS, min_size=1, max_size=12))
def test_fuzz_packet_handler_never_raises_and_delivers_only_finite_joints(packets: list[bytes]) -> None:
    clock = FakeClock()
    listener = OscListener(clock=clock)
    for p in packets:
        clock.t += 0.004
        listener.handle_packet(p)
    clock.t += 1.0
    _assert_sane(listener.poll())
    s = listener.stats
    assert s.packets == len(packets)
    assert s.rejected["internal_error"] == 0
    # Every message is accounted for: accepted as a joint or sync, or rejected with a reason.
    n_joint_or_sync = 0
    n_parsed = 0
    for p in packets:
        if len(p) > listener.max_packet_bytes:
            continue
        try:
            msgs = parse_packet(p).messages
        except NotOscError:
            continue
        n_parsed += 1
        n_joint_or_sync += sum(not isinstance(decode_message(a, args), Rejected) for a, args in msgs)
    assert s.rejected["not_osc"] + s.rejected["too_large"] == len(packets) - n_parsed
    message_rejections = s.rejected_total - s.rejected["not_osc"] - s.rejected["too_large"]
    assert message_rejections + n_joint_or_sync == s.messages


def _is_frame_content(packet: bytes) -> bool:
    try:
        contents = parse_packet(packet)
    except NotOscError:
        return False
    return contents.is_bundle or any(not isinstance(decode_message(a, args), Rejected) for a, args in contents.messages)


# Garbage that happens to be a real joint, sync or bundle is not garbage.
GARBAGE = PACKETS.filter(lambda g: not _is_frame_content(g))


_BODY = st.dictionaries(
    st.sampled_from([j.lower() for j in NI_MATE_JOINTS]),
    st.tuples(*[st.floats(-5, 5, width=32)] * 3).map(lambda v: np.array(v, dtype=float)),
    min_size=1,
    max_size=5,
)


@settings(FUZZ, max_examples=200)
@given(
    st.lists(
        st.tuples(st.dictionaries(st.integers(1, 6), _BODY, min_size=1, max_size=3), st.lists(GARBAGE, max_size=3)),
        min_size=1,
        max_size=6,
    ),
    st.sampled_from(["messages", "bundle"]),
)
def test_fuzz_garbage_between_frames_leaves_the_frames_intact(
    stream: list[tuple[dict[int, dict[str, np.ndarray]], list[bytes]]], layout: str
) -> None:
    clock = FakeClock()
    listener = OscListener(clock=clock)
    expected = []
    for bodies, garbage in stream:
        frame = BodiesFrame(0.0, bodies)
        expected.append(frame)
        for d in encode_frame(frame, layout=layout, naming="suffix"):  # type: ignore[arg-type]
            listener.handle_packet(d)
        for g in garbage:
            listener.handle_packet(g)
        clock.t += 1 / 30
    received = listener.poll()
    _assert_sane(received)
    _assert_same_bodies(received, expected)


def test_fuzz_over_udp_thread_survives_and_counts() -> None:
    """Garbage and valid frames interleaved on a real socket: every packet is accounted for."""
    rng = np.random.default_rng(11)
    garbage: dict[str, list[bytes]] = {
        "not_osc": [rng.bytes(int(n)) for n in rng.integers(1, 600, size=40)]
        + [b"#bundle\x00" + rng.bytes(20), b"/Head\x00\x00\x00,fq\x00" + rng.bytes(8)],
        "too_large": [b"/Head\x00\x00\x00,fff" + bytes(60000), b"#bundle\x00" + bytes(30000)],
        "unknown_address": [_joint("/Spine_Base", [0, 0, 1]), _joint("/NI_mate", [1, 2, 3])],
        "wrong_args": [_joint("Head_1", [0, 1]), struct.pack(">8s4si", b"Head_1\x00\x00", b",i\x00\x00", 3)],
        "non_finite": [_joint("Head_1", [math.nan, 0, 1]), _joint("Head_1", [0, -math.inf, 1])],
        "out_of_range": [_joint("Head_1", [0, 0, 1e9]), _joint("Head_1", [-1e30, 0, 0])],
    }
    assert not any(_is_frame_content(g) for g in garbage["not_osc"])
    flat = [g for gs in garbage.values() for g in gs]
    rng.shuffle(flat)  # type: ignore[arg-type]
    frame = BodiesFrame(0.0, {1: {"head": np.array([0.1, 0.6, 1.6]), "right_hand": np.array([0.3, -0.2, 1.4])}})
    with OscListener(port=0) as listener, NiMateSender(*listener.address, naming="suffix") as sender:
        n_valid_packets = 0
        for k, g in enumerate(flat):
            assert sender.send_datagram(g)
            if k % 5 == 0:
                n_valid_packets += sender.send(frame)
                time.sleep(0.002)
        deadline = time.monotonic() + 3.0
        while listener.stats.packets < len(flat) + n_valid_packets and time.monotonic() < deadline:
            time.sleep(0.01)
        assert listener.alive
        frames = listener.poll()
        s = listener.stats
    assert s.packets == len(flat) + n_valid_packets
    for reason, gs in garbage.items():
        assert s.rejected[reason] == len(gs), reason
    assert s.rejected["internal_error"] == 0
    _assert_sane(frames)
    _assert_same_bodies(frames, [frame] * len(range(0, len(flat), 5)))
