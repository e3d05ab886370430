"""The hardware-in-the-loop bench check, props off: ``groundstation bench --vehicle URL``.

Reports the autopilot, firmware and vehicle type; checks the parameters that matter for
mocap attitude flight and says which are wrong and why; measures the link round trip
(PARAM_REQUEST_READ -> PARAM_VALUE, median and p99) and each telemetry message's rate;
with ``--arm`` and the word ``arm`` typed on stdin, arms, streams a short attitude
sequence, checks the ATTITUDE_TARGET echo, and disarms.

Exit status: 0 all good, 1 a check failed, 2 the vehicle could not be reached or used.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import statistics
import sys
import time
from typing import IO

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation import frames
from groundstation.config import ConfigError
from groundstation.types import AttitudeCommand

from groundstation.drivers import ardupilot, px4
from groundstation.drivers.errors import DriverError, ParamError
from groundstation.drivers.vehicle import Vehicle

EXIT_OK, EXIT_FAILED, EXIT_ERROR = 0, 1, 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The bench's options (the CLI adds them to its ``bench`` sub-command)."""
    parser.add_argument("--vehicle", required=True, metavar="URL",
                        help="MAVLink link: udpin:127.0.0.1:14550, tcp:127.0.0.1:5760, /dev/ttyACM0 ...")
    parser.add_argument("--baud", type=int, default=115200, help="serial baud rate")
    parser.add_argument("--system-id", type=int, default=None, help="vehicle system id (default: first heard)")
    parser.add_argument("--dialect", choices=("ardupilot", "px4"), default=None, help="force the dialect")
    parser.add_argument("--config", default=None, metavar="DIR", help="folder with a vehicle.toml")
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for a heartbeat")
    parser.add_argument("--samples", type=int, default=50, help="round trips for the latency")
    parser.add_argument("--duration", type=float, default=2.0, help="seconds of telemetry for the rates")
    parser.add_argument("--arm", action="store_true",
                        help="arm and stream an attitude sequence (asks to type 'arm'; PROPS OFF)")


def firmware_version(msg) -> str:
    """AUTOPILOT_VERSION.flight_sw_version as ``major.minor.patch (type)``."""
    v = int(msg.flight_sw_version)
    kind = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: "official"}.get(v & 0xFF, str(v & 0xFF))
    return f"{v >> 24 & 0xFF}.{v >> 16 & 0xFF}.{v >> 8 & 0xFF} ({kind})"


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    k = min(len(ordered) - 1, max(0, math.ceil(q * len(ordered)) - 1))
    return ordered[k]


async def check_params(vehicle: Vehicle, out: IO[str]) -> int:
    """Read each parameter that matters; print ok / WRONG / missing with the reason."""
    is_ap = isinstance(vehicle.dialect, ardupilot.ArduPilotDialect)
    checks = ardupilot.CHECKS if is_ap else px4.CHECKS
    wrong = 0
    for name, (good, why) in checks.items():
        try:
            value = await vehicle.get_param(name)
        except ParamError:
            if not is_ap and name == "EKF2_EV_CTRL":
                try:  # older PX4: EKF2_AID_MASK bit 3 = vision position, bit 4 = vision yaw
                    mask = int(await vehicle.get_param("EKF2_AID_MASK"))
                    ok = bool(mask & 8)
                    wrong += not ok
                    print(f"  EKF2_AID_MASK = {mask}: {'ok' if ok else 'WRONG'} - bit 3 (8) fuses vision "
                          f"position, bit 4 (16) vision yaw", file=out)
                    continue
                except ParamError:
                    pass
            print(f"  {name}: not found - {why}", file=out)
            continue
        ok = bool(good(value))
        if is_ap and name == "GUID_TIMEOUT" and ok:
            period = 1.0 / vehicle.settings.stream_rate_hz
            ok = value > 2 * period
        wrong += not ok
        print(f"  {name} = {value:g}: {'ok' if ok else 'WRONG'} - {why}", file=out)
    return wrong


async def latency(vehicle: Vehicle, samples: int) -> tuple[float, float]:
    """PARAM_REQUEST_READ -> PARAM_VALUE round trips: (median, p99) in ms."""
    name = "GUID_TIMEOUT" if isinstance(vehicle.dialect, ardupilot.ArduPilotDialect) else "COM_OF_LOSS_T"
    times = []
    for _ in range(max(1, samples)):
        t0 = time.perf_counter()
        await vehicle.get_param(name)
        times.append((time.perf_counter() - t0) * 1000.0)
    return statistics.median(times), _pct(times, 0.99)


async def telemetry_rates(vehicle: Vehicle, duration: float) -> dict[str, float]:
    """Messages per second of each type heard from the vehicle over ``duration`` s."""
    before = dict(vehicle.rates)
    await asyncio.sleep(duration)
    return {k: (n - before.get(k, 0)) / duration for k, n in sorted(vehicle.rates.items())
            if n - before.get(k, 0) > 0}


async def attitude_sequence(vehicle: Vehicle, out: IO[str]) -> int:
    """Arm, stream level / roll 5 deg / pitch -5 deg / level, check the echo, disarm."""
    is_ap = isinstance(vehicle.dialect, ardupilot.ArduPilotDialect)
    rate = 20.0  # props-off bench: a slow, tolerant stream (a loaded PC stalls > 50 ms)
    period = 1.0 / rate
    steps = [(0.0, 0.0), (math.radians(5.0), 0.0), (0.0, math.radians(-5.0)), (0.0, 0.0)]
    bad = 0
    clock = vehicle._clock
    if is_ap:
        await vehicle.set_mode(vehicle.dialect.attitude_mode)
        await vehicle.arm()
    async with vehicle.attitude_stream(rate_hz=rate, slack=5.0) as stream:  # props off: 300 ms of tolerance
        async def run_for(seconds: float, roll: float, pitch: float) -> None:
            end = clock() + seconds
            while clock() < end:
                # thrust 0.5 is "hold altitude" on ArduPilot; PX4 gets a low thrust (props off)
                stream.send(AttitudeCommand(clock(), roll, pitch, 0.0, 0.0, thrust=0.5 if is_ap else 0.1))
                await asyncio.sleep(period)

        if not is_ap:
            await run_for(vehicle.dialect.warmup_s + 0.1, 0.0, 0.0)
            warm = asyncio.ensure_future(vehicle.set_mode("OFFBOARD"))
            while not warm.done():
                await run_for(period, 0.0, 0.0)
            warm.result()
            arming = asyncio.ensure_future(vehicle.arm())
            while not arming.done():
                await run_for(period, 0.0, 0.0)
            arming.result()
        for roll, pitch in steps:
            await run_for(0.5, roll, pitch)
            echo = vehicle.tel.attitude_target
            if echo is None:
                print("  ATTITUDE_TARGET: no echo", file=out)
                bad += 1
                continue
            r, p, _ = frames.attitude_from_ned_q(frames.q_enu_flu_to_ned_frd(echo))
            ok = abs(r - roll) < math.radians(1.0) and abs(p - pitch) < math.radians(1.0)
            bad += not ok
            print(f"  sent roll {math.degrees(roll):+.1f} pitch {math.degrees(pitch):+.1f} deg, echo roll "
                  f"{math.degrees(r):+.1f} pitch {math.degrees(p):+.1f} deg: {'ok' if ok else 'WRONG'}", file=out)
    await vehicle.disarm()
    print("  disarmed", file=out)
    return bad


async def run_async(args: argparse.Namespace, stdin: IO[str] | None = None, stdout: IO[str] | None = None) -> int:
    """The bench, on an event loop; prints its report to ``stdout``."""
    out = stdout or sys.stdout
    inp = stdin or sys.stdin
    try:
        vehicle = await Vehicle.connect(args.vehicle, system_id=args.system_id, dialect=args.dialect,
                                        config_dir=args.config, timeout=args.timeout, baud=args.baud)
    except (DriverError, ConfigError) as exc:
        print(f"error: {exc}", file=out)
        return EXIT_ERROR
    failed = 0
    try:
        hb_type = mavlink.enums["MAV_TYPE"].get(vehicle.vehicle_type)
        print(f"vehicle: system {vehicle.sysid} component {vehicle.compid}, autopilot {vehicle.dialect.name} "
              f"({vehicle.autopilot_id}), type {hb_type.name if hb_type else vehicle.vehicle_type}, "
              f"mode {vehicle.mode}, {'armed' if vehicle.armed else 'disarmed'}", file=out)
        try:
            ver = await vehicle.request_message(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION")
            print(f"firmware: {firmware_version(ver)}", file=out)
        except DriverError as exc:
            print(f"firmware: unknown ({exc})", file=out)
        print("parameters:", file=out)
        failed += await check_params(vehicle, out)
        med, p99 = await latency(vehicle, args.samples)
        print(f"round trip (PARAM_REQUEST_READ -> PARAM_VALUE, {args.samples} samples): median {med:.2f} ms, "
              f"p99 {p99:.2f} ms", file=out)
        rates = await telemetry_rates(vehicle, args.duration)
        print("telemetry rates (Hz): " + ", ".join(f"{k} {v:.1f}" for k, v in rates.items()), file=out)
        if args.arm:
            print("ARM with props off? Type 'arm' to arm, anything else to skip: ", end="", file=out, flush=True)
            answer = inp.readline().strip()
            if answer == "arm":
                print("attitude sequence:", file=out)
                failed += await attitude_sequence(vehicle, out)
            else:
                print("not armed", file=out)
        else:
            print("attitude sequence: skipped (needs --arm)", file=out)
    except DriverError as exc:
        print(f"error: {exc}", file=out)
        return EXIT_ERROR
    finally:
        await vehicle.close()
    print("bench: " + ("all checks passed" if not failed else f"{failed} check(s) failed"), file=out)
    return EXIT_OK if not failed else EXIT_FAILED


def run(args: argparse.Namespace, stdin: IO[str] | None = None, stdout: IO[str] | None = None) -> int:
    """Synchronous entry point for the CLI."""
    return asyncio.run(run_async(args, stdin, stdout))
