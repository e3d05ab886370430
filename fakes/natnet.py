"""A NatNet server that streams a world with real packets (:mod:`mocap.natnet`'s encoder).

It answers NAT_CONNECT (SERVERINFO), NAT_REQUEST_MODELDEF (rigid body descriptions),
NAT_REQUEST ``Bitstream,M.m``, NAT_KEEPALIVE, NAT_DISCONNECT; streams NAT_FRAMEOFDATA at
``rate_hz`` to every unicast client (to the address their NAT_CONNECT came from) and, when
``multicast_group`` is set, to (group, data_port). Poses come from callables
(``f(t) -> Pose`` with t = s since start, or ``f() -> Pose``) in world ENU and go out in
Motive's Y-up frame through :mod:`groundstation.frames`. Occlusion and drops on demand.
The high-resolution clock is ``time.monotonic_ns`` (1e9 ticks/s), so a client on the same
host can measure transit latency as ``monotonic_ns() - stamp_transmit``.
"""

from __future__ import annotations

import asyncio
import random
import socket
from typing import Callable, Mapping

from groundstation.clock import monotonic
from groundstation.frames import enu_q_to_motive, enu_to_motive
from groundstation.types import Pose
from groundstation.mocap import natnet as nn

CLOCK_HZ = 1_000_000_000


class _Proto(asyncio.DatagramProtocol):
    def __init__(self, server: "NatNetServer"):
        self.server = server

    def datagram_received(self, data: bytes, addr) -> None:
        self.server._on_command(data, addr)

    def error_received(self, exc: Exception) -> None:
        pass


class NatNetServer:
    """A fake Motive. ``bodies``: name -> pose source; ids are 1, 2, ... in that order."""

    def __init__(self, bodies: Mapping[str, Callable[..., Pose]], rate_hz: float = 120.0,
                 version: tuple[int, int] = (4, 1), host: str = "127.0.0.1", command_port: int = 0,
                 data_port: int = 0, multicast_group: str | None = None, *, drop_probability: float = 0.0,
                 seed: int = 0, ids: Mapping[str, int] | None = None, client_timeout_s: float = 10.0,
                 app_name: str = "Motive (groundstation fake)", exposure_latency_s: float = 0.004,
                 multicast_ttl: int = 1, time_scale: float = 1.0, reuse_port: bool = False,
                 keep_sent: bool = False):
        """``reuse_port``: bind the command socket with SO_REUSEPORT, so that a test's second
        socket can send from this very address and port (a forger the source check cannot
        tell apart). ``keep_sent``: keep every frame datagram sent in :attr:`sent` (bytes),
        so a test can compare a recording with exactly what left the server."""
        self.version = nn.check_version(version)
        self.rate_hz = float(rate_hz)
        self.host, self._command_port, self._data_port = host, command_port, data_port
        self.multicast_group = multicast_group
        self.sources = {name: (fn, nn.accepts_time(fn)) for name, fn in bodies.items()}
        self.ids = dict(ids) if ids else {name: i + 1 for i, name in enumerate(bodies)}
        self.drop_probability = drop_probability
        self._rng = random.Random(seed)
        self.client_timeout_s = client_timeout_s
        self.app_name = app_name
        self.exposure_latency_s = exposure_latency_s
        self.multicast_ttl = multicast_ttl
        self.parser = nn.NatNetParser(self.version)
        self.clients: dict[tuple, float] = {}  # address -> last heard (monotonic s)
        self.frame_number = 0
        self.sent_frames = 0
        self.dropped_frames = 0
        self._occluded: set[str] = set()
        self._drop_next = 0
        self._cmd: asyncio.DatagramTransport | None = None
        self._data_sock: socket.socket | None = None
        self._task: asyncio.Task | None = None
        self._t0 = 0.0
        self.time_scale = float(time_scale)  # scene seconds per wall second (sim --speed)
        self.reuse_port = reuse_port
        self.sent: list[bytes] | None = [] if keep_sent else None

    # -- controls -----------------------------------------------------------------
    def occlude(self, name: str, occluded: bool = True) -> None:
        """Flag a body untracked (tracking-valid bit clear) until called with False."""
        if name not in self.sources:
            raise KeyError(f"no body {name!r}")
        (self._occluded.add if occluded else self._occluded.discard)(name)

    def drop_frames(self, n: int) -> None:
        """Skip sending the next n frames (their frame numbers are used up, as on a lossy link)."""
        self._drop_next += int(n)

    @property
    def command_port(self) -> int:
        return self._command_port

    @property
    def data_port(self) -> int:
        return self._data_port

    # -- packets --------------------------------------------------------------------
    def model(self) -> nn.ModelDef:
        return nn.ModelDef(tuple(nn.RigidBodyDescription(name, rid) for name, rid in self.ids.items()))

    def server_info(self) -> nn.ServerInfo:
        return nn.ServerInfo(self.app_name, (3, 1, 0, 0), (*self.version, 0, 0), CLOCK_HZ, self._data_port,
                             self.multicast_group is not None, self.multicast_group or nn.DEFAULT_MULTICAST_GROUP)

    def frame(self, t: float, now_ns: int | None = None) -> nn.FrameOfData:
        """The frame at t (s since start): every body, Motive frame, occluded ones flagged."""
        rbs = []
        for name, (fn, with_t) in self.sources.items():
            pose = fn(t) if with_t else fn()
            occluded = name in self._occluded
            rbs.append(nn.RigidBody(self.ids[name], enu_to_motive(pose.position), enu_q_to_motive(pose.orientation),
                                    0.0 if occluded else 0.0002, 0 if occluded else 1))
        now = int(monotonic() * 1e9) if now_ns is None else now_ns
        self.frame_number += 1
        return nn.FrameOfData(self.frame_number, tuple(rbs), timestamp=t,
                              stamp_mid_exposure=now - int(self.exposure_latency_s * CLOCK_HZ),
                              stamp_data_received=now - int(0.001 * CLOCK_HZ), stamp_transmit=now)

    def scene_time(self) -> float:
        """Seconds of the scene since start: wall seconds times ``time_scale``."""
        return (monotonic() - self._t0) * self.time_scale

    def _reply(self, msg: nn.Message, addr) -> None:
        if self._cmd is not None:
            self._cmd.sendto(nn.encode(msg, self.version), addr)

    def _on_command(self, data: bytes, addr) -> None:
        msg = self.parser.feed(data)
        now = monotonic()
        if msg is None:
            return
        if isinstance(msg, nn.Connect):
            self.clients[addr] = now
            self._reply(self.server_info(), addr)
        elif isinstance(msg, nn.KeepAlive):
            if addr in self.clients:
                self.clients[addr] = now
        elif isinstance(msg, nn.RequestModelDef):
            self._reply(self.model(), addr)
        elif isinstance(msg, nn.RequestFrame):
            self._reply(self.frame(self.scene_time()), addr)
        elif isinstance(msg, nn.Disconnect):
            self.clients.pop(addr, None)
        elif isinstance(msg, nn.Request):
            cmd = msg.command.strip()
            if cmd.lower().startswith("bitstream"):
                parts = cmd.split(",", 1)
                if len(parts) == 1:
                    self._reply(nn.Response(f"Bitstream,{self.version[0]}.{self.version[1]}"), addr)
                    return
                try:
                    self.version = nn.parse_version(parts[1])
                    self.parser.set_version(self.version)
                    self._reply(nn.Response(0), addr)
                except nn.NatNetVersionError:
                    self._reply(nn.Response(1), addr)
            else:
                self._reply(nn.UnrecognizedRequest(), addr)
        else:
            self._reply(nn.UnrecognizedRequest(), addr)

    # -- lifecycle --------------------------------------------------------------------
    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        self._cmd, _ = await loop.create_datagram_endpoint(lambda: _Proto(self), local_addr=(self.host,
                                                           self._command_port), family=socket.AF_INET,
                                                           reuse_port=self.reuse_port or None)
        self._command_port = self._cmd.get_extra_info("sockname")[1]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        if self.multicast_group is not None:
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(self.host))
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, self.multicast_ttl)
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            if self._data_port == 0:
                raise ValueError("multicast needs a fixed data_port (clients bind it)")
            sock.bind((self.host, 0))
        else:
            sock.bind((self.host, self._data_port))
            self._data_port = sock.getsockname()[1]
        sock.setblocking(False)
        self._data_sock = sock
        self._t0 = monotonic()
        self._task = asyncio.create_task(self._stream())

    async def _stream(self) -> None:
        period = 1.0 / self.rate_hz
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        while True:
            next_t += period
            self.step(self.scene_time())
            delay = next_t - loop.time()
            if delay < -period:  # fell behind: do not burst to catch up
                next_t = loop.time()
                delay = 0.0
            await asyncio.sleep(max(0.0, delay))

    def step(self, t: float) -> None:
        """Build and send one frame at t (s since start), honouring drops; expire clients."""
        frame = self.frame(t)
        if self._drop_next > 0:
            self._drop_next -= 1
            self.dropped_frames += 1
            return
        if self.drop_probability and self._rng.random() < self.drop_probability:
            self.dropped_frames += 1
            return
        now = monotonic()
        for addr, heard in list(self.clients.items()):
            if now - heard > self.client_timeout_s:
                del self.clients[addr]
        stamped = nn.FrameOfData(**{**frame.__dict__, "stamp_transmit": int(monotonic() * 1e9)})
        data = nn.encode(stamped, self.version)
        if self._cmd is not None and self.multicast_group is None:  # Motive streams one way or the other
            for addr in self.clients:
                self._cmd.sendto(data, addr)
            if self.sent is not None and self.clients:
                self.sent.append(data)
        if self.multicast_group is not None and self._data_sock is not None:
            try:
                self._data_sock.sendto(data, (self.multicast_group, self._data_port))
            except (BlockingIOError, OSError):
                pass
        self.sent_frames += 1

    async def pause(self) -> None:
        """Stop streaming frames (the command socket still answers)."""
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except asyncio.CancelledError:
                pass
            self._task = None

    async def stop(self) -> None:
        await self.pause()
        if self._cmd is not None:
            self._cmd.close()
            self._cmd = None
        if self._data_sock is not None:
            self._data_sock.close()
            self._data_sock = None

    async def __aenter__(self) -> "NatNetServer":
        await self.start()
        return self

    async def __aexit__(self, *exc) -> None:
        await self.stop()
