"""The programme's cut list in the formats editing software reads (issue 17, second part):
an OpenTimelineIO timeline (one video track, a clip per on-air interval) written as
``.otio``, and a CMX 3600 EDL through OpenTimelineIO's own adapter
(``otio-cmx3600-adapter``), so each drone's recording conforms in an NLE without retyping
a timecode.

Cuts come from the flight log's ``cut`` records (of its last run, or ``--run N``) (``{"kind": "cut", "t", "drone",
"sentence", "reason"}``, station seconds); :func:`cuts_from_log` reads them and
``groundstation edit LOG --otio FILE --edl FILE`` writes both. Times are snapped to frames
at ``rate`` (25 fps default) once, at the cuts, so the clips' durations add up exactly to
the programme's. A clip's source range is in its drone's recording, which starts at
``recording_start`` (station s; default the log's start, t = 0): record and source
timecodes differ by that offset.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence


class CutListError(ValueError):
    """A cut list that cannot be made (no cuts, times out of order, a bad rate)."""


@dataclass(frozen=True)
class Cut:
    """The programme cuts to ``drone`` at ``t`` (station s) on its shot ``sentence``;
    ``reason`` says who cut and why (the operator, or the editor's rule). A ``drone`` of
    "" is a cut to black (nothing on air: a gap in the timeline)."""

    t: float
    drone: str
    sentence: str = ""
    reason: str = ""


def parse_rate(text: str | float) -> float:
    """A frame rate (fps): a positive finite number, or a one-line :class:`CutListError`."""
    try:
        rate = float(text)
    except (TypeError, ValueError):
        raise CutListError(f"--rate {text!r}: not a number of frames per second (e.g. 25)") from None
    if not math.isfinite(rate) or rate <= 0:
        raise CutListError(f"--rate {text!r}: must be a positive number of frames per second")
    return rate


def runs(records: Iterable[Mapping[str, Any]]) -> list[list[Mapping[str, Any]]]:
    """A flight log's runs: its records split at each ``header`` (a log opened again
    appends a run; each run's station time starts again)."""
    out: list[list[Mapping[str, Any]]] = []
    for r in records:
        if r.get("kind") == "header" or not out:
            out.append([])
        out[-1].append(r)
    return out


def cuts_from_log(records: Iterable[Mapping[str, Any]]) -> list[Cut]:
    """The ``cut`` records of a flight log, in order."""
    return [Cut(float(r["t"]), str(r["drone"]), str(r.get("sentence", "")), str(r.get("reason", "")))
            for r in records if r.get("kind") == "cut"]


def timeline(cuts: Sequence[Cut], end: float, *, rate: float = 25.0, name: str = "programme",
             media: Mapping[str, str] | None = None, recording_start: Mapping[str, float] | None = None) -> Any:
    """The programme as an ``opentimelineio.schema.Timeline``: one video track, a clip per
    on-air interval (from a cut to the next, the last to ``end``, station s), named by its
    drone and shot, its media reference that drone's recording (``media``: drone -> URL;
    default ``<drone>.mp4``), its source range in that recording's timecode; the timeline's
    global start at the first cut (record timecode). Raises :class:`CutListError`."""
    import opentimelineio as otio

    if not cuts:
        raise CutListError("no cuts: nothing was on air")
    rate = parse_rate(rate)
    frames = [round(c.t * rate) for c in cuts] + [round(end * rate)]
    for i in range(1, len(frames)):
        if frames[i] < frames[i - 1]:
            raise CutListError(f"cut {i + 1} at {([c.t for c in cuts] + [end])[i]:.3f} s comes before the one "
                               f"before it ({([c.t for c in cuts] + [end])[i - 1]:.3f} s)")
    media = media or {}
    starts = recording_start or {}
    tl = otio.schema.Timeline(name=name, global_start_time=otio.opentime.RationalTime(frames[0], rate))
    track = otio.schema.Track(name="programme", kind=otio.schema.TrackKind.Video)
    tl.tracks.append(track)
    for i, c in enumerate(cuts):
        length = frames[i + 1] - frames[i]
        if length == 0:
            continue  # a cut undone within the frame
        if not c.drone:  # the programme went to black: a gap (none at the end: the end)
            if i == len(cuts) - 1:
                break
            track.append(otio.schema.Gap(source_range=otio.opentime.TimeRange(
                otio.opentime.RationalTime(0, rate), otio.opentime.RationalTime(length, rate))))
            continue
        source_in = frames[i] - round(starts.get(c.drone, 0.0) * rate)
        if source_in < 0:
            raise CutListError(f"cut to {c.drone} at {c.t:.3f} s is before its recording started "
                               f"({starts[c.drone]:.3f} s)")
        ref = otio.schema.ExternalReference(target_url=media.get(c.drone, f"{c.drone}.mp4"))
        clip = otio.schema.Clip(
            name=f"{c.drone} {c.sentence}".strip(), media_reference=ref,
            source_range=otio.opentime.TimeRange(otio.opentime.RationalTime(source_in, rate),
                                                 otio.opentime.RationalTime(length, rate)))
        clip.metadata["groundstation"] = {"drone": c.drone, "sentence": c.sentence, "reason": c.reason,
                                          "t": c.t}
        clip.metadata["cmx_3600"] = {"reel": c.drone[:8]}  # the EDL's reel: the drone (8 characters)
        track.append(clip)
    return tl


def clips(tl: Any) -> list:
    """The timeline's clips, in order (its gaps left out)."""
    import opentimelineio as otio

    return [x for x in tl.tracks[0] if isinstance(x, otio.schema.Clip)]


def write(tl: Any, otio_path: str | Path | None = None, edl_path: str | Path | None = None) -> None:
    """Write the timeline as ``.otio`` and/or as a CMX 3600 EDL (the adapter's reel names
    are the drones)."""
    import opentimelineio as otio

    if otio_path is not None:
        otio.adapters.write_to_file(tl, str(otio_path))
    if edl_path is not None:
        otio.adapters.write_to_file(tl, str(edl_path), adapter_name="cmx_3600")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", metavar="LOG", help="a flight log (.gslog) with the programme's cuts")
    parser.add_argument("--otio", default=None, metavar="FILE", help="write the OpenTimelineIO timeline here")
    parser.add_argument("--edl", default=None, metavar="FILE", help="write the CMX 3600 EDL here")
    parser.add_argument("--rate", default="25", metavar="FPS", help="frames per second (default 25)")
    parser.add_argument("--media", action="append", default=[], metavar="DRONE=URL",
                        help="a drone's recording (default DRONE.mp4)")
    parser.add_argument("--run", default=None, metavar="N",
                        help="which run of the log (a log opened again appends a run; default the last)")


def run(args: argparse.Namespace) -> int:
    """``groundstation edit``: a one-line error (exit 2) for a bad rate, log or cut list."""
    import sys

    from groundstation.flightlog import FlightLogError

    try:
        return _run(args)
    except (CutListError, FlightLogError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from groundstation.flightlog import read_log

    if args.otio is None and args.edl is None:
        raise CutListError("give --otio FILE and/or --edl FILE")
    rate = parse_rate(args.rate)
    media = {}
    for item in args.media:
        drone, sep, url = item.partition("=")
        if not sep or not drone or not url:
            raise CutListError(f"--media {item!r}: give DRONE=URL")
        media[drone] = url
    log = read_log(args.log)
    every = runs(log.records)
    if args.run is None:
        n = len(every)
    else:
        try:
            n = int(args.run)
        except ValueError:
            raise CutListError(f"--run {args.run!r}: not a run number (1..{len(every)})") from None
        if not 1 <= n <= len(every):
            raise CutListError(f"--run {n}: the log has {len(every)} run{'s' if len(every) != 1 else ''}")
    records = every[n - 1] if every else []
    cuts = cuts_from_log(records)
    if not cuts:
        raise CutListError(f"{args.log}: no cut records in run {n} of {len(every)} "
                           "(the programme was never cut)")
    end = max(float(r.get("t", 0.0)) for r in records)
    tl = timeline(cuts, end, rate=rate, name=Path(args.log).stem, media=media)
    write(tl, args.otio, args.edl)
    n_clips = len(clips(tl))
    print(f"{n_clips} clip{'s' if n_clips != 1 else ''}, {tl.duration().to_timecode()} at {rate:g} fps"
          + (f" (run {n} of {len(every)})" if len(every) > 1 else "")
          + (f" -> {args.otio}" if args.otio else "") + (f", {args.edl}" if args.edl else ""))
    return 0
