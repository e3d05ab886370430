"""The ``groundstation`` command line.

Every user error (a bad sentence, an unknown actor, a bad ``--actor`` or config value)
prints one line ``error: ...`` that says what and where, and exits with status 2; never a
traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Sequence

from groundstation.config import Config, ConfigError, load_config
from groundstation.director import DirectorError, direct
from groundstation.framing.camera import Camera, in_frame
from groundstation.framing.placement import Placement, PlacementError, place, project_subjects
from groundstation.psl import PSLError, parse
from groundstation.safety import clearance_warnings
from groundstation.types import Pose

EXIT_USAGE = 2


class UsageError(ValueError):
    """A bad command-line value; the message names the option."""


def parse_actor(text: str) -> tuple[str, Pose]:
    """``NAME=x,y,z,heading_deg`` (world frame, metres; z is the point to frame)."""
    name, sep, rest = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise UsageError(f"--actor {text!r}: expected NAME=x,y,z,heading_deg")
    parts = [p.strip() for p in rest.split(",")]
    if len(parts) != 4:
        raise UsageError(f"--actor {text!r}: expected 4 numbers x,y,z,heading_deg, got {len(parts)}")
    try:
        x, y, z, heading = (float(p) for p in parts)
    except ValueError:
        bad = next(p for p in parts if not _is_float(p))
        raise UsageError(f"--actor {text!r}: {bad!r} is not a number") from None
    if not all(math.isfinite(v) for v in (x, y, z, heading)):
        raise UsageError(f"--actor {text!r}: numbers must be finite")
    return name, Pose.from_heading(0.0, (x, y, z), math.radians(heading))


def _is_float(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def place_report(sentence: str, actors: dict[str, Pose], config: Config, camera: Camera) -> dict:
    """The whole ``place`` answer as a JSON-ready dict (the text output prints the same)."""
    shot = parse(sentence)
    spec = direct(shot, config.framing, actors.keys())
    placement = place(spec, actors, camera)
    seen = project_subjects(camera, placement, actors)
    warnings = list(spec.warnings) + list(placement.warnings)
    warnings += clearance_warnings(config.arena, placement.position,
                                   {n: p.position for n, p in actors.items()})
    o = placement.orientation
    report = {
        "sentence": sentence,
        "camera": {
            "position": [v for v in placement.position],
            "yaw_deg": math.degrees(o.yaw),
            "pitch_deg": math.degrees(o.pitch),
            "roll_deg": 0.0,
            "hfov_deg": math.degrees(camera.hfov),
            "aspect": camera.aspect,
            "mount": camera.mount.kind,
        },
        # null where the actor is behind the camera
        "screen": {n: ([v[0], v[1]] if v[2] > 0 else None) for n, v in seen.items()},
        "in_frame": {n: in_frame(v[:2], v[2]) for n, v in seen.items()},
        "distance": {n: math.dist(placement.position, p.position) for n, p in actors.items()},
        "spec": {
            "size": spec.size.value,
            "framed_height_m": spec.framed_height,
            "elevation_deg": math.degrees(spec.elevation),
            "screen": {s.name: [s.screen[0], s.screen[1]] for s in spec.subjects},
        },
        "framed_height_m": placement.framed_height,
        "residual": placement.residual,
        "exact": placement.exact,
        "manifold": placement.manifold,
        "coordinates": _coordinates(placement),
        "warnings": warnings,
    }
    return report


def _coordinates(p: Placement) -> dict:
    if p.sphere is not None:
        return {"distance_m": p.sphere.distance,
                "profile_deg": math.degrees(p.sphere.profile),
                "elevation_deg": math.degrees(p.sphere.elevation)}
    assert p.toric is not None and p.toric_pair is not None
    return {"pair": list(p.toric_pair),
            "alpha_deg": math.degrees(p.toric.alpha),
            "theta_deg": math.degrees(p.toric.theta),
            "phi_deg": math.degrees(p.toric.phi),
            "theta_ratio": p.toric.theta_ratio}


def format_report(r: dict) -> str:
    c = r["camera"]
    x, y, z = c["position"]
    lines = [
        f"shot      {r['sentence']}",
        f"camera    x {x:+.3f}  y {y:+.3f}  z {z:+.3f} m   yaw {c['yaw_deg']:+.2f} deg   "
        f"pitch {c['pitch_deg']:+.2f} deg ({c['mount']} mount, {c['hfov_deg']:.1f} deg hfov, "
        f"aspect {c['aspect']:.3f})",
        f"framing   {r['spec']['size']} framed {r['framed_height_m']:.3f} m tall at the main subject "
        f"(asked {r['spec']['framed_height_m']:.3f} m) on the {r['manifold']}; "
        f"residual {r['residual']:.2e} screen units",
    ]
    for name, xy in r["screen"].items():
        want = r["spec"]["screen"].get(name)
        aim = f"  (spec {want[0]:+.3f} {want[1]:+.3f})" if want else ""
        where = "" if r["in_frame"][name] else "  OUT OF FRAME"
        shown = f"x {xy[0]:+.3f}  y {xy[1]:+.3f}" if xy is not None else "behind the camera"
        lines.append(f"screen    {name}: {shown}{aim}   distance {r['distance'][name]:.3f} m{where}")
    if r["warnings"]:
        lines += [f"warning   {w}" for w in r["warnings"]]
    return "\n".join(lines)


def cmd_place(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    camera = config.camera(args.camera)
    actors: dict[str, Pose] = {}
    for text in args.actor or []:
        name, pose = parse_actor(text)
        if name in actors:
            raise UsageError(f"--actor {text!r}: actor {name!r} is given twice")
        actors[name] = pose
    report = place_report(args.sentence, actors, config, camera)
    if args.json:
        print(json.dumps(report, indent=2, allow_nan=False, default=_json_default))
    else:
        print(format_report(report))
    return 0


def _json_default(value):  # pragma: no cover - everything is plain already
    raise TypeError(f"not JSON: {value!r}")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The whole command line; ``command`` (the first word) decides which owners to import."""
    parser = argparse.ArgumentParser(
        prog="groundstation",
        description="Ground station for autonomous drone cinematography: PSL shots to camera placements.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("place", help="where the camera must be for a PSL shot, given the actors' poses",
                       description="Print the camera placement of a PSL sentence against actors given "
                                   "in the world frame (x east, y north, z up, metres).")
    p.add_argument("sentence", help='a PSL sentence, e.g. "MS on A 34left screencenter"')
    p.add_argument("--actor", action="append", metavar="NAME=x,y,z,heading_deg",
                   help="an actor: position of the point to frame (m) and heading (deg CCW from +x); repeat")
    p.add_argument("--camera", default=None, help="camera name from camera.toml (default: its 'default')")
    p.add_argument("--config", default=None, metavar="DIR", help="a folder of TOML files over the defaults")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_place)

    # The I/O commands live with their owners (drivers/, fakes/, mocap/), which give their
    # own arguments and run function; this module only names them, and imports an owner
    # (pymavlink, sockets) only when its command is the one being run.
    p = sub.add_parser("sitl", help="run the software autopilot (SITL fake) on 127.0.0.1:5760+10*N",
                       description="A MAVLink autopilot in software, interchangeable with ArduPilot's SITL: "
                                   "a TCP server on 127.0.0.1:5760 (+10 per instance) and --out udp:HOST:PORT.")
    _delegate(p, "groundstation.fakes.sitl.cli", command == "sitl")
    p = sub.add_parser("bench", help="hardware-in-the-loop bench check of a vehicle (props off)",
                       description="Report the autopilot, check the parameters that matter, measure the link; "
                                   "arms only with --arm and a typed confirmation.")
    _delegate(p, "groundstation.drivers.bench", command == "bench")
    p = sub.add_parser("identify", help="fit the control model from step tests: a recording of a real autopilot, or a flight log",
                       description="Fit the model (tilt lag, drag, yaw lag, climb or hover thrust) with 1-sigma and residual, refuse "
                                   "what the data do not determine, write the rest to control.toml.")
    _delegate(p, "groundstation.identify", command == "identify")
    p = sub.add_parser("fly", help="fly real (or SITL) drones: mocap in, setpoints out, PSL at a prompt",
                       description="The ground station: one fixed-rate loop per drone from mocap poses to "
                                   "MAVLink setpoints, directed by PSL sentences.")
    _delegate(p, "groundstation.runtime", command == "fly")
    p = sub.add_parser("sim", help="the simulated world: SITL fakes, NatNet fake, scripted actors, the ground station",
                       description="Fly one of the paper's scenarios over real sockets, at a prompt or from a "
                                   "script; --json prints the run's summary.")
    _delegate(p, "groundstation.sim", command == "sim")
    p = sub.add_parser("replay", help="run the loop against a recorded take and the SITL fake",
                       description="Replay a .gsrec take as the actors' mocap and fly the SITL fake against it.")
    _delegate(p, "groundstation.sim", command == "replay")
    p = sub.add_parser("remote", help="direct a shoot from another host: the prompt over zenoh",
                       description="The director's prompt on a station's zenoh telemetry and command keys "
                                   "(gs/<drone>/telemetry, gs/<drone>/command).")
    _delegate(p, "groundstation.remote", command == "remote")
    p = sub.add_parser("report", help="draw a flight log: top-down paths, framing error, tracking (PNG)",
                       description="Plots of a flight log, like the paper's figures.")
    _delegate(p, "groundstation.report", command == "report")
    p = sub.add_parser("edit", help="the programme's cut list of a flight log as OpenTimelineIO and a CMX 3600 EDL",
                       description="The cuts of a flight log's programme, for an NLE: .otio and .edl.")
    _delegate(p, "groundstation.cutlist", command == "edit")
    p = sub.add_parser("traj", help="predefined camera trajectories: extract a take from a flight log",
                       description="Camera trajectories (docs/trajectory.md).")
    _delegate(p, "groundstation.trajectory", command == "traj")
    mocap = sub.add_parser("mocap", help="motion capture: record, replay, bridge, serve")
    msub = mocap.add_subparsers(dest="mocap_command", required=True)
    from groundstation.mocap import cli as mocap_cli

    mocap_cli.add_record_arguments(msub.add_parser(
        "record", help="record a pose stream to a crash-safe .gsrec file",
        description="Record natnet://HOST, zenoh or replay:FILE poses to a .gsrec file."))
    mocap_cli.add_replay_arguments(msub.add_parser(
        "replay", help="replay a .gsrec recording or a Motive CSV take to zenoh or as NatNet",
        description="Replay on the recording's own clock, in real time or scaled."))
    mocap_cli.add_bridge_arguments(msub.add_parser(
        "bridge", help="republish a NatNet stream on zenoh (mocap/<body>)",
        description="Share one mocap system with several ground stations over zenoh."))
    p = msub.add_parser("serve", help="stream a scenario's actors (and drones) as a NatNet server",
                        description="The NatNet fake: real NatNet packets of the scripted actors.")
    _delegate(p, "groundstation.fakes.natnet_cli", command == "mocap")
    return parser


def _delegate(parser: argparse.ArgumentParser, module: str, load: bool) -> None:
    """Give ``parser`` the arguments of ``module.add_arguments`` and run ``module.run``
    (when ``load``; otherwise the command is only listed in the help)."""
    import importlib

    if not load:
        return
    mod = importlib.import_module(module)
    mod.add_arguments(parser)
    parser.set_defaults(func=lambda args: mod.run(args))


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(command)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (PSLError, DirectorError, PlacementError, ConfigError, UsageError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
