"""The imperative shell around :mod:`drivers.link`: a pymavlink connection, one reader
thread, a writer that never blocks the event loop, and the GCS heartbeat.

Every link form ``mavutil.mavlink_connection`` knows works: ``udpin:HOST:PORT`` (listen;
each system's source address is remembered and replies go to it), ``udpout:HOST:PORT``,
``udp:`` (= udpin), ``tcp:HOST:PORT``, ``tcpin:``, a serial device with ``baud``. mavutil
only opens the port: bytes are read raw, with the source address, and parsed by the
sans-IO :class:`~drivers.link.LinkState` (one parser per source), so bad packets are
counted in one place and two vehicles on one UDP port are kept apart.

Threads: one reader thread blocks in ``select`` (0.1 s) and queues ``(bytes, source,
t)`` for the loop (one ``call_soon_threadsafe`` per batch, not per datagram); the loop
handles at most :data:`READ_BATCH` datagrams per turn and leaves the rest for its next
turn, so a flood of datagrams never starves the control ticks; beyond
:data:`READ_BACKLOG` waiting datagrams the oldest are dropped (counted). Events are
dispatched on the loop.

A udpin link pins each claimed vehicle's source address (:meth:`Transport.pin`): replies,
setpoints and ``conn.last_address`` (where pymavlink's ``mavudp.write`` sends, which its
``recv`` moves to whoever sent last) stay on the vehicle, whoever else sends to the port.
UDP writes are non-blocking ``sendto`` on the loop; TCP and serial writes go through a
writer thread, so a full socket buffer never stalls the loop.

The link recorder (:class:`TlogRecorder`): every frame sent and every frame decoded on the
link, in pymavlink's ``.tlog`` format, so MAVExplorer, QGroundControl and
``mavlogdump.py`` open what went over the link. The loop only appends to a buffer; a
thread writes it to the file every :data:`TLOG_FLUSH_S` (inline on a lock-step loop), and
a failing disk is reported once and ends the recording, never the flight.
"""

from __future__ import annotations

import asyncio
import collections
import errno
import logging
import queue
import select
import socket
import struct
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.clock import monotonic
from groundstation.drivers.errors import ConnectError
from groundstation.drivers.link import (BadPacket, DuplicateSystem, Event, Ignored, LinkState)
from groundstation.drivers.settings import VehicleSettings

log = logging.getLogger("groundstation.drivers.transport")

MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4

Callback = Callable[[Event], None]

#: datagrams (or TCP chunks) handled per turn of the event loop
READ_BATCH = 256
#: datagrams read but not handled yet beyond which the oldest are dropped
READ_BACKLOG = 20000

#: the recorder hands its buffer to the file this often (s), and at close
TLOG_FLUSH_S = 0.5
#: ... or as soon as this much is buffered (bytes)
TLOG_FLUSH_BYTES = 64 * 1024
#: written-but-not-yet-on-disk bytes beyond which the disk is not keeping up: the
#: recording stops (reported) rather than the station's memory growing without end
TLOG_MAX_BACKLOG = 32 * 1024 * 1024


def tlog_stamp_us(wall_s: float) -> int:
    """A .tlog time stamp: microseconds since the Unix epoch, the low two bits cleared.

    Why cleared: pymavlink's reader takes those bits as the link number (``msg._link``;
    MAVProxy writes several links into one file) and mavutil's own writer clears them, so
    the stamp has a 4 us resolution and every frame is on link 0."""
    return int(round(wall_s * 1e6)) & ~3


def tlog_record(wall_s: float, frame: bytes) -> bytes:
    """One .tlog record: the 8-byte big-endian unsigned stamp (:func:`tlog_stamp_us`),
    then the MAVLink frame exactly as sent or received (v1 or v2, signature included)."""
    return struct.pack(">Q", tlog_stamp_us(wall_s)) + bytes(frame)


@dataclass(frozen=True)
class TlogSpec:
    """Where and on what clock a :class:`Transport` records its link.

    ``path``: the .tlog file (appended to; a .tlog is a plain sequence of records, so runs
    written one after another still read as one log). Time: a frame sent or received at
    loop time ``t`` (s, :func:`groundstation.clock.monotonic`) is stamped
    ``wall0 + (t - mono0)`` s since the epoch. The runtime gives its flight log's anchor
    (the header's ``created`` and the loop time of its ``t``), so the stamps and the
    flight log's times map onto each other exactly; None takes the wall and loop time when
    the recording starts. On a lock-step loop, virtual seconds count from ``wall0``.
    ``on_error(message)``: called once, on the loop, when writing fails (default: logged).
    """

    path: Path
    wall0: float | None = None
    mono0: float | None = None
    on_error: Callable[[str], None] | None = None


class TlogRecorder:
    """Appends each frame to a buffer on the loop; the file is written elsewhere.

    ``threaded`` (every real loop): a daemon thread opens the file and writes each buffer
    handed to it, so a slow or stuck disk never delays a tick; the loop hands it over every
    :data:`TLOG_FLUSH_S` (:meth:`flush`) or at :data:`TLOG_FLUSH_BYTES`. Not threaded (a
    lock-step loop, where no time passes while the loop works): written inline at the same
    points. The first I/O error stops the recording and is reported once; frames after it
    are dropped."""

    def __init__(self, spec: TlogSpec, clock: Callable[[], float], *, threaded: bool) -> None:
        self.spec = spec
        self.path = Path(spec.path)
        if spec.wall0 is None or spec.mono0 is None:
            self.wall0, self.mono0 = time.time(), clock()
        else:
            self.wall0, self.mono0 = float(spec.wall0), float(spec.mono0)
        self.threaded = threaded
        self.records = 0  # frames recorded (buffered or written)
        self.written = 0  # bytes on their way to (threaded) or in the file
        self.error: str | None = None
        self.stopped = False
        self._buf = bytearray()
        self._f: Any = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._backlog = 0
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def wall(self, t: float) -> float:
        """The stamp (s since the epoch) of loop time ``t`` (s)."""
        return self.wall0 + (t - self.mono0)

    def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        if self.threaded:
            self._thread = threading.Thread(target=self._write_loop, name=f"tlog {self.path.name}", daemon=True)
            self._thread.start()
        else:
            try:
                self._f = open(self.path, "ab")
            except OSError as exc:
                self._fail(exc)

    def record(self, t: float, frame: bytes) -> None:
        """One frame sent or received at loop time ``t`` (s); called on the loop."""
        if self.stopped:
            return
        self._buf += tlog_record(self.wall(t), frame)
        self.records += 1
        if len(self._buf) >= TLOG_FLUSH_BYTES:
            self.flush()

    def flush(self) -> None:
        """Hand the buffer to the file (threaded: to the writer thread; never waits)."""
        if self.stopped or not self._buf:
            return
        chunk, self._buf = bytes(self._buf), bytearray()
        self.written += len(chunk)
        if not self.threaded:
            self._write(chunk)
            return
        with self._lock:
            self._backlog += len(chunk)
            backlog = self._backlog
        if backlog > TLOG_MAX_BACKLOG:
            self._fail(OSError(errno.ENOSPC, f"the disk does not keep up ({backlog // 2**20} MiB waiting)"))
            return
        self._q.put(chunk)

    async def close(self) -> None:
        """Write what is buffered and close the file (waits for the writer thread, off the loop)."""
        self.flush()
        if self._thread is not None:
            self._q.put(None)
            await asyncio.get_running_loop().run_in_executor(None, self._thread.join, 5.0)
            self._thread = None
        elif self._f is not None:
            self._close_file()
        self.stopped = True

    # -- the file side (writer thread, or inline) -------------------------------

    def _write_loop(self) -> None:
        try:
            self._f = open(self.path, "ab")
        except OSError as exc:
            self._fail(exc)
        while True:
            chunk = self._q.get()
            if chunk is None:
                break
            with self._lock:
                self._backlog -= len(chunk)
            if self._f is not None:
                self._write(chunk)
        self._close_file()

    def _write(self, chunk: bytes) -> None:
        try:
            self._f.write(chunk)
            self._f.flush()
        except (OSError, ValueError) as exc:
            self._fail(exc)

    def _close_file(self) -> None:
        f, self._f = self._f, None
        if f is not None:
            try:
                f.close()
            except OSError as exc:  # the last buffered bytes could not be written
                self._fail(exc)

    def _fail(self, exc: BaseException) -> None:
        """Stop recording (any thread) and report once, on the loop."""
        if self.stopped:
            return
        self.stopped = True
        self._buf = bytearray()
        if not self.threaded or threading.current_thread() is self._thread:  # the file's owner
            f, self._f = self._f, None
            if f is not None:
                try:
                    f.close()
                except OSError:
                    pass
        reason = getattr(exc, "strerror", None) or str(exc)
        message = f"tlog {self.path}: {reason}: recording of the MAVLink link stopped (the flight goes on)"
        if self._loop is None or threading.current_thread() is not self._thread:
            self._report(message)  # on the loop already
            return
        try:
            self._loop.call_soon_threadsafe(self._report, message)
        except RuntimeError:  # the loop is gone: still say it
            log.error(message)

    def _report(self, message: str) -> None:
        if self.error is not None:
            return
        self.error = message
        if self.spec.on_error is None:
            log.error(message)
            return
        try:
            self.spec.on_error(message)
        except Exception:  # noqa: BLE001 - the report's own failure must not stop the link
            log.exception("tlog error report failed")
            log.error(message)


class Transport:
    """One MAVLink link, shared by every :class:`~drivers.vehicle.Vehicle` on it."""

    def __init__(self, url: str, *, baud: int = 115200, settings: VehicleSettings | None = None,
                 clock: Callable[[], float] = monotonic, tlog: TlogSpec | None = None) -> None:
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
        #: held while bytes go out on a TCP socket (the writer, or a send from the caller)
        self._send_lock = threading.Lock()
        self.sent = 0
        self.send_errors = 0
        self.received = 0  # datagrams / chunks handled by the link state
        self.backlog_dropped = 0  # read but dropped unhandled (READ_BACKLOG)
        self._rq: "collections.deque" = collections.deque()
        self._rq_lock = threading.Lock()
        self._drain_scheduled = False
        self.closed = False
        #: the link recorder: ``tlog`` given and vehicle.toml ``link.tlog`` on (else None)
        self.tlog: TlogRecorder | None = None
        self._tlog_spec = tlog if (tlog is not None and self.settings.tlog) else None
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
    async def open(cls, url: str, *, baud: int = 115200, settings: VehicleSettings | None = None,
                   tlog: TlogSpec | None = None) -> "Transport":
        """Open ``url`` and start reading, the GCS heartbeat and the link-loss clock (and
        recording the link to ``tlog``, unless vehicle.toml says ``link.tlog = false``)."""
        transport = cls(url, baud=baud, settings=settings, tlog=tlog)
        transport.start()
        return transport

    # -- life --------------------------------------------------------------

    def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        if self._tlog_spec is not None:
            self.tlog = TlogRecorder(self._tlog_spec, self.clock,
                                     threaded=not getattr(self._loop, "virtual_time", False))
            self.tlog.start()
            self.link.on_frame = self.tlog.record
            self._tasks.append(asyncio.create_task(self._tlog_loop()))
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
        if self.tlog is not None:
            self.link.on_frame = None
            await self.tlog.close()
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
        self.received += 1
        self._dispatch(self.link.receive_bytes(data, source, t, datagram=self.datagram))

    def _enqueue(self, data: bytes, source: Any, t: float) -> None:
        """Reader thread: queue one datagram; wake the loop once per batch."""
        with self._rq_lock:
            self._rq.append((data, source, t))
            if len(self._rq) > READ_BACKLOG:
                self._rq.popleft()
                self.backlog_dropped += 1
            if self._drain_scheduled:
                return
            self._drain_scheduled = True
        self._loop.call_soon_threadsafe(self._drain)

    def _drain(self) -> None:
        """Loop: handle up to READ_BATCH queued datagrams, the rest on the next turn."""
        with self._rq_lock:
            n = min(READ_BATCH, len(self._rq))
            batch = [self._rq.popleft() for _ in range(n)]
            more = bool(self._rq)
            self._drain_scheduled = more
        if more and not self.closed:
            self._loop.call_soon(self._drain)
        for data, source, t in batch:
            self._on_bytes(data, source, t)

    # -- pinning and counters ------------------------------------------------

    def pin(self, sysid: int) -> None:
        """A driver flies ``sysid``: claim it in the link state (its source is pinned
        there) and point pymavlink's own reply address (``mavudp.last_address``) at it,
        so nothing sent on this connection follows another sender."""
        self.link.claim(sysid)
        src = self.link.source_of(sysid)
        if self.is_udp_server and src is not None:
            self.conn.last_address = src

    def counters(self) -> dict[str, Any]:
        """What the link received and dropped, by reason (see LinkStats.dropped)."""
        st = self.link.stats
        dropped = {k: v for k, v in st.dropped.items() if v}
        if self.backlog_dropped:
            dropped["backlog"] = self.backlog_dropped
        return {"received": self.received, "messages": st.messages, "delivered": st.delivered,
                "bad": st.bad, "impostor_sources": st.impostor_sources, "dropped": dropped,
                "dropped_total": sum(dropped.values()), "sent": self.sent, "send_errors": self.send_errors}

    # -- reading on the loop (lock-step) ------------------------------------

    def _read_ready(self) -> None:
        sock = self.conn.port
        for _ in range(READ_BATCH):  # the rest at the loop's next turn (the fd stays readable)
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
                        self._enqueue(data, addr, self.clock())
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
                    self._enqueue(data, self.url, self.clock())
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
                    self._enqueue(bytes(data), self.url, self.clock())
            except RuntimeError:  # the loop is closed: we are shutting down
                return
            except Exception:  # noqa: BLE001
                if self._stop.is_set():
                    return
                log.exception("%s: read failed", self.url)
                self._stop.wait(0.2)

    # -- writing -----------------------------------------------------------

    def encode(self, msg: Any) -> bytes:
        """Pack ``msg`` with our system/component id and the next sequence number (pack()
        alone does not advance it; a receiver, and a .tlog's reader, count lost packets by
        the sequence)."""
        buf = msg.pack(self.codec)
        self.codec.seq = (self.codec.seq + 1) % 256
        return buf

    def send(self, msg: Any, sysid: int | None = None) -> None:
        """Send a pymavlink message to ``sysid`` (its source address on udpin), or to all."""
        self.send_bytes(self.encode(msg), sysid)

    def send_bytes(self, buf: bytes, sysid: int | None = None) -> None:
        """Send one packed frame (or several); recorded to the .tlog when it goes out (a
        UDP server with nobody to send to yet sends, and records, nothing)."""
        if self.closed:
            return
        if self.is_udp:
            dests = self._udp_destinations(sysid)
            if dests and self.tlog is not None:
                self.tlog.record(self.clock(), buf)
            for dest in dests:
                try:
                    self.conn.port.sendto(buf, dest)
                    self.sent += 1
                except OSError:  # full buffer or nobody listening: counted, never blocks
                    self.send_errors += 1
        elif self._inline:
            if self.tlog is not None:
                self.tlog.record(self.clock(), buf)
            try:
                self._send_all(self.conn.port, buf)
                self.sent += 1
            except OSError:
                self.send_errors += 1
        else:
            if self.tlog is not None:  # stamped when queued: the writer sends within moments
                self.tlog.record(self.clock(), buf)
            if self.is_tcp and self._wq.empty() and self._send_lock.acquire(blocking=False):
                # nothing queued and the writer idle: send now, from this thread, what the
                # socket takes without blocking (the writer would get the bytes only when
                # this thread lets go of the GIL: milliseconds in a busy tick); the rest,
                # if any, goes to the writer, still in order
                try:
                    rest = self._send_now(self.conn.port, buf)
                except OSError:
                    self.send_errors += 1
                    return
                finally:
                    self._send_lock.release()
                if rest is None:
                    self.sent += 1
                    return
                buf = rest
            self._wq.put(buf)

    def _udp_destinations(self, sysid: int | None) -> list:
        if self.is_udp_server:
            if sysid is not None:
                src = self.link.source_of(sysid)
                return [src] if src is not None else []
            # to every system a driver flies (their pinned sources), else to every system
            # heard; never to an impostor's address
            claimed = [s.source for i, s in self.link.systems.items() if i in self.link.claimed]
            return list(set(claimed or [s.source for s in self.link.systems.values()]))
        return [self.conn.destination_addr]

    def _write_loop(self) -> None:
        while True:
            buf = self._wq.get()
            if buf is None or self._stop.is_set():
                return
            try:
                if self.is_tcp:
                    with self._send_lock:
                        self._send_all(self.conn.port, buf)
                else:
                    self.conn.write(buf)
                self.sent += 1
            except Exception:  # noqa: BLE001
                self.send_errors += 1

    @staticmethod
    def _send_now(sock: socket.socket, buf: bytes) -> bytes | None:
        """Send what the (non-blocking) socket takes at once; None when all of ``buf``
        went, else the bytes left."""
        view = memoryview(buf)
        while view:
            try:
                n = sock.send(view)
            except (BlockingIOError, InterruptedError):
                return bytes(view)
            view = view[n:]
        return None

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

    async def _tlog_loop(self) -> None:
        while True:
            await asyncio.sleep(TLOG_FLUSH_S)
            self.tlog.flush()

    async def _tick_loop(self) -> None:
        step = min(0.1, self.settings.link_loss_s / 10.0)
        while True:
            await asyncio.sleep(step)
            self._dispatch(self.link.tick(self.clock()))

    @property
    def bad_packets(self) -> int:
        return self.link.stats.bad


__all__ = ["Transport", "BadPacket", "TlogRecorder", "TlogSpec", "tlog_record", "tlog_stamp_us"]
