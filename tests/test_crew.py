"""The crew (groundstation/crew.py) and the navigator's separation from other drones.

The codec and the board are pure; the link runs two zenoh sessions on loopback with
multicast scouting off; the separation is flown by two navigators in lock-step, each
keeping clear of the other as the other moves (no drone is told what the other will do).
"""

from __future__ import annotations

import asyncio
import json
import math
import socket

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.framing import vec
from groundstation.config import ArenaConfig
from groundstation.crew import CrewBoard, CrewError, CrewLink, CrewState, crew_key, others
from groundstation.navigator import NavigatorConfig, initial_state, navigate
from groundstation.types import CameraGoal, WorldState


def _state(**kw) -> CrewState:
    d = dict(drone="D3", station="hostB-12", body="drone3", position=(1.0, 2.0, 1.5), velocity=(0.5, 0.0, 0.0),
             planned=(1.01, 2.0, 1.5), phase="flying", sent=1700000000.25)
    d.update(kw)
    return CrewState(**d)


finite = st.floats(-50, 50, allow_nan=False)


@given(p=st.tuples(finite, finite, finite), v=st.tuples(finite, finite, finite), planned=st.booleans())
def test_crew_state_round_trip(p, v, planned):
    s = _state(position=p, velocity=v, planned=p if planned else None)
    assert CrewState.from_json(s.to_json()) == s


@pytest.mark.parametrize("payload, reason, says", [
    (b"\xff\x00", "not_json", "not JSON"),
    (b"[1, 2]", "not_object", "object"),
    (json.dumps({**json.loads(_state().to_json()), "position": [1, 2]}).encode(), "bad_field", "'position'"),
    (json.dumps({**json.loads(_state().to_json()), "velocity": [1, "x", 2]}).encode(), "bad_field", "'velocity'"),
    (json.dumps({**json.loads(_state().to_json()), "drone": ""}).encode(), "bad_field", "'drone'"),
    (b'{"drone": "D3", "station": "s", "body": "b", "position": [1, 2, NaN], "velocity": [0, 0, 0], '
     b'"phase": "flying"}', "bad_field", "'position'"),
])
def test_a_bad_crew_payload_says_what_is_wrong(payload, reason, says):
    with pytest.raises(CrewError) as e:
        CrewState.from_json(payload)
    assert e.value.reason == reason and says in str(e.value)


def test_the_board_forgets_a_silent_station_and_keeps_its_bodies_out_of_the_actors():
    board = CrewBoard(timeout_s=0.5)
    board.hear(_state(), 10.0)
    assert set(board.fresh(10.4)) == {"D3"} and board.fresh(10.4)["D3"][0] == pytest.approx(0.4)
    assert board.fresh(10.6) == {}
    assert board.bodies() == {"drone3"}  # silent, still no actor
    assert board.fresh(10.1, exclude={"D3"}) == {}


def test_others_prefers_the_mocap_and_extrapolates_a_state_it_cannot_see():
    crew = {"D3": (0.2, _state()), "D4": (0.1, _state(drone="D4", body="drone4", position=(0.0, 0.0, 1.0),
                                                      velocity=(1.0, 0.0, 0.0)))}
    own = {"D1": ((5.0, 5.0, 1.0), (0.0, 0.0, 0.0)), "D2": ((4.0, 4.0, 1.0), (0.1, 0.0, 0.0))}
    out = others("D1", own, {"drone3": ((1.2, 2.0, 1.5), (0.4, 0.0, 0.0))}, crew)
    assert set(out) == {"D2", "D3", "D4"}
    assert out["D3"] == ((1.2, 2.0, 1.5), (0.5, 0.0, 0.0))  # seen: the mocap's position, the planned velocity
    assert out["D4"][0] == pytest.approx((0.1, 0.0, 1.0))  # unseen: said position + velocity x age


def test_a_silent_stations_drone_the_mocap_still_sees_is_still_a_drone():
    """A station that died leaves its drone in the air until the autopilot's failsafe lands
    it: seen by the mocap, it is kept clear of at its tracked velocity; a drone of
    station.toml never heard but seen is one too; one neither heard nor seen is not."""
    known = {"D3": "drone3", "D5": "drone5", "D6": "drone6"}
    seen = {"drone3": ((1.0, 1.0, 1.5), (0.0, 0.2, 0.0)), "drone5": ((2.0, 0.0, 1.0), (0.0, 0.0, 0.0))}
    out = others("D1", {}, seen, {}, known)
    assert out == {"D3": ((1.0, 1.0, 1.5), (0.0, 0.2, 0.0)), "D5": ((2.0, 0.0, 1.0), (0.0, 0.0, 0.0))}


# --- separation -------------------------------------------------------------


def _goal(p) -> CameraGoal:
    return CameraGoal(0.0, tuple(p), 0.0, 0.0)


@settings(max_examples=25, deadline=None)
@given(offset=st.floats(-0.6, 0.6), height=st.floats(-0.3, 0.3))
def test_two_drones_swapping_places_never_come_closer_than_min_separation(offset, height):
    """Head-on (nearly): each navigator brakes for the other as it moves now; the pair
    slides past or waits, never inside ``min_separation`` (plus rounding)."""
    cfg = NavigatorConfig(min_separation=1.5)
    arena = ArenaConfig((10.0, 8.0, 4.0), 0.3, 0.5)
    a0, b0 = (-3.0, offset, 1.5 + height), (3.0, -offset, 1.5)
    sa, sb = initial_state(a0, (0.0, 0.0, 0.0), 0.0), initial_state(b0, (0.0, 0.0, 0.0), 0.0)
    world = WorldState(0.0, {})
    dt, closest = 0.02, math.inf
    for k in range(1, 1000):
        t = k * dt
        na = navigate(sa, _goal(b0), world, t, cfg, arena, actors=(), drones={"B": (sb.position, sb.velocity)})
        nb = navigate(sb, _goal(a0), world, t, cfg, arena, actors=(), drones={"A": (sa.position, sa.velocity)})
        sa, sb = na.state, nb.state
        closest = min(closest, vec.norm(vec.sub(sa.position, sb.position)))
    assert closest >= cfg.min_separation + cfg.tracking_margin - 1e-3, closest


def test_a_drone_keeps_clear_of_one_that_hovers_on_its_way():
    cfg = NavigatorConfig(min_separation=1.5)
    arena = ArenaConfig((10.0, 8.0, 4.0), 0.3, 0.5)
    s = initial_state((-3.0, 0.05, 1.5), (0.0, 0.0, 0.0), 0.0)
    other = (0.0, 0.0, 1.5)
    world = WorldState(0.0, {})
    closest, warned = math.inf, set()
    for k in range(1, 1500):
        out = navigate(s, _goal((3.0, 0.0, 1.5)), world, k * 0.02, cfg, arena, actors=(),
                       drones={"D2": (other, (0.0, 0.0, 0.0))})
        s = out.state
        warned |= set(out.warnings)
        closest = min(closest, vec.norm(vec.sub(s.position, other)))
    assert closest >= 1.5 + cfg.tracking_margin - 1e-3
    assert not warned


# --- the link, on loopback ----------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_crew_states_cross_zenoh_and_bad_ones_are_counted_and_dropped():
    from groundstation.mocap.zenoh import ZenohConfig, open_session, session_config

    port = _free_port()
    a_cfg = ZenohConfig(listen=(f"tcp/127.0.0.1:{port}",), connect=())
    b_cfg = ZenohConfig(listen=(), connect=(f"tcp/127.0.0.1:{port}",))
    for c in (a_cfg, b_cfg):
        assert json.loads(session_config(c).get_json("scouting/multicast/enabled")) is False

    async def body():
        a, b = open_session(a_cfg), open_session(b_cfg)
        try:
            t = {"now": 5.0}
            board_a, board_b = CrewBoard(), CrewBoard()
            link_a = CrewLink(a, board_a, own={"D1"}, clock=lambda: t["now"])
            link_b = CrewLink(b, board_b, own={"D3"}, clock=lambda: t["now"])
            link_a.start()
            link_b.start()
            await asyncio.sleep(0.5)  # the sessions meet
            for _ in range(40):
                link_b.publish(_state())
                link_a.publish(_state(drone="D1", body="drone1"))
                b.put(crew_key("D7"), b"not json")
                b.put(crew_key("D8"), _state().to_json())  # D3's state on D8's key
                await asyncio.sleep(0.02)
                if board_a.heard and board_b.heard and board_a.rejected["not_json"]:
                    break
            await asyncio.sleep(0.2)
            link_a.close()
            link_b.close()
            return board_a, board_b
        finally:
            a.close()
            b.close()

    board_a, board_b = asyncio.run(asyncio.wait_for(body(), 30))
    assert set(board_a.states) == {"D3"} and board_a.states["D3"][1] == _state()  # not its own D1 echoed
    assert set(board_b.states) == {"D1"}
    assert board_a.rejected["not_json"] >= 1 and board_a.rejected["key_mismatch"] >= 1
