"""The imperative shell around :mod:`drivers.link`: a pymavlink connection, one reader
thread, a writer that never blocks the event loop, and the GCS heartbeat.

Every link form ``mavutil.mavlink_connection`` knows works: ``udpin:HOST:PORT`` (listen;
each system's source address is remembered and replies go to it), ``udpout:HOST:PORT``,
``udp:`` (= udpin), ``tcp:HOST:PORT``, ``tcpin:``, a serial device with ``baud``. mavutil
only opens the port: bytes are read raw, with the source address, and parsed by the
sans-IO :class:`~drivers.link.LinkState` (one parser per source), so bad packets are
counted in one place and two vehicles on one UDP port are kept apart.

Threads: one reader thread blocks in ``select`` (0.1 s) and hands ``(bytes, source,
t)`` to the loop with ``loop.call_soon_threadsafe``; events are dispatched on the loop.
UDP writes are non-blocking ``sendto`` on the loop; TCP and serial writes go through a
writer thread, so a full socket buffer never stalls the loop.
"""

from __future__ import annotations

import asyncio
import errno
import logging
import queue
import select
import socket
import threading
from typing import Any, Callable

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.clock import monotonic
from drivers.errors import ConnectError
from drivers.link import (BadPacket, DuplicateSystem, Event, Ignored, LinkState)
from drivers.settings import VehicleSettings

log = logging.getLogger("drivers.transport")

MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4

Callback = Callable[[Event], None]


class Transport:
    """One MAVLink link, shared by every :class:`~drivers.vehicle.Vehicle` on it."""

    def __init__(self, url: str, *, baud: int = 115200, settings: VehicleSettings | None = None,
                 clock: Callable[[], float] = monotonic) -> None:
        self.url = url
        self.settings = settings or VehicleSettings()
        self.clock = clock
        self.link = LinkState(self.settings.link_loss_s, own_sysid=self.settings.gcs_system_id)
        self.codec = mavlink.MAVLink(None, srcSystem=self.settings.gcs_system_id,
                                     srcComponent=self.settings.gcs_component_id)
        self._subs: dict[int | None, list[Callback]] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop = threading.Event()
        self._tasks: list[asyncio.Task] = []
        self._reader: threading.Thread | None = None
        self._inline = False
        self._writer: threading.Thread | None = None
        self._wq: queue.SimpleQueue = queue.SimpleQueue()
        self.sent = 0
        self.send_errors = 0
        self.closed = False
        try:
            self.conn = mavutil.mavlink_connection(url, baud=baud, source_system=self.settings.gcs_system_id,
                                                   source_component=self.settings.gcs_component_id,
                                                   autoreconnect=False, retries=0)
        except Exception as exc:  # noqa: BLE001 - every way of failing to open is one message
            raise ConnectError(f"cannot open MAVLink link {url!r}: {exc}") from None
        self.is_udp = isinstance(self.conn, mavutil.mavudp)
        self.is_udp_server = self.is_udp and self.conn.udp_server
        self.is_tcp = isinstance(self.conn, mavutil.mavtcp)
        self.datagram = self.is_udp

    @classmethod
    async def open(cls, url: str, *, baud: int = 115200, settings: VehicleSettings | None = None) -> "Transport":
        """Open ``url`` and start reading, the GCS heartbeat and the link-loss clock."""
        transport = cls(url, baud=baud, settings=settings)
        transport.start()
        return transport

    # -- life --------------------------------------------------------------

    def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        if getattr(self._loop, "virtual_time", False) and (self.is_udp or self.is_tcp):
            # Lock-step runs (groundstation/clock.py): read and write on the loop itself, so
            # every byte is handled at a definite virtual time; no threads.
            self._inline = True
            self._loop.add_reader(self.conn.port.fileno(), self._read_ready)
            self._tasks.append(asyncio.create_task(self._heartbeat_loop()))
            self._tasks.append(asyncio.create_task(self._tick_loop()))
            return
        self._reader = threading.Thread(target=self._read_loop, name=f"mavlink-reader {self.url}", daemon=True)
        self._reader.start()
        if not self.is_udp:
            self._writer = threading.Thread(target=self._write_loop, name=f"mavlink-writer {self.url}",
                                            daemon=True)
            self._writer.start()
        self._tasks.append(asyncio.create_task(self._heartbeat_loop()))
        self._tasks.append(asyncio.create_task(self._tick_loop()))

    async def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._stop.set()
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            try:
                await task
            except (asyncio.CancelledError, Exception):  # noqa: BLE001
                pass
        self._wq.put(None)
        loop = asyncio.get_running_loop()
        if self._inline:
            try:
                loop.remove_reader(self.conn.port.fileno())
            except (OSError, ValueError):
                pass
        for thread in (self._reader, self._writer):
            if thread is not None:
                await loop.run_in_executor(None, thread.join, 2.0)
        try:
            self.conn.close()
        except Exception:  # noqa: BLE001
            pass

    # -- subscribers -------------------------------------------------------

    def subscribe(self, sysid: int | None, callback: Callback) -> Callable[[], None]:
        """Call ``callback(event)`` on the loop for ``sysid``'s events (None: every event)."""
        self._subs.setdefault(sysid, []).append(callback)

        def unsubscribe() -> None:
            try:
                self._subs.get(sysid, []).remove(callback)
            except ValueError:
                pass
        return unsubscribe

    def _dispatch(self, events: list[Event]) -> None:
        for event in events:
            sysid = getattr(event, "sysid", None)
            targets = list(self._subs.get(None, ()))
            if sysid is not None and not isinstance(event, Ignored):
                targets += self._subs.get(sysid, ())
            if isinstance(event, DuplicateSystem):
                log.error(event.message)
            for callback in targets:
                try:
                    callback(event)
                except Exception:  # noqa: BLE001 - a subscriber's bug must not stop the link
                    log.exception("subscriber failed on %r", event)

    def _on_bytes(self, data: bytes, source: Any, t: float) -> None:
        self._dispatch(self.link.receive_bytes(data, source, t, datagram=self.datagram))

    # -- reading on the loop (lock-step) ------------------------------------

    def _read_ready(self) -> None:
        sock = self.conn.port
        while True:
            try:
                if self.is_udp:
                    data, source = sock.recvfrom(65535)
                else:
                    data, source = sock.recv(65536), self.url
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                if exc.errno == errno.ECONNREFUSED:
                    return
                raise
            if not data:
                log.warning("%s: connection closed by the peer", self.url)
                self._loop.remove_reader(sock.fileno())
                return
            self._on_bytes(data, source, self.clock())

    # -- reading (thread) --------------------------------------------------

    def _read_loop(self) -> None:
        conn = self.conn
        loop = self._loop
        while not self._stop.is_set():
            try:
                if self.is_udp:
                    ready, _, _ = select.select([conn.port], [], [], 0.1)
                    if not ready:
                        continue
                    while True:
                        try:
                            data, addr = conn.port.recvfrom(65535)
                        except (BlockingIOError, InterruptedError):
                            break
                        except OSError as exc:
                            if exc.errno == errno.ECONNREFUSED:  # udpout to nobody yet
                                break
                            raise
                        loop.call_soon_threadsafe(self._on_bytes, data, addr, self.clock())
                elif self.is_tcp:
                    ready, _, _ = select.select([conn.port], [], [], 0.1)
                    if not ready:
                        continue
                    try:
                        data = conn.port.recv(65536)
                    except (BlockingIOError, InterruptedError):
                        continue
                    if not data:  # the peer closed: heartbeats stop, the link is lost
                        log.warning("%s: connection closed by the peer", self.url)
                        self._stop.wait(0.5)
                        continue
                    loop.call_soon_threadsafe(self._on_bytes, data, self.url, self.clock())
                else:
                    fd = getattr(conn, "fd", None)
                    if fd is not None:
                        ready, _, _ = select.select([fd], [], [], 0.1)
                        if not ready:
                            continue
                    data = conn.recv(4096)
                    if not data:
                        self._stop.wait(0.01)
                        continue
                    if isinstance(data, str):
                        data = data.encode("latin-1")
                    loop.call_soon_threadsafe(self._on_bytes, bytes(data), self.url, self.clock())
            except RuntimeError:  # the loop is closed: we are shutting down
                return
            except Exception:  # noqa: BLE001
                if self._stop.is_set():
                    return
                log.exception("%s: read failed", self.url)
                self._stop.wait(0.2)

    # -- writing -----------------------------------------------------------

    def encode(self, msg: Any) -> bytes:
        """Pack ``msg`` with our system/component id and the next sequence number."""
        return msg.pack(self.codec)

    def send(self, msg: Any, sysid: int | None = None) -> None:
        """Send a pymavlink message to ``sysid`` (its source address on udpin), or to all."""
        self.send_bytes(msg.pack(self.codec), sysid)

    def send_bytes(self, buf: bytes, sysid: int | None = None) -> None:
        if self.closed:
            return
        if self.is_udp:
            for dest in self._udp_destinations(sysid):
                try:
                    self.conn.port.sendto(buf, dest)
                    self.sent += 1
                except OSError:  # full buffer or nobody listening: counted, never blocks
                    self.send_errors += 1
        elif self._inline:
            try:
                self._send_all(self.conn.port, buf)
                self.sent += 1
            except OSError:
                self.send_errors += 1
        else:
            self._wq.put(buf)

    def _udp_destinations(self, sysid: int | None) -> list:
        if self.is_udp_server:
            if sysid is not None:
                src = self.link.source_of(sysid)
                return [src] if src is not None else []
            return list({s.source for s in self.link.systems.values()})
        return [self.conn.destination_addr]

    def _write_loop(self) -> None:
        while True:
            buf = self._wq.get()
            if buf is None or self._stop.is_set():
                return
            try:
                if self.is_tcp:
                    self._send_all(self.conn.port, buf)
                else:
                    self.conn.write(buf)
                self.sent += 1
            except Exception:  # noqa: BLE001
                self.send_errors += 1

    def _send_all(self, sock: socket.socket, buf: bytes) -> None:
        view = memoryview(buf)
        while view and not self._stop.is_set():
            try:
                n = sock.send(view)
                view = view[n:]
            except (BlockingIOError, InterruptedError):
                select.select([], [sock], [], 0.5)

    # -- periodic ------------------------------------------------------------

    def heartbeat_message(self) -> Any:
        return mavlink.MAVLink_heartbeat_message(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE, 3)

    async def _heartbeat_loop(self) -> None:
        period = 1.0 / self.settings.heartbeat_hz
        while True:
            self.send(self.heartbeat_message())
            await asyncio.sleep(period)

    async def _tick_loop(self) -> None:
        step = min(0.1, self.settings.link_loss_s / 10.0)
        while True:
            await asyncio.sleep(step)
            self._dispatch(self.link.tick(self.clock()))

    @property
    def bad_packets(self) -> int:
        return self.link.stats.bad


__all__ = ["Transport", "BadPacket"]
