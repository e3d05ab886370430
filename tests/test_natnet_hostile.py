"""Issue 19: stray and hostile NatNet datagrams never become frames, and every one is counted.

End to end: ``groundstation mocap record --from natnet://127.0.0.1:P`` (a subprocess) records
the NatNet fake (paper-2, 120 Hz) while this process sends 100,000 hostile datagrams at the
recorder's socket, from the fake's own address and port (SO_REUSEPORT: a forger the source
check cannot tell apart, so the value and order checks are what stops them) and from a
foreign port. Then the pure checks one by one (hypothesis where natural).
"""

import asyncio
import math
import os
import random
import socket
import subprocess
import sys
from collections import Counter

import pytest
from hypothesis import given, strategies as st

from groundstation.config import load_config
from groundstation.fakes import natnet_hostile as hostile
from groundstation.fakes.actors import load_scenario
from groundstation.fakes.natnet import NatNetServer
from groundstation.mocap import natnet as nn
from groundstation.mocap.natnet_guard import REASONS, EdgeLimits, FrameOrder, NatNetGate, check_values
from groundstation.mocap.recording import read_recording

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
N_HOSTILE = 100_000
RATE = 12_000  # datagrams/s: below what the recorder absorbs on this machine with the fake beside it
SECONDS = 15.0  # the recorder's --seconds: handshake + 1 s + the flood (~8.5 s) + margin


def _udp_drops(port: int) -> int:
    """The kernel's receive drops for the local UDP port (/proc/net/udp, last column)."""
    with open("/proc/net/udp") as f:
        for line in f.readlines()[1:]:
            cols = line.split()
            if int(cols[1].split(":")[1], 16) == port:
                return int(cols[-1])
    return 0


def test_record_under_100k_hostile_datagrams_holds_exactly_the_fakes_frames(tmp_path):
    out = tmp_path / "take.gsrec"
    arena = load_config().arena

    async def go():
        srv = NatNetServer(load_scenario("paper-2").sources(), rate_hz=120, reuse_port=True, keep_sent=True,
                           client_timeout_s=120)
        async with srv:
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "groundstation", "mocap", "record", "--from",
                f"natnet://127.0.0.1:{srv.command_port}", "--out", str(out), "--seconds", str(SECONDS),
                cwd=ROOT, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
            loop = asyncio.get_running_loop()
            deadline = loop.time() + 15
            while not srv.clients or len(srv.sent) < 120:  # a second of Motive's frames first
                assert loop.time() < deadline, "the recorder never connected"
                await asyncio.sleep(0.02)
            (target,) = srv.clients
            captured = list(srv.sent[:120])  # real frames, older than the live stream from now on
            plan = hostile.plan(N_HOSTILE, captured, seed=19)
            own = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            own.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
            own.bind(("127.0.0.1", srv.command_port))
            foreign = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            foreign.bind(("127.0.0.1", 0))
            try:
                took = await loop.run_in_executor(None, hostile.send, plan, target, own, foreign, RATE)
            finally:
                own.close()
                foreign.close()
            await asyncio.sleep(0.5)
            await srv.pause()  # the fake stops before the recorder does: every frame sent is in the take
            drops = _udp_drops(target[1])
            stdout, stderr = await asyncio.wait_for(proc.communicate(), 30)
            return proc.returncode, stdout.decode(), stderr.decode(), list(srv.sent), plan, took, drops

    rc, stdout, stderr, sent, plan, took, drops = asyncio.run(go())
    assert rc == 0, stderr
    assert took < SECONDS - 3, f"the flood took {took:.1f} s, the recorder stops at {SECONDS} s"
    line = next(ln for ln in stdout.splitlines() if ln.startswith("natnet: "))
    counters = {k: int(v) for k, v in (kv.split("=") for kv in line[len("natnet: "):].split())}
    assert drops == 0, f"the kernel dropped {drops} datagrams (receive buffer full): counts cannot add up"

    # the take holds exactly the fake's frames: same count, same poses, in order
    names = {i + 1: n for i, n in enumerate(load_scenario("paper-2").actors)}  # the fake's ids
    expected = [nn.frame_to_poses(nn.decode(d), names, 0.0).bodies for d in sent]
    take = read_recording(out)
    got = [f.bodies for f in take]
    assert len(got) == len(expected) == counters["accepted"], (len(got), len(expected), counters)
    for i, (g, e) in enumerate(zip(got, expected)):
        assert g.keys() == e.keys(), i
        for name in g:
            assert g[name].position == pytest.approx(e[name].position, abs=1e-9), (i, name)
            assert g[name].orientation == pytest.approx(e[name].orientation, abs=1e-9), (i, name)

    # no non-finite or off-arena pose
    sx, sy, sz = arena.size
    for f in take:
        for p in f.bodies.values():
            assert all(math.isfinite(v) for v in (*p.position, *p.orientation))
            assert abs(p.position[0]) <= sx / 2 + 1 and abs(p.position[1]) <= sy / 2 + 1 and -1 <= p.position[2] <= sz + 1

    # every hostile datagram counted, by reason where the reason is unambiguous
    assert sum(counters[r] for r in REASONS) == N_HOSTILE, counters
    assert counters["overflow"] == 0 and counters["restarts"] == 0
    want = Counter("foreign_source" if not own else hostile.EXPECTED[kind] for kind, own, _ in plan)
    assert counters["foreign_source"] == want["foreign_source"]
    for reason, n in want.items():
        if reason != "any":
            assert counters[reason] >= n, (reason, counters[reason], n)
    assert sum(counters[r] - want.get(r, 0) for r in REASONS) == want["any"]
    print(f"\nhostile {N_HOSTILE} in {took:.1f} s; frames sent {len(sent)}, recorded {len(got)}; {counters}")


# --- the pure checks ----------------------------------------------------------------------

LIMITS = EdgeLimits.from_arena((8.0, 6.0, 3.0), 1.0)


def _frame(pos=(0.0, 1.0, 0.0), q=(1.0, 0.0, 0.0, 0.0), rid=1, number=1, ts=1.0, params=1):
    return nn.FrameOfData(number, (nn.RigidBody(rid, pos, q, 0.0002, params),), timestamp=ts)


def test_check_values_reasons():
    assert check_values(_frame(), {1}, LIMITS) is None
    assert check_values(_frame(pos=(math.nan, 1.0, 0.0)), {1}, LIMITS) == "non_finite"
    assert check_values(_frame(q=(math.inf, 0.0, 0.0, 0.0)), {1}, LIMITS) == "non_finite"
    assert check_values(_frame(ts=math.nan), {1}, LIMITS) == "non_finite"
    assert check_values(_frame(q=(0.5, 0.0, 0.0, 0.0)), {1}, LIMITS) == "bad_quaternion"
    assert check_values(_frame(rid=7), {1}, LIMITS) == "undeclared_body"
    assert check_values(_frame(rid=7), None, LIMITS) is None  # no model yet: ids not checked
    # Motive y is ENU up: 4.5 m up is inside 3 m + 1 m margin? no; 3.9 m is
    assert check_values(_frame(pos=(0.0, 3.9, 0.0)), {1}, LIMITS) is None
    assert check_values(_frame(pos=(0.0, 4.1, 0.0)), {1}, LIMITS) == "off_arena"
    assert check_values(_frame(pos=(0.0, 1.0, -3.9)), {1}, LIMITS) is None  # ENU north = -Motive z
    assert check_values(_frame(pos=(0.0, 1.0, 4.1)), {1}, LIMITS) == "off_arena"
    # an untracked body's pose is not used: only its id matters
    assert check_values(_frame(pos=(math.nan, 0.0, 0.0), params=0), {1}, LIMITS) is None


@given(st.tuples(*[st.floats(-1e6, 1e6)] * 3), st.tuples(*[st.floats(-2, 2)] * 4))
def test_check_values_accepts_only_what_the_tracker_would_want(pos, q):
    reason = check_values(_frame(pos=pos, q=q), {1}, LIMITS)
    e, n, u = pos[0], -pos[2], pos[1]
    inside = -5 <= e <= 5 and -4 <= n <= 4 and -1 <= u <= 4
    unit = abs(math.sqrt(sum(c * c for c in q)) - 1) <= 0.05
    assert (reason is None) == (inside and unit)
    if not unit:
        assert reason == "bad_quaternion"


def test_order_forward_duplicate_stale_wrap_and_restart():
    o = FrameOrder(restart_after_s=2.0)
    assert o.check(10, 1.0, 0.0) is None
    assert o.check(10, 1.0, 0.01) == "duplicate"
    assert o.check(9, 0.99, 0.02) == "stale"
    assert o.check(11, 1.0, 0.03) == "stale"  # number forward, Motive's time not
    assert o.check(11, 1.01, 0.04) is None
    # int32 wrap: 2**31 - 1 then -2**31 is forward
    o = FrameOrder()
    assert o.check(2**31 - 1, 5.0, 0.0) is None
    assert o.check(-(2**31), 5.01, 0.01) is None
    assert o.check(2**31 - 1, 5.0, 0.02) == "stale"
    assert o.check(-(2**31) + 2**25, 5.02, 0.03) == "stale"  # a flipped high bit is no next frame
    # a server restart: back to frame 1 and time 0, accepted only after a silence
    o = FrameOrder(restart_after_s=2.0)
    assert o.check(5000, 40.0, 10.0) is None
    assert o.check(1, 0.01, 11.0) == "stale"  # 1 s later: a replay, not a restart
    assert o.check(2, 0.02, 12.5) is None and o.restarts == 1  # 2.5 s of silence: a restart
    assert o.check(3, 0.03, 12.51) is None


@given(st.lists(st.integers(-(2**31), 2**31 - 1), min_size=1, max_size=50))
def test_order_never_accepts_a_number_twice_in_a_live_stream(numbers):
    o = FrameOrder(restart_after_s=1e9)
    accepted = [n for i, n in enumerate(numbers) if o.check(n, float(i), float(i)) is None]
    assert len(set(accepted)) == len(accepted)


def test_gate_source_unparsable_unexpected_and_counts_add_up():
    g = NatNetGate(nn.NatNetParser((4, 1)), LIMITS)
    g.set_peer("127.0.0.1", 1510)
    g.declare({1})
    server, other = ("127.0.0.1", 1510), ("127.0.0.1", 1511)
    good = nn.encode(_frame(number=5, ts=1.0))
    assert g.feed(good, other, 0.0) is None  # right address, wrong port
    assert g.feed(good, ("10.0.0.9", 1510), 0.0) is None
    assert isinstance(g.feed(good, server, 0.0), nn.FrameOfData)
    assert g.feed(good[:-3], server, 0.0) is None
    assert g.feed(nn.encode(nn.ModelDef(())), server, 0.0) is None  # nobody asked: may not rename bodies
    g.handshake = False
    assert g.feed(nn.encode(nn.KeepAlive()), server, 0.0) is None
    g.expect_model = True
    assert isinstance(g.feed(nn.encode(nn.ModelDef(())), server, 0.0), nn.ModelDef)
    k = g.counters
    assert (k.foreign_source, k.accepted, k.unparsable, k.unexpected, k.messages) == (2, 1, 1, 2, 1)
    assert k.rejected == 5 and "foreign source 2" in k.summary()


def test_every_hostile_kind_is_rejected_by_the_gate_for_its_reason():
    rng = random.Random(3)
    live = [nn.encode(_frame(number=n, ts=n / 120)) for n in range(1, 40)]
    g = NatNetGate(nn.NatNetParser((4, 1)), LIMITS)
    g.set_peer("127.0.0.1", 1510)
    g.declare({1})
    g.handshake = False
    g.feed(nn.encode(_frame(number=100, ts=100 / 120)), ("127.0.0.1", 1510), 0.0)
    for kind in hostile.KINDS:
        for _ in range(300):
            before = g.counters.as_dict()
            assert g.feed(hostile.make(kind, live, rng), ("127.0.0.1", 1510), 0.5) is None, kind
            after = g.counters.as_dict()
            moved = [r for r in REASONS if after[r] != before[r]]
            assert len(moved) == 1, (kind, moved)
            if hostile.EXPECTED[kind] != "any":
                assert moved == [hostile.EXPECTED[kind]], (kind, moved)


# --- where the counters show: status line, UI monitor, flight log --------------------------


def test_counters_in_status_monitor_and_flight_log(tmp_path):
    from types import SimpleNamespace

    from groundstation.flightlog import FlightLog, iter_records
    from groundstation.operator import format_status
    from groundstation.runtime import Runtime
    from groundstation.telemetry import Telemetry
    from groundstation.ui.view import monitor_values

    tel = Telemetry(t=1.0, drone="d1", natnet_rejected={"foreign_source": 3, "stale": 2})
    assert "NatNet rejected foreign_source 3, stale 2" in format_status(tel)
    assert "NatNet" not in format_status(Telemetry(t=1.0, drone="d1"))
    assert monitor_values(tel)["natnet_rejected"] == {"foreign_source": 3, "stale": 2}

    g = NatNetGate(nn.NatNetParser((4, 1)), LIMITS)
    g.set_peer("127.0.0.1", 1510)
    client = SimpleNamespace(counters=g.counters)
    log = FlightLog(tmp_path / "f.jsonl")
    station = SimpleNamespace(flightlog=log, clock=SimpleNamespace(now=lambda: 2.0), natnet=client)
    assert Runtime.natnet_rejected(station) == {}

    async def go():
        task = asyncio.create_task(Runtime._log_natnet(station, client, period_s=0.01))
        await asyncio.sleep(0.05)  # unchanged: logged once
        g.feed(b"x", ("10.0.0.1", 9), 0.0)
        client.counters = g.counters
        await asyncio.sleep(0.05)
        task.cancel()
    asyncio.run(go())
    log.close()
    recs = [r for r in iter_records(tmp_path / "f.jsonl") if r["kind"] == "natnet"]
    assert [r["foreign_source"] for r in recs] == [0, 1]
    assert Runtime.natnet_rejected(station) == {"foreign_source": 1}
