"""The MAVLink link state, sans-IO (in the manner of h11): bytes or messages in, events out.

No socket and no clock: every call takes the source address and the time ``t`` (s,
monotonic) it describes, so the whole link logic can be fuzzed and replayed alone.

What it decides:

* which bytes are MAVLink (one parser per source address, so one sender's garbage never
  corrupts another's packets; a datagram's left-over bytes are a truncated packet);
* which systems are heard (HEARTBEAT from an autopilot) and which are *claimed* by a
  driver: messages of unclaimed systems are counted and ignored (their heartbeats are
  still reported, so a driver can choose a system);
* that one system id lives at one source address: the same sysid from a second address
  is refused (:class:`DuplicateSystem`, once per new address) while the first is alive;
  once a driver has claimed the system its address is *pinned*: no datagram from
  elsewhere ever moves it, not even after a link loss (pymavlink's udpin follows the
  last sender, so one spoofed HEARTBEAT would otherwise take a flying drone's setpoints
  away). A pinned system's impostors are only counted and reported; the driver goes on;
* a UDP datagram that does not start with a MAVLink start byte is garbage as a whole
  (one bad packet, never parsed byte by byte: a flood of random datagrams must cost
  little, and an autopilot's datagrams always start with a packet);
* link loss: no heartbeat for ``link_loss_s`` (default 3 s) gives :class:`LinkLost`,
  the next heartbeat :class:`LinkBack`.

Counts add up: every decoded message is exactly one of delivered, ignored, refused or
own (our own system id echoed back); every undecodable chunk is one bad packet. What
was dropped is also counted by reason (:data:`DROP_REASONS`, ``LinkStats.dropped``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Hashable, Iterable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

Source = Hashable  # e.g. ("127.0.0.1", 14550), or a serial device name

MAV_AUTOPILOT_INVALID = 8
MAV_TYPE_GCS = 6
MAV_MODE_FLAG_SAFETY_ARMED = 128
AUTOPILOT_NAMES = {3: "ardupilot", 12: "px4"}
#: why bytes or messages were dropped (the keys of ``LinkStats.dropped``)
DROP_REASONS = ("impostor source", "foreign sysid", "bad CRC", "garbage", "truncated", "bad signature",
                "unknown message", "malformed")
#: parsers kept for stream sources; datagram sources share one (each datagram is whole, so
#: no state carries over; a flood from many ports must not grow the station's memory)
_DATAGRAM = object()


def bad_reason(text: str) -> str:
    """The :data:`DROP_REASONS` key of one of pymavlink's BAD_DATA reasons."""
    low = text.lower()
    if "crc" in low:
        return "bad CRC"
    if "prefix" in low or "garbage" in low:
        return "garbage"
    if "truncated" in low:
        return "truncated"
    if "signature" in low:
        return "bad signature"
    if "unknown" in low:
        return "unknown message"
    return "malformed"


# --- events -------------------------------------------------------------------


@dataclass(frozen=True)
class Heartbeat:
    """A HEARTBEAT from (sysid, compid) at ``source``; ``claimed`` if a driver owns sysid."""

    t: float
    sysid: int
    compid: int
    source: Source
    autopilot: int
    type: int
    base_mode: int
    custom_mode: int
    system_status: int
    claimed: bool

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def is_autopilot(self) -> bool:
        return self.autopilot != MAV_AUTOPILOT_INVALID and self.type != MAV_TYPE_GCS


@dataclass(frozen=True)
class CommandAck:
    """A COMMAND_ACK for ``command`` (MAV_CMD) with ``result`` (MAV_RESULT)."""

    t: float
    sysid: int
    compid: int
    command: int
    result: int
    progress: int = 0


@dataclass(frozen=True)
class Message:
    """Any other message of a claimed system (the pymavlink object in ``msg``)."""

    t: float
    sysid: int
    compid: int
    msg: Any


@dataclass(frozen=True)
class LinkLost:
    """No heartbeat from ``sysid`` for ``silence`` s (>= the link-loss timeout)."""

    t: float
    sysid: int
    silence: float


@dataclass(frozen=True)
class LinkBack:
    """A heartbeat from ``sysid`` again after a :class:`LinkLost`."""

    t: float
    sysid: int
    silence: float


@dataclass(frozen=True)
class BadPacket:
    """Bytes from ``source`` that are not a valid MAVLink packet (counted, dropped)."""

    t: float
    source: Source
    reason: str
    size: int


@dataclass(frozen=True)
class Ignored:
    """A message from a system no driver has claimed (counted, dropped)."""

    t: float
    sysid: int
    source: Source
    type: str


@dataclass(frozen=True)
class DuplicateSystem:
    """``sysid`` heard from ``source`` while it already lives at ``known_source``: refused.

    ``pinned``: a driver already flies ``sysid`` at ``known_source``; the messages from
    ``source`` are an impostor's (or a misconfigured second vehicle's), counted and dropped,
    and the driver carries on. Not pinned (before a driver claimed the system): two sources
    claim one id and nobody can tell which is the vehicle, so connecting is refused."""

    t: float
    sysid: int
    source: Source
    known_source: Source
    pinned: bool = False

    @property
    def message(self) -> str:
        if self.pinned:
            return (f"system id {self.sysid} heard from {_fmt(self.source)} while the vehicle is pinned at "
                    f"{_fmt(self.known_source)}: an impostor or a second vehicle with the same system id; "
                    f"its messages are counted and dropped, the link stays on {_fmt(self.known_source)}")
        return (f"system id {self.sysid} heard from {_fmt(self.source)} while it already "
                f"talks from {_fmt(self.known_source)}: two vehicles share one system id; "
                f"messages from {_fmt(self.source)} are refused (give each vehicle its own "
                f"SYSID_THISMAV / MAV_SYS_ID)")


Event = Heartbeat | CommandAck | Message | LinkLost | LinkBack | BadPacket | Ignored | DuplicateSystem


def _fmt(source: Source) -> str:
    if isinstance(source, tuple) and len(source) == 2:
        return f"{source[0]}:{source[1]}"
    return str(source)


# --- state --------------------------------------------------------------------


@dataclass
class LinkStats:
    """Counters; ``messages == delivered + ignored + refused + own`` always."""

    bytes: int = 0
    messages: int = 0
    delivered: int = 0
    ignored: int = 0
    refused: int = 0
    own: int = 0
    bad: int = 0
    by_type: dict[str, int] = field(default_factory=dict)
    #: what was dropped, by reason (:data:`DROP_REASONS`): impostor source == refused,
    #: foreign sysid == ignored + heartbeats of unclaimed systems; the rest sum to ``bad``
    dropped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DROP_REASONS, 0))
    #: distinct second sources heard for a pinned system id
    impostor_sources: int = 0


@dataclass
class _System:
    source: Source
    last_heartbeat: float | None = None
    lost: bool = False
    autopilot: int = 0
    refused_sources: set = field(default_factory=set)


class LinkState:
    """The link's state machine. Feed it; it returns events in arrival order."""

    def __init__(self, link_loss_s: float = 3.0, own_sysid: int = 255,
                 claimed: Iterable[int] = ()) -> None:
        if not link_loss_s > 0:
            raise ValueError(f"link_loss_s must be positive, got {link_loss_s!r}")
        self.link_loss_s = float(link_loss_s)
        self.own_sysid = own_sysid
        self.claimed: set[int] = set(claimed)
        self.systems: dict[int, _System] = {}
        self.stats = LinkStats()
        self._parsers: dict[Source, mavlink.MAVLink] = {}
        #: ``on_frame(t, frame)`` for every decoded frame of :meth:`receive_bytes`, its
        #: bytes as received (whatever the system, claimed or not), before its events: a
        #: link recorder's hook (drivers.transport.TlogRecorder). Bad data is not a frame.
        self.on_frame: Callable[[float, bytes], None] | None = None

    # -- claiming ----------------------------------------------------------

    def claim(self, sysid: int) -> None:
        """A driver owns ``sysid``: its messages are delivered from now on, and the source
        it talks from now is pinned (see the module docstring)."""
        self.claimed.add(sysid)

    def is_pinned(self, sysid: int) -> bool:
        """``sysid`` is claimed and its source known: no other source can take it over."""
        return sysid in self.claimed and sysid in self.systems

    def release(self, sysid: int) -> None:
        self.claimed.discard(sysid)

    def source_of(self, sysid: int) -> Source | None:
        """Where ``sysid`` talks from (replies to it go there)."""
        system = self.systems.get(sysid)
        return system.source if system else None

    # -- input -------------------------------------------------------------

    def _parser(self, source: Source) -> mavlink.MAVLink:
        parser = self._parsers.get(source)
        if parser is None and len(self._parsers) >= 64:
            self._parsers.pop(next(iter(self._parsers)))  # the oldest stream source
        if parser is None:
            parser = mavlink.MAVLink(None, srcSystem=self.own_sysid)
            parser.robust_parsing = True
            self._parsers[source] = parser
        return parser

    def receive_bytes(self, data: bytes, source: Source, t: float, datagram: bool = True) -> list[Event]:
        """Bytes from ``source`` at ``t``. ``datagram`` True (UDP): ``data`` is whole, so a
        packet cut at its end is a truncated packet; False (TCP, serial): a stream, the
        rest waits for more bytes."""
        self.stats.bytes += len(data)
        events: list[Event] = []
        if datagram:
            if not data:
                return events
            if data[0] not in (mavlink.PROTOCOL_MARKER_V1, mavlink.PROTOCOL_MARKER_V2):
                return [self._bad(source, t, "garbage: a datagram not starting with a MAVLink start byte",
                                  len(data))]
            parser = self._parser(_DATAGRAM)
        else:
            parser = self._parser(source)
        try:
            msgs = parser.parse_buffer(bytes(data)) or []
        except Exception as exc:  # robust parsing should not raise; never let it escape
            msgs = []
            events.append(self._bad(source, t, f"parser error: {exc}", len(data)))
            self._reset(parser)
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                reason = getattr(msg, "reason", "bad data")
                events.append(self._bad(source, t, str(reason), len(getattr(msg, "data", b""))))
            else:
                if self.on_frame is not None:
                    self.on_frame(t, bytes(msg.get_msgbuf()))
                events.extend(self.receive_message(msg, source, t))
        if datagram and parser.buf_len() > 0:
            events.append(self._bad(source, t, "truncated packet", parser.buf_len()))
            self._reset(parser)
        return events

    @staticmethod
    def _reset(parser: mavlink.MAVLink) -> None:
        parser.buf = bytearray()
        parser.buf_index = 0
        parser.expected_length = mavlink.HEADER_LEN_V1 + 2
        parser.have_prefix_error = False

    def _bad(self, source: Source, t: float, reason: str, size: int) -> BadPacket:
        self.stats.bad += 1
        key = bad_reason(reason)
        self.stats.dropped[key] = self.stats.dropped.get(key, 0) + 1
        return BadPacket(t, source, reason, size)

    def _ignored(self, t: float, sysid: int, source: Source, mtype: str) -> Ignored:
        self.stats.ignored += 1
        self.stats.dropped["foreign sysid"] += 1
        return Ignored(t, sysid, source, mtype)

    def receive_message(self, msg: Any, source: Source, t: float) -> list[Event]:
        """One decoded pymavlink message from ``source`` at ``t``."""
        st = self.stats
        st.messages += 1
        mtype = msg.get_type()
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if sysid == self.own_sysid:
            st.own += 1
            return []
        events: list[Event] = []
        system = self.systems.get(sysid)
        is_hb = mtype == "HEARTBEAT"
        autopilot_hb = is_hb and msg.autopilot != MAV_AUTOPILOT_INVALID and msg.type != MAV_TYPE_GCS
        if system is not None and system.source != source:
            pinned = sysid in self.claimed
            if autopilot_hb and system.lost and not pinned:
                # an unclaimed system came back from elsewhere (a reboot, a new port): follow
                # it. A claimed one never moves: its driver reconnects to re-pin it.
                system.source = source
                system.refused_sources.discard(source)
            else:
                st.refused += 1
                st.dropped["impostor source"] += 1
                if source not in system.refused_sources:
                    system.refused_sources.add(source)
                    if pinned:
                        st.impostor_sources += 1
                    events.append(DuplicateSystem(t, sysid, source, system.source, pinned))
                return events
        if system is None:
            if not autopilot_hb:
                # a system we know nothing of yet: remember where it is only once it beats
                if sysid in self.claimed:
                    self.systems[sysid] = system = _System(source)
                else:
                    events.append(self._ignored(t, sysid, source, mtype))
                    return events
            else:
                self.systems[sysid] = system = _System(source)
        claimed = sysid in self.claimed
        st.by_type[mtype] = st.by_type.get(mtype, 0) + 1
        if autopilot_hb:
            system.autopilot = msg.autopilot
            if system.lost:
                events.append(LinkBack(t, sysid, t - (system.last_heartbeat or t)))
                system.lost = False
            system.last_heartbeat = t
        if is_hb:
            st.delivered += 1
            if not claimed:  # reported (a driver may choose it) but nobody flies it: dropped
                st.dropped["foreign sysid"] += 1
            events.append(Heartbeat(t, sysid, compid, source, msg.autopilot, msg.type, msg.base_mode,
                                    msg.custom_mode, msg.system_status, claimed))
            return events
        if not claimed:
            events.append(self._ignored(t, sysid, source, mtype))
            return events
        st.delivered += 1
        if mtype == "COMMAND_ACK":
            events.append(CommandAck(t, sysid, compid, msg.command, msg.result,
                                     getattr(msg, "progress", 0) or 0))
        else:
            events.append(Message(t, sysid, compid, msg))
        return events

    def tick(self, t: float) -> list[Event]:
        """The time is now ``t``: report systems whose heartbeats stopped."""
        events: list[Event] = []
        for sysid, system in self.systems.items():
            if system.last_heartbeat is None or system.lost:
                continue
            silence = t - system.last_heartbeat
            if silence > self.link_loss_s:
                system.lost = True
                events.append(LinkLost(t, sysid, silence))
        return events

    def is_lost(self, sysid: int) -> bool:
        system = self.systems.get(sysid)
        return system is None or system.lost or system.last_heartbeat is None
