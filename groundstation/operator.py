"""The director's prompt: command lines, scripts, and the interactive prompt.

Three layers, pure to impure:

* :func:`parse_line` turns one typed line into an :class:`OperatorCommand`: a
  :class:`Control` (the paper's control panel: ``arm``, ``takeoff 1.2``, ``land``,
  ``kill confirm`` ...) or a :class:`Psl` sentence for the director. ``D2: MS on A``
  addresses drone D2. Every bad line is an :class:`OperatorError` of one line.
* :func:`parse_script` reads a script (one line each, ``#`` comments, ``at 12.5s:``
  prefixes, ``wait 3s`` lines) and :func:`run_script` plays it on a :class:`Station`
  against a clock (simulated time in ``sim``).
* :func:`run_prompt` is the prompt_toolkit session: asynchronous (the control loop keeps
  its rate while the director types), completion, history, a live status line. A bad
  line prints one error line and the current shot keeps flying.

The runtime parses the lines it receives (from here or from zenoh) with the same
:func:`parse_line`; this module only talks to the runtime through
:class:`groundstation.telemetry.Station`.
"""

from __future__ import annotations

import asyncio
import difflib
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Protocol, Sequence, Union

from groundstation.psl import PSLError, parse
from groundstation.psl.parser import KEYWORDS, VOCABULARY
from groundstation.telemetry import Reply, Station, Telemetry

# ---------------------------------------------------------------------------
# Commands
# ---------------------------------------------------------------------------


class OperatorError(ValueError):
    """A line that is not a valid command: the message is one line saying what and where."""


@dataclass(frozen=True)
class Psl:
    """A PSL sentence for ``drone``'s director."""

    drone: str
    sentence: str


@dataclass(frozen=True)
class Control:
    """A control-panel command for ``drone``: ``name`` (a key of :data:`CONTROLS`) and its
    parsed ``args`` (``takeoff``: (height m,) or (); ``wait``: (seconds,); ``drone`` /
    ``camera``: (name,); ``record``: ("start" | "stop",); ``kill``: () asks, ("confirm",)
    executes; ``script``: (path,) or ("stop",); ``help``: () or (topic,))."""

    drone: str
    name: str
    args: tuple[Any, ...] = ()


@dataclass(frozen=True)
class Cast:
    """Sentences no drone was named for: ``any: MS on A 34left`` (one) or ``cast: MS on A;
    MS on B`` (several, ``;`` between them; in a script also a ``cast:`` block ended by
    ``end``). The runtime gives each to the free drone best placed for it
    (groundstation/casting.py :func:`~groundstation.casting.assign`); ``drone`` is only
    whom the reply goes to when none could be chosen."""

    drone: str
    sentences: tuple[str, ...]
    word: str = "cast"  # "any" | "cast"


OperatorCommand = Union[Psl, Control, Cast]

_CAST_PREFIX = re.compile(r"^\s*(any|cast)\s*:\s*(.*)$", re.I | re.S)

#: control word -> (usage, what it does); the help text and the completer read it
CONTROLS: dict[str, tuple[str, str]] = {
    "arm": ("arm", "arm the drone's motors"),
    "disarm": ("disarm", "disarm (on the ground)"),
    "takeoff": ("takeoff [HEIGHT]", "take off to HEIGHT m (default: the runtime's take-off height)"),
    "land": ("land", "land where it is"),
    "hold": ("hold", "stop the shot and hold the current camera position"),
    "drone": ("drone NAME", "address drone NAME from now on"),
    "camera": ("camera NAME", "preview / record the camera of drone NAME"),
    "record": ("record start|stop", "start or stop the drone's camera recording (marked in the log)"),
    "kill": ("kill [confirm]", "EMERGENCY: stop the motors in the air (asks to confirm)"),
    "cut": ("cut to DRONE", "put DRONE's shot on air (refused with the editing rule it breaks)"),
    "air": ("air", "what is on air, since when, and the cuts so far"),
    "auto": ("auto on|off", "the editor cuts between the drones' shots by itself (on) or not"),
    "traj": ("traj load NAME FILE | traj fly NAME | traj list",
             "load a predefined camera trajectory (docs/trajectory.md), fly it, list those loaded"),
    "status": ("status", "the drone's full status line"),
    "help": ("help [WORD]", "this text, or one command's"),
    "script": ("script FILE | script stop", "run a script of commands and sentences (or stop it)"),
    "wait": ("wait SECONDS", "in scripts: wait, e.g. 'wait 3s'"),
    "quit": ("quit", "leave the prompt (Ctrl-D too)"),
}

_NO_ARGS = ("arm", "disarm", "land", "status", "quit", "air")
_CUT_TO = re.compile(r"^to\s+(\S+)$", re.I)
_DRONE_PREFIX = re.compile(r"^\s*([^\W\d][\w-]*)\s*:\s*(.*)$", re.S)
_SECONDS = re.compile(r"^(\d+(?:\.\d*)?|\.\d+)\s*(s|secs?|seconds?)?$", re.I)
_METRES = re.compile(r"^([-+]?(?:\d+(?:\.\d*)?|\.\d+))\s*(m|metres?|meters?)?$", re.I)


def parse_seconds(text: str, what: str) -> float:
    """``3``, ``3s``, ``2.5 s``, ``1 second`` -> seconds (finite, >= 0)."""
    m = _SECONDS.match(text.strip())
    if not m:
        raise OperatorError(f"{what}: {text.strip()!r} is not a time in seconds (e.g. 3s)")
    return float(m.group(1))


def _parse_height(rest: str) -> tuple[Any, ...]:
    if not rest:
        return ()
    m = _METRES.match(rest)
    if not m:
        raise OperatorError(f"takeoff: {rest!r} is not a height in metres (e.g. takeoff 1.2)")
    h = float(m.group(1))
    if not math.isfinite(h) or h <= 0:
        raise OperatorError(f"takeoff: the height must be positive, got {rest!r}")
    return (h,)


def _known_drone(name: str, drones: Sequence[str], what: str) -> str:
    if name in drones:
        return name
    folded = {d.lower(): d for d in drones}
    if name.lower() in folded:
        return folded[name.lower()]
    known = ", ".join(drones) or "none"
    raise OperatorError(f"{what}unknown drone {name!r} (known: {known})")


def parse_line(line: str, drones: Sequence[str], default_drone: str) -> OperatorCommand:
    """One typed line -> a command for a drone (``D2: ...`` addresses D2, otherwise
    ``default_drone``). A line whose first word is a control word is that command
    (``hold`` followed by words is the PSL movement, e.g. ``hold to MS on A``); any other
    line is a PSL sentence, except one whose first word can start no sentence, which is an
    unknown command. Raises :class:`OperatorError` (one line)."""
    text = line.strip()
    if not text:
        raise OperatorError("empty line")
    drone = default_drone
    c = _CAST_PREFIX.match(text)
    if c:
        return _cast(c.group(1).lower(), c.group(2), drone)
    m = _DRONE_PREFIX.match(text)
    if m:
        drone = _known_drone(m.group(1), drones, "")
        text = m.group(2).strip()
        if not text:
            raise OperatorError(f"nothing after '{drone}:'")  # the reply's display names the drone
    elif drone not in drones:
        raise OperatorError(f"no drone selected (known: {', '.join(drones) or 'none'})")
    word, _, rest = text.partition(" ")
    name = word.lower()
    rest = rest.strip()
    if name == "cut":
        # "cut to D2" puts a drone on air; "cut to MS on A" is the PSL's cut (a sentence)
        c = _CUT_TO.match(rest)
        if not c:
            return _sentence(drone, text, word)
        return Control(drone, name, (_known_drone(c.group(1), drones, "cut to: "),))
    if name == "auto":
        if rest.lower() not in ("on", "off"):
            raise OperatorError(f"auto: say 'auto on' or 'auto off', got {rest!r}")
        return Control(drone, name, (rest.lower(),))
    if name == "traj":
        verb, _, more = rest.partition(" ")
        args = more.split()
        verb = verb.lower()
        if verb == "load" and len(args) >= 2:
            return Control(drone, name, ("load", args[0], more.strip()[len(args[0]):].strip()))
        if verb == "fly" and len(args) == 1 or verb == "list" and not args:
            return Control(drone, name, (verb, *args))
        raise OperatorError(f"traj: say 'traj load NAME FILE', 'traj fly NAME' or 'traj list', got {text!r}")
    if name not in CONTROLS or (name == "hold" and rest):
        return _sentence(drone, text, word)
    if name in _NO_ARGS or name == "hold":
        if rest:
            raise OperatorError(f"{name} takes nothing after it, got {rest!r}")
        return Control(drone, name)
    if name == "takeoff":
        return Control(drone, name, _parse_height(rest))
    if name in ("drone", "camera"):
        if not rest or " " in rest:
            raise OperatorError(f"{name}: give one drone name ({', '.join(drones)})")
        return Control(drone, name, (_known_drone(rest, drones, f"{name}: "),))
    if name == "record":
        if rest.lower() not in ("start", "stop"):
            raise OperatorError(f"record: say 'record start' or 'record stop', got {rest!r}")
        return Control(drone, name, (rest.lower(),))
    if name == "kill":
        if rest.lower() not in ("", "confirm"):
            raise OperatorError(f"kill: only 'kill' (asks) or 'kill confirm', got {rest!r}")
        return Control(drone, name, ("confirm",) if rest else ())
    if name == "help":
        return Control(drone, name, (rest.lower(),) if rest else ())
    if name == "script":
        if not rest:
            raise OperatorError("script: give the script's file (or 'script stop')")
        return Control(drone, name, (rest,))
    if name == "wait":
        if not rest:
            raise OperatorError("wait: give a time, e.g. 'wait 3s'")
        return Control(drone, name, (parse_seconds(rest, "wait"),))
    raise AssertionError(name)  # pragma: no cover - every control word is handled above


def _cast(word: str, rest: str, drone: str) -> Cast:
    """``any: SENTENCE`` or ``cast: S1; S2; ...``: each part must be a PSL sentence."""
    parts = [p.strip() for p in rest.split(";")]
    if not any(parts):
        raise OperatorError(f"{word}: give a sentence, e.g. '{word}: MS on A 34left'")
    if any(not p for p in parts):
        raise OperatorError(f"{word}: an empty sentence between ';' (got {rest.strip()!r})")
    if word == "any" and len(parts) > 1:
        raise OperatorError(f"any: takes one sentence; for several say 'cast: {'; '.join(parts)}'")
    for i, p in enumerate(parts, start=1):
        if _DRONE_PREFIX.match(p) or _CAST_PREFIX.match(p):
            raise OperatorError(f"{word}: sentence {i} ({p!r}) names a drone: the crew chooses the drone here")
        try:
            parse(p)
        except PSLError as e:
            raise OperatorError(f"{word}: sentence {i}: {e}") from None
    return Cast(drone, tuple(parts), word)


def _sentence(drone: str, text: str, word: str) -> Psl:
    """A PSL sentence, unless its first word can start none (then: unknown command)."""
    try:
        parse(text)
    except PSLError as e:
        if e.column == 1:
            close = difflib.get_close_matches(word.lower(), list(CONTROLS), n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else \
                "; a sentence starts with a size (MS ...), an angle, 'cut to' or a movement"
            raise OperatorError(f"unknown command {word!r} (type help){hint}") from None
    return Psl(drone, text)


def format_command(cmd: OperatorCommand) -> str:
    """The canonical line of a command, without its drone (what is sent to the Station)."""
    if isinstance(cmd, Psl):
        return cmd.sentence
    if isinstance(cmd, Cast):
        return f"{cmd.word}: {'; '.join(cmd.sentences)}"
    args = [f"{a:g}s" if cmd.name == "wait" else (f"{a:g}" if isinstance(a, float) else str(a)) for a in cmd.args]
    if cmd.name == "cut":
        args = ["to", *args]
    return " ".join([cmd.name, *args])


# ---------------------------------------------------------------------------
# Help and completion words, from the grammar
# ---------------------------------------------------------------------------

_NOT_WORDS = {"SECONDS", "MPS", "EYELEVEL", "NUMBER"}


def psl_words() -> list[str]:
    """Every PSL keyword in its canonical spelling (the grammar's vocabulary and
    connectives), for completion."""
    words = {w for ws in VOCABULARY.values() for w in ws}
    words |= {k if k == "OTS" else k.lower() for k in KEYWORDS if k.isalpha() and k not in _NOT_WORDS
              and not k.startswith("SCREEN") and k not in {s.upper() for s in VOCABULARY["shot size"]}}
    return sorted(words, key=str.lower)


def help_text(topic: str = "") -> str:
    """The ``help`` answer: the control words and the PSL vocabulary (from the grammar)."""
    if topic:
        if topic in CONTROLS:
            usage, what = CONTROLS[topic]
            return f"{usage}: {what}"
        if topic != "psl":
            return f"no help on {topic!r}: try help, help psl, or help with a command ({', '.join(CONTROLS)})"
    lines = []
    if not topic:
        lines.append("Commands ('D2: land' addresses drone D2):")
        width = max(len(u) for u, _ in CONTROLS.values())
        lines += [f"  {usage:<{width}}  {what}" for usage, what in CONTROLS.values()]
        lines.append("Any other line is a PSL sentence for the drone's director, e.g. 'MS on A 34left screencenter'.")
        lines.append("'any: SENTENCE' gives it to the free drone best placed for it; 'cast: S1; S2' several "
                     "sentences to as many free drones at once (least travel).")
    lines.append("PSL: [cut to | then <movement> to] [angle] <size> [on] <actor> [modifiers] "
                 "[and <actor> ...] [over <actor>] [in 6s] [at 0.8 m/s]")
    for category, words in VOCABULARY.items():
        lines.append(f"  {category + ':':<17}{' '.join(words)}")
    connectives = [w for w in psl_words() if w not in {x for ws in VOCABULARY.values() for x in ws}]
    lines.append(f"  {'other words:':<17}{' '.join(connectives)}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------
# Status line
# ---------------------------------------------------------------------------


def format_status(tel: Telemetry | None, drone: str = "") -> str:
    """One status line from a telemetry snapshot: mode, battery, distance to the navigation
    setpoint, orientation, framing error, shot progress, safety state, loop lateness."""
    if tel is None:
        return f"{drone or '?'}: no telemetry yet"
    parts = [tel.drone, (tel.mode or "?") + (" armed" if tel.armed else " disarmed")]
    if not tel.link_ok:
        parts.append("LINK LOST")
    if not tel.mocap_ok:
        parts.append("NO MOCAP")
    parts.append("bat ?" if tel.battery is None else f"bat {tel.battery:.0%}")
    if tel.distance_to_setpoint is not None:
        parts.append(f"to setpoint {tel.distance_to_setpoint:.2f} m")
    if tel.yaw is not None:
        o = f"yaw {math.degrees(tel.yaw):+.0f}"
        if tel.pitch is not None and tel.roll is not None:
            o += f" pitch {math.degrees(tel.pitch):+.0f} roll {math.degrees(tel.roll):+.0f}"
        parts.append(o + " deg")
    if tel.framing_error is not None:
        frame = "" if tel.in_frame is None else (" in frame" if tel.in_frame else " OUT OF FRAME")
        parts.append(f"framing err {tel.framing_error:.3f}{frame}")
    if tel.shot:
        prog = "" if tel.shot_progress is None else f" {tel.shot_progress:.0%}"
        parts.append(f"shot '{tel.shot}'{prog}")
    parts.append(f"safety {tel.safety}")
    if tel.recording:
        parts.append("REC")
    if tel.deadline_misses:
        parts.append(f"late ticks {tel.deadline_misses}")
    mav = {k: v for k, v in (getattr(tel, "mavlink_dropped", None) or {}).items() if v}
    if mav:
        parts.append("MAVLink dropped " + ", ".join(f"{k} {v}" for k, v in sorted(mav.items())))
    nat = {k: v for k, v in (getattr(tel, "natnet_rejected", None) or {}).items() if v}
    if nat:
        parts.append("NatNet rejected " + ", ".join(f"{k} {v}" for k, v in sorted(nat.items())))
    return " | ".join(parts)


# ---------------------------------------------------------------------------
# Scripts
# ---------------------------------------------------------------------------


class ScriptError(ValueError):
    """A script that cannot be read: says FILE:LINE and what."""


@dataclass(frozen=True)
class ScriptLine:
    """One script line: ``at`` (s since the script started) when it has an ``at 12.5s:``
    prefix, ``wait`` (s) for a ``wait 3s`` line, the command ``line`` and its ``lineno``."""

    at: float | None
    wait: float | None
    line: str
    lineno: int


_AT = re.compile(r"^at\s+([^:]*?)\s*:\s*(.*)$", re.I | re.S)


def parse_script(text: str, source: str = "FILE") -> list[ScriptLine]:
    """The lines of a script; blank lines and ``#`` comments skipped. ``at`` times must
    not go back; a script may not start another. Errors: :class:`ScriptError` naming
    ``source:line``."""
    out: list[ScriptLine] = []
    last_at = -math.inf
    block: list[str] | None = None  # the sentences of an open ``cast:`` block
    block_at: tuple[float | None, int] = (None, 0)
    for lineno, raw in enumerate(text.splitlines(), start=1):
        body = raw.split("#", 1)[0].strip()
        if not body:
            continue
        where = f"{source}:{lineno}"
        if block is not None:
            if body.lower() in ("end", "end cast"):
                if not block:
                    raise ScriptError(f"{source}:{block_at[1]}: an empty cast: block")
                out.append(ScriptLine(block_at[0], None, "cast: " + "; ".join(block), block_at[1]))
                block = None
            elif ";" in body or _CAST_PREFIX.match(body) or body.lower().startswith(("wait", "at ")):
                raise ScriptError(f"{where}: inside a cast: block only sentences, one a line, then 'end'")
            else:
                block.append(body)
            continue
        at = None
        m = _AT.match(body)
        if m:
            try:
                at = parse_seconds(m.group(1), "at")
            except OperatorError as e:
                raise ScriptError(f"{where}: {e}") from None
            if at < last_at:
                raise ScriptError(f"{where}: at {at:g}s comes before the earlier line's at {last_at:g}s")
            last_at = at
            body = m.group(2).strip()
            if not body:
                raise ScriptError(f"{where}: nothing after 'at {at:g}s:'")
        if body.lower().rstrip() in ("cast:", "cast :"):
            block, block_at = [], (at, lineno)
            continue
        word, _, rest = body.partition(" ")
        wait = None
        if word.lower() == "wait":
            if at is not None:
                raise ScriptError(f"{where}: 'at' and 'wait' on one line: choose one")
            if not rest.strip():
                raise ScriptError(f"{where}: wait: give a time, e.g. 'wait 3s'")
            try:
                wait = parse_seconds(rest, "wait")
            except OperatorError as e:
                raise ScriptError(f"{where}: {e}") from None
        elif word.lower() in ("script", "quit"):
            raise ScriptError(f"{where}: '{word}' cannot be used inside a script")
        out.append(ScriptLine(at, wait, body, lineno))
    if block is not None:
        raise ScriptError(f"{source}:{block_at[1]}: the cast: block is not closed by 'end'")
    return out


def read_script(path: str | Path) -> list[ScriptLine]:
    """:func:`parse_script` of a file; an unreadable file is a ScriptError too."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ScriptError(f"{p}: cannot read the script ({getattr(e, 'strerror', None) or e})") from None
    return parse_script(text, str(p))


class Clock(Protocol):
    """The runtime's time: ``now()`` in s and ``sleep(dt)`` (simulated time in ``sim``)."""

    def now(self) -> float: ...

    async def sleep(self, dt: float) -> None: ...


class LoopClock:
    """Real time: the event loop's monotonic clock."""

    def now(self) -> float:
        return asyncio.get_running_loop().time()

    async def sleep(self, dt: float) -> None:
        await asyncio.sleep(max(0.0, dt))


async def execute_command(station: Station, line: str, drone: str | None = None) -> Reply:
    """Parse ``line`` and run it: ``help`` answers here, everything else goes to the
    Station as its canonical line. Never raises on bad input."""
    try:
        cmd = parse_line(line, station.drones, drone or station.selected)
    except OperatorError as e:
        return Reply(False, str(e), drone or station.selected, line)
    if isinstance(cmd, Control) and cmd.name == "help":
        return Reply(True, help_text(*cmd.args), cmd.drone, line)
    try:
        return await station.execute(format_command(cmd), cmd.drone)
    except Exception as e:  # the station promises not to raise; the prompt must survive anyway
        return Reply(False, f"{type(e).__name__}: {e}", cmd.drone, line)


async def run_script(station: Station, lines: Sequence[ScriptLine], clock: Clock,
                     on_reply: Callable[[ScriptLine, Reply], None] | None = None,
                     source: str = "") -> list[Reply]:
    """Play a parsed script on ``station``: ``wait`` lines sleep on ``clock``, ``at`` lines
    wait until that time since the start (at once when already late), every other line is
    executed for the drone selected at that moment. A failed line does not stop the script
    (the shot keeps flying); its reply says ``source:line``. Returns one Reply per executed
    line (waits excluded); ``on_reply`` sees each as it comes."""
    start = clock.now()
    replies: list[Reply] = []
    for sl in lines:
        if sl.wait is not None:
            await clock.sleep(sl.wait)
            continue
        if sl.at is not None:
            delay = start + sl.at - clock.now()
            if delay > 0:
                await clock.sleep(delay)
        word = sl.line.split(maxsplit=1)[0].lower()
        if word == "kill" and sl.line.split()[-1].lower() != "confirm":
            reply = Reply(False, "kill in a script needs 'kill confirm'", station.selected, sl.line)
        else:
            reply = await execute_command(station, sl.line)
        if not reply.ok and source:
            reply = Reply(False, f"{source}:{sl.lineno}: {reply.message}", reply.drone, reply.line, reply.warnings)
        replies.append(reply)
        if on_reply is not None:
            on_reply(sl, reply)
    return replies


# ---------------------------------------------------------------------------
# The prompt
# ---------------------------------------------------------------------------


def _completer(station: Station):
    from prompt_toolkit.completion import Completer, Completion

    psl = psl_words()

    class OperatorCompleter(Completer):
        """Control words, drone prefixes and PSL keywords first; then PSL keywords and
        actor names, drone names after ``drone``/``camera``, the fixed arguments."""

        def get_completions(self, document, complete_event):
            before = document.text_before_cursor
            word = document.get_word_before_cursor(WORD=True)
            m = _DRONE_PREFIX.match(before)
            head = m.group(2) if m else before
            words = head.split()
            if word and words:
                words = words[:-1]
            if not words:
                options = list(CONTROLS) + psl
                if not m:
                    options += [f"{d}:" for d in station.drones]
            elif words[0].lower() in ("drone", "camera") and len(words) == 1:
                options = list(station.drones)
            elif words[0].lower() == "record" and len(words) == 1:
                options = ["start", "stop"]
            elif words[0].lower() == "kill" and len(words) == 1:
                options = ["confirm"]
            elif words[0].lower() == "auto" and len(words) == 1:
                options = ["on", "off"]
            elif words[0].lower() == "traj" and len(words) == 1:
                options = ["load", "fly", "list"]
            elif words[0].lower() == "traj" and len(words) == 2 and words[1].lower() == "fly":
                options = sorted(getattr(station, "trajectories", {}))
            elif words[0].lower() == "cut" and len(words) == 1:
                options = ["to"]
            elif words[0].lower() == "cut" and len(words) == 2:
                options = list(station.drones) + psl  # a drone on air, or the PSL's cut
            elif words[0].lower() == "cut":
                options = list(station.actors) + psl
            elif words[0].lower() == "help" and len(words) == 1:
                options = list(CONTROLS) + ["psl"]
            elif words[0].lower() in CONTROLS and words[0].lower() != "hold":
                options = []
            else:
                options = list(station.actors) + psl
            low = word.lower()
            for opt in dict.fromkeys(options):
                if opt.lower().startswith(low):
                    yield Completion(opt, start_position=-len(word))

    return OperatorCompleter()


def _format_reply(reply: Reply) -> list[str]:
    who = f"{reply.drone}: " if reply.drone else ""
    first, *more = (reply.message or ("ok" if reply.ok else "failed")).splitlines() or [""]
    out = [f"{who}{first}" if reply.ok else f"error: {who}{first}"] + more
    out += [f"warning: {w}" for w in reply.warnings]
    return out


async def _watch_events(station: Station, write: Callable[[str], None], period: float) -> None:
    """Print each drone's safety-state changes and new warnings as they appear in its
    telemetry (the runtime's events reach the prompt through the one interface)."""
    seen: dict[str, tuple[str, frozenset[str]]] = {}
    while True:
        for d in station.drones:
            tel = station.telemetry(d)
            if tel is None:
                continue
            now = (tel.safety, frozenset(tel.warnings))
            before = seen.get(d)
            if before is not None:
                if now[0] != before[0]:
                    write(f"{d}: safety {before[0]} -> {now[0]}")
                for w in sorted(now[1] - before[1]):
                    write(f"warning: {d}: {w}")
            seen[d] = now
        await asyncio.sleep(period)


def stdin_is_terminal() -> bool:
    """Whether the prompt can run: prompt_toolkit on a standard input that is not a
    terminal (a service manager, a container, a script, ssh without a tty) warns "Input is
    not a terminal" and ends at its end of input, which ended a station whose operator
    works from the web page; the CLI turns the prompt off instead (issue 13)."""
    import os
    import sys
    try:
        return os.isatty(sys.stdin.fileno())
    except (AttributeError, ValueError, OSError):  # closed, or replaced by an object without a descriptor
        return False


def prompt_history(history_file: str | Path | None, say: Callable[[str], None]):
    """The prompt's history: ``history_file`` (its folder created) when it can be written,
    else in memory, said once through ``say``. prompt_toolkit's FileHistory raises from
    inside the key handler when the file cannot be opened (issue 13: a missing
    ``flightlogs/``), which printed a traceback on every line and ate the next Enter; a
    history must never break the prompt, so a file that fails later (disk full, folder
    removed) falls back the same way: the session's lines stay in memory."""
    from prompt_toolkit.history import FileHistory, InMemoryHistory

    if history_file is None:
        return InMemoryHistory()
    path = Path(history_file)
    failed: list[str] = []

    def fall_back(exc: OSError) -> None:
        if not failed:
            failed.append(str(exc))
            say(f"warning: history {path}: {exc.strerror or exc}: kept in memory for this session")

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "ab"):
            pass
    except OSError as exc:
        fall_back(exc)
        return InMemoryHistory()

    class SafeFileHistory(FileHistory):
        """FileHistory that falls back to memory (its loaded strings) on an OSError."""

        def load_history_strings(self):
            try:
                return list(super().load_history_strings())
            except OSError as exc:
                fall_back(exc)
                return []

        def store_string(self, string: str) -> None:
            if failed:
                return
            try:
                super().store_string(string)
            except OSError as exc:
                fall_back(exc)

    return SafeFileHistory(str(path))


async def run_prompt(station: Station, *, input=None, output=None, history_file: str | Path | None = None,
                     clock: Clock | None = None, write: Callable[[str], None] | None = None,
                     refresh: float = 0.25) -> list[Reply]:
    """The director's interactive prompt until ``quit`` or end of input (Ctrl-D).

    Lines go to the selected drone (``D2: ...`` another); ``help`` answers here; ``kill``
    asks for a yes; ``script FILE`` runs in the background while the prompt stays open
    (``script stop`` ends it); ``status`` prints the drone's full status line. The bottom
    toolbar shows :func:`format_status` of the selected drone, refreshed every
    ``refresh`` s. ``input``/``output`` are prompt_toolkit's (pipe input and DummyOutput
    in tests); ``write`` prints one line (default: print, above the prompt). Returns the
    replies, in order.
    """
    from prompt_toolkit import PromptSession
    from prompt_toolkit.patch_stdout import patch_stdout

    clock = clock or LoopClock()
    out = write or (lambda text: print(text, flush=True))
    history = prompt_history(history_file, out)
    session: PromptSession = PromptSession(history=history, input=input, output=output,
                                           completer=_completer(station), complete_while_typing=False)
    replies: list[Reply] = []
    script_task: asyncio.Task | None = None

    def record(reply: Reply) -> None:
        replies.append(reply)
        for text in _format_reply(reply):
            out(text)

    def toolbar() -> str:
        return format_status(station.telemetry(station.selected), station.selected)

    async def ask(message: str) -> str:
        return await session.prompt_async(message, bottom_toolbar=toolbar, refresh_interval=refresh)

    async def play(path: str) -> None:
        try:
            lines = read_script(path)
        except ScriptError as e:
            record(Reply(False, str(e), station.selected, f"script {path}"))
            return
        out(f"script {path}: {len(lines)} lines")
        done = await run_script(station, lines, clock, lambda _sl, r: record(r), source=path)
        failed = sum(not r.ok for r in done)
        out(f"script {path} done: {len(done)} lines, {failed} failed")

    # the runtime's events as they happen when it offers a listener list, else the
    # safety changes and warnings seen in the telemetry
    listeners = getattr(station, "event_listeners", None)

    def on_event(t: float, drone: str | None, level: str, message: str) -> None:
        out(f"{level}: {drone + ': ' if drone else ''}{message}" if level != "info"
            else f"{drone + ': ' if drone else ''}{message}")

    if isinstance(listeners, list):
        listeners.append(on_event)
        watcher = None
    else:
        watcher = asyncio.create_task(_watch_events(station, out, refresh))
    try:
        with patch_stdout(raw=True):
            while True:
                try:
                    line = await ask(f"{station.selected}> ")
                except KeyboardInterrupt:
                    continue
                except EOFError:
                    break
                if not line.strip():
                    continue
                try:
                    cmd = parse_line(line, station.drones, station.selected)
                except OperatorError as e:
                    record(Reply(False, str(e), station.selected, line))
                    continue
                if isinstance(cmd, Control):
                    if cmd.name == "quit":
                        break
                    if cmd.name == "status":
                        out(format_status(station.telemetry(cmd.drone), cmd.drone))
                        continue
                    if cmd.name == "wait":
                        record(Reply(False, "wait is for scripts", cmd.drone, line))
                        continue
                    if cmd.name == "script":
                        running = script_task is not None and not script_task.done()
                        if cmd.args[0].lower() == "stop":
                            if running:
                                script_task.cancel()
                                out("script stopped")
                            else:
                                record(Reply(False, "no script is running", cmd.drone, line))
                        elif running:
                            record(Reply(False, "a script is running ('script stop' ends it)", cmd.drone, line))
                        else:
                            script_task = asyncio.create_task(play(cmd.args[0]))
                        continue
                    if cmd.name == "kill" and not cmd.args:
                        try:
                            answer = await ask(f"kill {cmd.drone}: stop its motors now, in the air? yes/no ")
                        except (EOFError, KeyboardInterrupt):
                            answer = ""
                        if answer.strip().lower() not in ("y", "yes"):
                            out("kill cancelled")
                            continue
                        cmd = Control(cmd.drone, "kill", ("confirm",))
                if isinstance(cmd, Control) and cmd.name == "help":
                    record(Reply(True, help_text(*cmd.args), cmd.drone, line))
                    continue
                try:
                    reply = await station.execute(format_command(cmd), cmd.drone)
                except Exception as e:  # keep the prompt (and the shot) alive whatever happens
                    reply = Reply(False, f"{type(e).__name__}: {e}", cmd.drone, line)
                record(reply)
    finally:
        if watcher is not None:
            watcher.cancel()
        if isinstance(listeners, list) and on_event in listeners:
            listeners.remove(on_event)
        if script_task is not None and not script_task.done():
            script_task.cancel()
        for task in (watcher, script_task):
            if task is not None:
                try:
                    await task
                except (asyncio.CancelledError, Exception):
                    pass
    return replies


def completions(station: Station, text: str) -> list[str]:
    """What the prompt would offer for ``text`` (cursor at its end): for tests and help."""
    from prompt_toolkit.completion import CompleteEvent
    from prompt_toolkit.document import Document

    return [c.text for c in _completer(station).get_completions(Document(text), CompleteEvent())]


__all__ = [
    "Cast", "Clock", "Control", "CONTROLS", "LoopClock", "OperatorCommand", "OperatorError", "Psl", "ScriptError",
    "ScriptLine", "completions", "execute_command", "format_command", "format_status", "help_text",
    "parse_line", "parse_script", "parse_seconds", "prompt_history", "psl_words", "read_script", "run_prompt",
    "run_script", "stdin_is_terminal",
]
