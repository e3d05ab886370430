"""The sans-IO link state: events for bytes, without sockets or clocks (drivers/link.py)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.drivers.link import (BadPacket, CommandAck, DuplicateSystem, Heartbeat, Ignored, LinkBack,
                          LinkLost, LinkState, Message)

A = ("127.0.0.1", 5001)
B = ("127.0.0.1", 5002)


def codec(sysid: int = 1, compid: int = 1) -> mavlink.MAVLink:
    return mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def hb(sysid: int = 1, autopilot: int = 3, base_mode: int = 0, custom_mode: int = 20) -> bytes:
    return mavlink.MAVLink_heartbeat_message(2, autopilot, base_mode, custom_mode, 3, 3).pack(codec(sysid))


def att(sysid: int = 1) -> bytes:
    return mavlink.MAVLink_attitude_message(10, 0.1, 0.2, 0.3, 0, 0, 0).pack(codec(sysid))


def ack(sysid: int = 1, command: int = 400, result: int = 0) -> bytes:
    return mavlink.MAVLink_command_ack_message(command, result).pack(codec(sysid))


def test_heartbeat_event_carries_ids_source_and_mode():
    link = LinkState()
    (ev,) = link.receive_bytes(hb(base_mode=128 | 1), A, 1.0)
    assert isinstance(ev, Heartbeat)
    assert (ev.sysid, ev.compid, ev.source, ev.autopilot, ev.custom_mode) == (1, 1, A, 3, 20)
    assert ev.armed and ev.is_autopilot and not ev.claimed


def test_unclaimed_system_messages_are_ignored_claimed_delivered():
    link = LinkState()
    link.receive_bytes(hb(sysid=7), A, 0.0)
    (ev,) = link.receive_bytes(att(sysid=7), A, 0.1)
    assert isinstance(ev, Ignored) and ev.sysid == 7 and ev.type == "ATTITUDE"
    link.claim(7)
    (ev,) = link.receive_bytes(att(sysid=7), A, 0.2)
    assert isinstance(ev, Message) and ev.msg.get_type() == "ATTITUDE"
    (ev,) = link.receive_bytes(ack(sysid=7, result=4), A, 0.3)
    assert isinstance(ev, CommandAck) and (ev.command, ev.result) == (400, 4)
    assert link.stats.ignored == 1 and link.stats.delivered == 3


def test_duplicate_system_id_from_a_second_source_is_refused_once_reported():
    link = LinkState(claimed=[1])
    link.receive_bytes(hb(), A, 0.0)
    evs = link.receive_bytes(hb(), B, 0.1)
    assert len(evs) == 1 and isinstance(evs[0], DuplicateSystem) and evs[0].pinned
    assert evs[0].known_source == A and "pinned at 127.0.0.1:" in evs[0].message
    assert link.receive_bytes(att(), B, 0.2) == []  # refused again, reported once
    assert link.stats.refused == 2
    assert isinstance(link.receive_bytes(att(), A, 0.3)[0], Message)
    assert link.source_of(1) == A


def test_link_lost_after_timeout_and_back_on_next_heartbeat():
    link = LinkState(link_loss_s=3.0)
    link.receive_bytes(hb(), A, 10.0)
    assert link.tick(12.9) == []
    (lost,) = link.tick(13.1)
    assert isinstance(lost, LinkLost) and lost.sysid == 1 and lost.silence > 3.0
    assert link.tick(14.0) == []  # reported once
    evs = link.receive_bytes(hb(), A, 20.0)
    assert isinstance(evs[0], LinkBack) and abs(evs[0].silence - 10.0) < 1e-9


def test_a_lost_system_may_come_back_from_another_source():
    link = LinkState(link_loss_s=1.0)
    link.receive_bytes(hb(), A, 0.0)
    link.tick(2.0)
    evs = link.receive_bytes(hb(), B, 2.5)
    assert isinstance(evs[0], LinkBack) and link.source_of(1) == B


def test_garbage_and_truncated_datagrams_are_counted_not_fatal():
    link = LinkState()
    evs = link.receive_bytes(b"\x00\x01garbage", A, 0.0)
    assert evs and all(isinstance(e, BadPacket) for e in evs)
    good = hb()
    evs = link.receive_bytes(good[:-3], A, 0.1)
    assert [e.reason for e in evs] == ["truncated packet"]
    # a truncated datagram does not swallow the next one
    (ev,) = link.receive_bytes(good, A, 0.2)
    assert isinstance(ev, Heartbeat)
    corrupt = bytearray(good)
    corrupt[-1] ^= 0xFF
    evs = link.receive_bytes(bytes(corrupt), A, 0.3)
    assert evs and isinstance(evs[0], BadPacket)


def test_stream_source_keeps_partial_packets():
    link = LinkState()
    data = hb() + att()
    assert link.receive_bytes(data[:5], "tcp", 0.0, datagram=False) == []
    evs = link.receive_bytes(data[5:], "tcp", 0.0, datagram=False)
    assert [type(e) for e in evs] == [Heartbeat, Ignored]


def test_own_system_id_is_not_a_vehicle():
    link = LinkState(own_sysid=255)
    assert link.receive_bytes(hb(sysid=255, autopilot=8), A, 0.0) == []
    assert link.stats.own == 1 and not link.systems


def _check_counts(link: LinkState) -> None:
    s = link.stats
    assert s.messages == s.delivered + s.ignored + s.refused + s.own


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(max_size=300), max_size=20))
def test_fuzz_random_bytes_never_raise_and_counts_add_up(chunks):
    link = LinkState(claimed=[1])
    n_bad = 0
    for i, chunk in enumerate(chunks):
        evs = link.receive_bytes(chunk, A if i % 2 else B, float(i))
        n_bad += sum(isinstance(e, BadPacket) for e in evs)
        link.tick(float(i))
    assert link.stats.bad == n_bad
    assert link.stats.bytes == sum(len(c) for c in chunks)
    _check_counts(link)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["hb", "att", "ack", "junk"]), st.integers(1, 3),
                          st.sampled_from([A, B]), st.binary(max_size=30)), max_size=40))
def test_fuzz_mixed_valid_and_junk_packets(items):
    link = LinkState(claimed=[1, 2])
    n_events = {"bad": 0, "delivered": 0, "ignored": 0}
    for i, (kind, sysid, src, junk) in enumerate(items):
        data = {"hb": hb(sysid), "att": att(sysid), "ack": ack(sysid), "junk": junk}[kind]
        for e in link.receive_bytes(data, src, i * 0.1):
            if isinstance(e, BadPacket):
                n_events["bad"] += 1
            elif isinstance(e, (Heartbeat, Message, CommandAck)):
                n_events["delivered"] += 1
            elif isinstance(e, Ignored):
                n_events["ignored"] += 1
    _check_counts(link)
    assert link.stats.bad == n_events["bad"]
    assert link.stats.delivered == n_events["delivered"]
    assert link.stats.ignored == n_events["ignored"]
    for sysid, system in link.systems.items():  # one source per system id, always
        assert system.source in (A, B)
