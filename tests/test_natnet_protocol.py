"""NatNet sans-IO protocol: round trips, hand-built layouts, fuzz, truncation, versions."""

import struct

import pytest
from hypothesis import given, settings, strategies as st

from groundstation.mocap import natnet as nn

F32 = st.floats(width=32, allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6)
V3 = st.tuples(F32, F32, F32)
I32 = st.integers(-(2**31), 2**31 - 1)
I16 = st.integers(-(2**15), 2**15 - 1)
NAME = st.text(st.characters(min_codepoint=33, max_codepoint=0x7E), max_size=8)
RB = st.builds(nn.RigidBody, I32, V3, st.tuples(F32, F32, F32, F32), F32, I16)
DEV = st.builds(nn.AnalogDevice, I32, st.lists(st.lists(F32, max_size=3).map(tuple), max_size=2).map(tuple))


def frames(version):
    assets = (st.lists(st.builds(nn.Asset, I32, st.lists(RB, max_size=2).map(tuple),
                                 st.lists(st.builds(nn.AssetMarker, I32, V3, F32, I16, F32), max_size=2).map(tuple)),
                       max_size=2).map(tuple) if version >= (4, 1) else st.just(()))
    prec = st.integers(0, 2**32 - 1) if version >= (4, 1) else st.just(0)
    return st.builds(
        nn.FrameOfData, I32, st.lists(RB, max_size=4).map(tuple),
        st.lists(st.builds(nn.MarkerSet, NAME, st.lists(V3, max_size=3).map(tuple)), max_size=2).map(tuple),
        st.lists(V3, max_size=2).map(tuple),
        st.lists(st.builds(nn.Skeleton, I32, st.lists(RB, max_size=2).map(tuple)), max_size=2).map(tuple),
        assets,
        st.lists(st.builds(nn.LabeledMarker, I32, V3, F32, I16, F32), max_size=3).map(tuple),
        st.lists(DEV, max_size=2).map(tuple), st.lists(DEV, max_size=2).map(tuple),
        st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1), st.floats(allow_nan=False),
        st.integers(0, 2**64 - 1), st.integers(0, 2**64 - 1), st.integers(0, 2**64 - 1), prec, prec, I16)


@pytest.mark.parametrize("version", nn.SUPPORTED_VERSIONS)
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_frame_round_trip_every_version(version, data):
    frame = data.draw(frames(version))
    assert nn.decode(nn.encode(frame, version), version) == frame


def _model(version):
    named = version >= (4, 0)
    rb = nn.RigidBodyDescription("drone", 3, -1, (0.5, 0.0, 0.25),
                                 (nn.RBMarker((0.0, 0.125, 0.0), 7, "m1" if named else ""),
                                  nn.RBMarker((1.0, 0.0, 0.0), 8, "m2" if named else "")))
    bone = nn.RigidBodyDescription("hip", 21, 0, (0.0, 1.0, 0.0))
    return nn.ModelDef((nn.MarkerSetDescription("all", ("a", "b")), rb, nn.SkeletonDescription("A", 2, (bone,)),
                        nn.CameraDescription("cam1", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0))))


@pytest.mark.parametrize("version", nn.SUPPORTED_VERSIONS)
def test_modeldef_round_trip_and_names(version):
    model = _model(version)
    back = nn.decode(nn.encode(model, version), version)
    assert back == model and back.complete
    assert back.rigid_body_names() == {3: "drone"}


def test_modeldef_41_skips_unknown_types_by_size_and_older_stops():
    model = nn.ModelDef((nn.OpaqueDescription(3, b"\x01\x02\x03"), nn.RigidBodyDescription("A", 1)))
    assert nn.decode(nn.encode(model, (4, 1)), (4, 1)) == model
    # 3.1: a force plate (type 3) has no size field: decoding stops there, flagged incomplete
    raw = struct.pack("<HHii", nn.NAT_MODELDEF, 8, 1, 3)
    assert nn.decode(raw, (3, 1)) == nn.ModelDef((), complete=False)


@pytest.mark.parametrize("msg", [
    nn.Connect((4, 1, 0, 0)), nn.Connect((3, 0, 0, 0)),
    nn.ServerInfo("Motive", (3, 1, 2, 0), (4, 1, 0, 0), 10_000_000, 1511, True, "239.255.42.99"),
    nn.ServerInfo("Motive", (2, 3, 0, 0), (3, 0, 0, 0), 0, 1511, False, "0.0.0.0"),
    nn.Request("Bitstream,4.1"), nn.Response(0), nn.Response(-1), nn.Response("Bitstream,4.1"),
    nn.RequestModelDef(), nn.RequestFrame(), nn.KeepAlive(), nn.Disconnect(), nn.MessageString("hello"),
    nn.UnrecognizedRequest()])
def test_message_round_trip(msg):
    assert nn.decode(nn.encode(msg)) == msg


# --- layouts checked against bytes built by hand from the SDK sample --------------------


def test_connect_layout_is_the_sdk_sample_ping():
    # SDK-py send_request(NAT_CONNECT): 270 bytes "Ping"+NULs, [265..268] = version, size 271, NUL appended
    raw = nn.encode(nn.Connect((4, 1, 0, 0)))
    payload = bytearray(270)
    payload[0:4] = b"Ping"
    payload[265:269] = bytes([4, 1, 0, 0])
    assert raw == struct.pack("<HH", 0, 271) + bytes(payload) + b"\0"


def test_serverinfo_layout_is_ssender_server():
    name = b"Motive".ljust(256, b"\0")
    raw = (struct.pack("<HH", 1, 279) + name + bytes([3, 1, 0, 0]) + bytes([4, 1, 0, 0])
           + struct.pack("<QH?", 3_000_000, 1511, True) + bytes([239, 255, 42, 99]))
    assert nn.decode(raw) == nn.ServerInfo("Motive", (3, 1, 0, 0), (4, 1, 0, 0), 3_000_000, 1511, True,
                                           "239.255.42.99")
    assert nn.encode(nn.decode(raw)) == raw


def _hand_frame(version):
    """One rigid body (id 5), one labeled marker, empty everything else, built field by field."""
    sized = version >= (4, 1)

    def section(count, body):
        return struct.pack("<i", count) + (struct.pack("<i", len(body)) if sized else b"") + body

    rb = (struct.pack("<i", 5) + struct.pack("<3f", 1.0, 2.0, 3.0) + struct.pack("<4f", 0.0, 0.5, 0.0, 0.75)
          + struct.pack("<f", 0.25) + struct.pack("<h", 0))  # params 0: tracking lost
    lm = struct.pack("<i", (5 << 16) | 2) + struct.pack("<3f", 1.0, 1.0, 1.0) + struct.pack("<f", 0.5) \
        + struct.pack("<h", 1) + struct.pack("<f", 0.125)
    body = struct.pack("<i", 77) + section(0, b"") + section(0, b"") + section(1, rb) + section(0, b"")
    if sized:
        body += section(0, b"")  # assets
    body += section(1, lm) + section(0, b"") + section(0, b"")
    body += struct.pack("<IIdQQQ", 11, 12, 1.5, 100, 200, 300)
    if sized:
        body += struct.pack("<II", 40, 41)
    body += struct.pack("<h", 2)
    return struct.pack("<HH", 7, len(body)) + body


@pytest.mark.parametrize("version", nn.SUPPORTED_VERSIONS)
def test_frame_layout_against_hand_built_bytes(version):
    raw = _hand_frame(version)
    f = nn.decode(raw, version)
    assert f.frame_number == 77
    (rb,) = f.rigid_bodies
    assert rb.id == 5 and rb.position == (1.0, 2.0, 3.0)
    assert rb.orientation == (0.75, 0.0, 0.5, 0.0)  # wire qx qy qz qw -> (w, x, y, z)
    assert rb.mean_error == 0.25 and not rb.tracking_valid
    (lm,) = f.labeled_markers
    assert lm.id >> 16 == 5 and lm.id & 0xFFFF == 2 and lm.residual == 0.125
    assert (f.timecode, f.timecode_sub, f.timestamp) == (11, 12, 1.5)
    assert (f.stamp_mid_exposure, f.stamp_data_received, f.stamp_transmit) == (100, 200, 300)
    assert (f.precision_secs, f.precision_frac) == ((40, 41) if version >= (4, 1) else (0, 0))
    assert f.models_changed
    assert nn.encode(f, version) == raw


def test_40_frame_with_precision_stamps_is_accepted():
    # SDK-py reads the precision stamps for every major >= 4; SDK-py-2025 only for 4.1+
    raw = _hand_frame((4, 0))
    body = raw[4:-2] + struct.pack("<II", 40, 41) + raw[-2:]
    f = nn.decode(struct.pack("<HH", 7, len(body)) + body, (4, 0))
    assert (f.precision_secs, f.precision_frac, f.params) == (40, 41, 2)


def test_rigid_body_is_38_bytes_from_v3():
    one = nn.FrameOfData(1, (nn.RigidBody(1, (0.0, 0.0, 0.0)),))
    none = nn.FrameOfData(1)
    for v in nn.SUPPORTED_VERSIONS:
        assert len(nn.encode(one, v)) - len(nn.encode(none, v)) == 38


# --- versions, fuzz, truncation -------------------------------------------------------


@pytest.mark.parametrize("bad", [(2, 9), (4, 2), (5, 0), (0, 0)])
def test_unsupported_version_is_a_clear_error(bad):
    with pytest.raises(nn.NatNetVersionError, match=r"not supported \(supported: 3.0, 3.1, 4.0, 4.1\)"):
        nn.NatNetParser(bad)
    with pytest.raises(nn.NatNetVersionError):
        nn.encode(nn.FrameOfData(1), bad)


def test_parse_version_text():
    assert nn.parse_version("4.1") == (4, 1)
    with pytest.raises(nn.NatNetVersionError, match="MAJOR.MINOR"):
        nn.parse_version("four")


def _sample(version):
    rbs = tuple(nn.RigidBody(i, (0.5 * i, 1.0, -2.0), (1.0, 0.0, 0.0, 0.0), 0.25, 1) for i in range(3))
    return nn.encode(nn.FrameOfData(9, rbs, (nn.MarkerSet("set", ((1.0, 2.0, 3.0),)),),
                                    labeled_markers=(nn.LabeledMarker(1, (0.0, 0.0, 0.0)),),
                                    devices=(nn.AnalogDevice(1, ((1.0, 2.0),)),), timestamp=2.0), version)


@pytest.mark.parametrize("version", nn.SUPPORTED_VERSIONS)
def test_truncation_at_every_offset_is_counted_never_fatal(version):
    raw = _sample(version)
    parser = nn.NatNetParser(version)
    for cut in range(len(raw)):
        assert parser.feed(raw[:cut]) is None
    assert parser.stats.received == len(raw) and parser.stats.rejected == len(raw)
    assert parser.stats.parsed == 0
    # the same payload truncated but with its header rewritten to match: still rejected
    fixed = nn.NatNetParser(version)
    for cut in range(4, len(raw)):
        assert fixed.feed(struct.pack("<HH", 7, cut - 4) + raw[4:cut]) is None
    assert fixed.stats.rejected == len(raw) - 4
    assert parser.feed(raw) is not None and parser.stats.parsed == 1


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300), st.sampled_from(nn.SUPPORTED_VERSIONS))
def test_random_bytes_never_raise(data, version):
    parser = nn.NatNetParser(version)
    msg = parser.feed(data)
    s = parser.stats
    assert s.received == 1 and s.parsed + s.rejected == 1
    assert (msg is None) == (s.rejected == 1)


@settings(max_examples=300, deadline=None)
@given(st.data(), st.sampled_from(nn.SUPPORTED_VERSIONS))
def test_mutated_frames_never_raise(data, version):
    raw = bytearray(_sample(version))
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] = data.draw(st.integers(0, 255))
    parser = nn.NatNetParser(version)
    parser.feed(bytes(raw))
    assert parser.stats.parsed + parser.stats.rejected == 1


def test_unknown_id_and_trailing_bytes():
    parser = nn.NatNetParser()
    assert parser.feed(struct.pack("<HH", 55, 0)) is None and parser.stats.unknown == 1
    # the SDK sample sends a NUL after zero-length requests: bytes past the declared size are ignored
    assert parser.feed(struct.pack("<HH", nn.NAT_KEEPALIVE, 0) + b"\0") == nn.KeepAlive()


def test_frame_to_poses_converts_motive_to_enu():
    # Motive (x, y up, z) = (1, 2, 3) -> ENU (1, -3, 2); a Motive yaw of +40 deg about +y -> ENU +40 deg
    import math
    half = math.radians(40) / 2
    q_motive = (math.cos(half), 0.0, math.sin(half), 0.0)
    frame = nn.FrameOfData(1, (nn.RigidBody(4, (1.0, 2.0, 3.0), q_motive, 0.0, 1),
                               nn.RigidBody(5, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), 0.0, 0)))
    pf = nn.frame_to_poses(frame, {4: "A", 5: "B"}, t=12.5)
    assert pf.t == 12.5 and pf.bodies["A"].position == (1.0, -3.0, 2.0)
    assert pf.bodies["A"].heading == pytest.approx(math.radians(40))
    assert pf.untracked == {"B"} and "B" not in pf.bodies
