"""``groundstation identify``: the control model from step tests (the imperative shell).

The math is :mod:`groundstation.control.identify` (pure fits); here are the files, the
vehicle and the command line:

* ``identify --recording DIR [--autopilot ardupilot|px4] --config DIR``: fit a recording
  of a real autopilot (``steps.csv[.gz]``, ``tests.json``, ``params.json``; the format of
  tests/data/autopilot/*/README.md) and write the autopilot's table of ``control.toml``;
* ``identify LOG --config DIR``: fit a flight log of ``identify --fly`` (its tick and step
  records);
* ``identify --fly URL --log FILE --config DIR``: first fly the step tests on a vehicle
  (:mod:`groundstation.identify_flight`), then fit its log.

A value whose 1-sigma is larger than itself, or whose fit leaves too much of the response
unexplained, is not written: the command says which and why, and writes the rest.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
import json
import sys
from pathlib import Path
from typing import Mapping, Sequence

from groundstation.control.identify import (AUTOPILOTS, Decision, Fit, Responses, decide, fit_all,
                                            recording_responses, toml_number, update_toml)


def _open_text(path: Path) -> io.TextIOBase:
    if path.suffix == ".gz":
        return io.TextIOWrapper(gzip.open(path, "rb"), encoding="utf-8", newline="")
    return open(path, encoding="utf-8", newline="")


def read_recording(folder: str | Path, autopilot: str | None = None) -> Responses:
    """The responses of a recording folder (``steps.csv`` or ``steps.csv.gz``, ``tests.json``,
    ``params.json`` optional). ValueError naming the file (and line) on bad input."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"--recording {folder}: not a folder")
    steps = next((folder / n for n in ("steps.csv.gz", "steps.csv") if (folder / n).is_file()), None)
    if steps is None:
        raise ValueError(f"{folder}: no steps.csv or steps.csv.gz")
    try:
        with _open_text(steps) as f:
            rows = list(csv.DictReader(f))
    except (OSError, EOFError, UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"{steps}: cannot read: {exc}") from None
    if rows and (None in rows[0] or any(None in r.values() for r in rows[:1])):
        raise ValueError(f"{steps} line 2: more cells than columns")
    for i, r in enumerate(rows):
        if None in r:
            raise ValueError(f"{steps} line {i + 2}: more cells than columns")
    tests_path = folder / "tests.json"
    try:
        tests_doc = json.loads(tests_path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"{tests_path}: cannot read: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{tests_path} line {exc.lineno}: {exc.msg}") from None
    tests = tests_doc.get("tests") if isinstance(tests_doc, dict) else None
    if not isinstance(tests, list) or not all(isinstance(t, dict) for t in tests):
        raise ValueError(f"{tests_path}: tests: must be a list of objects")
    params = None
    params_path = folder / "params.json"
    if params_path.is_file():
        try:
            named = json.loads(params_path.read_text(encoding="utf-8")).get("named")
        except (OSError, json.JSONDecodeError, AttributeError) as exc:
            raise ValueError(f"{params_path}: cannot read: {exc}") from None
        params = named if isinstance(named, dict) else None
    return recording_responses(rows, tests, autopilot, source=str(steps), params=params)


def write_model(config_dir: str | Path, values: Mapping[str, float], table: str = "model",
                comment: Sequence[str] = ()) -> Path:
    """Create or update ``config_dir/control.toml``: ``values`` into ``[table]`` (see
    :func:`~groundstation.control.identify.update_toml`)."""
    from groundstation.config import ConfigError

    folder = Path(config_dir)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"--config {folder}: not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "control.toml"
    text = path.read_text(encoding="utf-8") if path.exists() else (
        "# Servo control of this vehicle (see the shipped control.toml for every key).\n")
    path.write_text(update_toml(text, values, str(path), table, comment), encoding="utf-8")
    return path


def report(fits: Mapping[str, Fit], decision: Decision, out=sys.stdout) -> None:
    """Every fit, then what is refused and why."""
    for f in fits.values():
        print(f.describe(), file=out)
    for key, why in decision.refused.items():
        print(f"refused {key}: {why}", file=out)


# ---------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``groundstation identify``."""
    parser.add_argument("log", nargs="?", default=None, metavar="LOG", help="flight log with step tests (JSON lines)")
    parser.add_argument("--recording", default=None, metavar="DIR",
                        help="fit a recording of a real autopilot (steps.csv[.gz], tests.json; "
                             "tests/data/autopilot/*/README.md)")
    parser.add_argument("--autopilot", default=None, choices=AUTOPILOTS,
                        help="whose table of control.toml to write (default: told by the recording or the vehicle; "
                             "for a LOG: [model])")
    parser.add_argument("--drone", default=None, help="whose ticks to fit (default: the log's only drone)")
    parser.add_argument("--config", default=None, metavar="DIR",
                        help="write the fitted values into DIR/control.toml (created or updated)")
    parser.add_argument("--fly", default=None, metavar="URL",
                        help="first fly the step tests on this MAVLink vehicle (e.g. tcp:127.0.0.1:5760)")
    parser.add_argument("--log", dest="log_out", default=None, metavar="FILE",
                        help="with --fly: the flight log to write (then fitted)")
    parser.add_argument("--altitude", type=float, default=1.5, help="with --fly: step-test height above takeoff, m")
    parser.add_argument("--ready-timeout", type=float, default=120.0, metavar="S",
                        help="with --fly: how long to wait for a booting autopilot (pose, arming), s")
    parser.add_argument("--slack", type=float, default=None, metavar="PERIODS",
                        help="with --fly: the setpoint watchdog's slack in periods (default vehicle.toml's; "
                             "more on a loaded computer flying a SITL)")


def _write(args: argparse.Namespace, decision: Decision, table: str, comment: Sequence[str]) -> int:
    from groundstation.config import ConfigError

    if args.config is None:
        print("not written (no --config DIR)")
        return 0
    if not decision.values:
        print("nothing to write: every value was refused")
        return 1
    try:
        path = write_model(args.config, decision.values, table, comment)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote [{table}] {', '.join(f'{k} = {toml_number(v)}' for k, v in decision.values.items())} to {path}")
    return 0


def run(args: argparse.Namespace) -> int:
    """0 when fitted (and written with --config), 2 on bad input, 1 when the flight failed
    or every value was refused."""
    from groundstation.flightlog import FlightLogError, read_log

    if args.config is not None:
        # the help promises control.toml "created or updated": a new folder is made now
        # (a flight first loads its configuration from it)
        folder = Path(args.config)
        if folder.exists() and not folder.is_dir():
            print(f"error: --config {folder}: not a folder", file=sys.stderr)
            return 2
        if not folder.exists():
            folder.mkdir(parents=True)
            print(f"created {folder}")
    if args.recording is not None:
        if args.log or args.fly:
            print("error: --recording fits a recording: no LOG and no --fly with it", file=sys.stderr)
            return 2
        try:
            resp = read_recording(args.recording, args.autopilot)
            fits = fit_all(resp)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        decision = decide(fits)
        print(f"{resp.source}: {resp.autopilot}")
        for note in resp.notes:
            print(f"note: {note}")
        report(fits, decision)
        return _write(args, decision, resp.autopilot,
                      [f"fitted from the recording {args.recording}:",
                       f"    groundstation identify --recording {args.recording} --config DIR"])
    log_path = args.log
    if args.fly:
        from groundstation.identify_flight import fly_from_cli

        code = fly_from_cli(args)
        if code:
            return code
        log_path = args.log_out
    if log_path is None:
        print("error: give a LOG to fit, --recording DIR, or --fly URL --log FILE", file=sys.stderr)
        return 2
    from groundstation.control.identify import log_responses

    try:
        records = read_log(log_path).records
        resp = log_responses(records, args.drone if not args.fly else (args.drone or "drone"), source=str(log_path))
        fits = fit_all(resp)
    except (FlightLogError, ValueError) as exc:
        print(f"error: {log_path}: {exc}", file=sys.stderr)
        return 2
    decision = decide(fits)
    report(fits, decision)
    table = args.autopilot or "model"
    return _write(args, decision, table, [f"identified from step tests: groundstation identify {log_path}"])
