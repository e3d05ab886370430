"""Shared value types of the ground station (see ARCHITECTURE.md).

Every type is a frozen dataclass in SI units. Conventions that everything shares:

* World frame: right-handed ENU (x east, y north, z up), metres.
* Yaw, heading and course: radians, counter-clockwise from +x about +z.
* Camera pitch: radians, elevation of the optical axis above the horizontal
  (positive looks up, a camera tilted down has a negative pitch).
* Screen: normalized image coordinates, x right and y up, both in [-1, 1],
  centre (0, 0); the rule-of-thirds verticals are x = -1/3 and x = +1/3.
* Time: monotonic seconds; every value carries the time it describes.
* Quaternions: (w, x, y, z), rotating body vectors into the world frame.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Mapping

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


# ---------------------------------------------------------------------------
# Poses and the world
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Pose:
    """Pose of one rigid body at time ``t`` (s): position (m, ENU), orientation (w, x, y, z)."""

    t: float
    position: Vec3
    orientation: Quat = (1.0, 0.0, 0.0, 0.0)

    @property
    def heading(self) -> float:
        """Yaw of the body's +x axis in the world, rad CCW from +x."""
        w, x, y, z = self.orientation
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    @staticmethod
    def from_heading(t: float, position: Vec3, heading: float) -> "Pose":
        """A level pose facing ``heading`` (rad CCW from +x)."""
        half = 0.5 * heading
        x, y, z = (float(v) for v in position)
        return Pose(t, (x, y, z), (math.cos(half), 0.0, 0.0, math.sin(half)))


@dataclass(frozen=True)
class PoseFrame:
    """One motion-capture frame: the poses of every tracked body at time ``t`` (s)."""

    t: float
    bodies: Mapping[str, Pose]


@dataclass(frozen=True)
class WorldState:
    """What the tracker knows at time ``t`` (s): poses, velocities (m/s) and stale bodies.

    ``accelerations`` (m/s^2, ENU) and ``headings`` (rad, CCW from +x, of each body's +x
    axis) are optional extras the tracker fills in.
    """

    t: float
    bodies: Mapping[str, Pose]
    velocities: Mapping[str, Vec3] = field(default_factory=dict)
    stale: frozenset[str] = frozenset()
    accelerations: Mapping[str, Vec3] = field(default_factory=dict)
    headings: Mapping[str, float] = field(default_factory=dict)


# ---------------------------------------------------------------------------
# The PSL sentence, parsed (the director's input)
# ---------------------------------------------------------------------------


class ShotSize(enum.Enum):
    """Shot sizes of the PSL, tightest first."""

    ECU = "ECU"  # extreme close-up
    BCU = "BCU"  # big close-up
    CU = "CU"  # close-up
    MCU = "MCU"  # medium close-up
    MS = "MS"  # medium shot
    MLS = "MLS"  # medium long shot
    FS = "FS"  # full shot
    LS = "LS"  # long shot
    ELS = "ELS"  # extreme long shot


class Profile(enum.Enum):
    """Which side of the subject the camera sees (PSL profile angles)."""

    FRONT = "front"
    THREE_QUARTER_LEFT = "34left"
    LEFT = "left"
    THREE_QUARTER_BACK_LEFT = "34backleft"
    BACK = "back"
    THREE_QUARTER_BACK_RIGHT = "34backright"
    RIGHT = "right"
    THREE_QUARTER_RIGHT = "34right"


class VerticalAngle(enum.Enum):
    """Camera elevation class seen from the subject (PSL camera angles)."""

    EYE_LEVEL = "eye-level"
    HIGH = "high"
    LOW = "low"


class ScreenX(enum.Enum):
    """Horizontal screen positions of the PSL."""

    LEFT = "screenleft"
    CENTER = "screencenter"
    RIGHT = "screenright"


class ScreenY(enum.Enum):
    """Vertical screen positions (our extension: screentop / screenbottom)."""

    TOP = "screentop"
    CENTER = "screenmiddle"
    BOTTOM = "screenbottom"


class Transition(enum.Enum):
    """How the shot begins relative to the previous one."""

    CUT = "cut"  # the camera is moved as fast as is safe; framing may be lost on the way
    CONTINUOUS = "continuous"  # a camera movement: framing is kept along the way


class MovementKind(enum.Enum):
    """PSL camera movements. For a drone each is a transition between compositions."""

    HOLD = "hold"
    PAN = "pan"
    TILT = "tilt"
    DOLLY = "dolly"
    TRACK = "track"
    CRANE = "crane"
    ZOOM = "zoom"


@dataclass(frozen=True)
class Movement:
    """A camera movement with its optional direction (left, right, in, out, up, down)."""

    kind: MovementKind
    direction: str | None = None
    column: int = 0


@dataclass(frozen=True)
class Located:
    """A value with the 1-based column of the word that gave it, for conflict messages."""

    value: object
    column: int
    text: str


@dataclass(frozen=True)
class SubjectTerm:
    """One subject of a composition, with the modifiers written after its name.

    Modifiers are tuples so the director sees every one that was written, in sentence
    order, and can drop the later of two that conflict (PSL's conflict rule).
    """

    name: str
    column: int
    profiles: tuple[Located, ...] = ()  # Located(Profile)
    screens_x: tuple[Located, ...] = ()  # Located(ScreenX)
    screens_y: tuple[Located, ...] = ()  # Located(ScreenY)
    angles: tuple[Located, ...] = ()  # Located(VerticalAngle)
    sizes: tuple[Located, ...] = ()  # Located(ShotSize), a per-subject size ("CU Marty MCU Lou")


@dataclass(frozen=True)
class Composition:
    """One framing: a size, one or more subjects, an optional angle and OTS partner."""

    size: Located  # Located(ShotSize)
    subjects: tuple[SubjectTerm, ...]
    angles: tuple[Located, ...] = ()  # Located(VerticalAngle), composition-wide
    over_shoulder: Located | None = None  # Located(str): the subject whose shoulder is in front


@dataclass(frozen=True)
class Shot:
    """A parsed PSL sentence: what the director asked for, before defaults and conflicts.

    ``compositions`` has more than one element for a moving shot (``... pan to ...``); the
    last one is where the shot ends. ``duration_s`` (s) and ``speed_mps`` (m/s) are our
    extension (``in 6s``, ``at 0.8 m/s``).
    """

    text: str
    compositions: tuple[Composition, ...]
    transition: Transition = Transition.CONTINUOUS
    movements: tuple[Movement, ...] = ()
    duration_s: float | None = None
    speed_mps: float | None = None
    timing: tuple[Located, ...] = ()  # Located("duration" | "speed"), in sentence order

    @property
    def final(self) -> Composition:
        """The composition the shot ends on."""
        return self.compositions[-1]


# ---------------------------------------------------------------------------
# Exact specifications and goals
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SubjectSpec:
    """Exact visual properties of one subject after defaults and conflict rules.

    ``profile`` (rad) is the camera bearing from the subject relative to its heading
    (0 = front, +pi/2 = its left side); ``None`` means "free" (the placement chooses).
    ``screen`` is where its reference point must land, normalized screen coordinates.
    """

    name: str
    screen: tuple[float, float]
    profile: float | None = None
    profile_label: str = ""
    #: False when the profile is the director's default (a one-subject shot the sentence
    #: gave no profile): the crew planner may then turn the camera round the subject
    profile_given: bool = True


@dataclass(frozen=True)
class ShotSpec:
    """What the framing must achieve, with exact values (paper, section 4.1).

    ``framed_height`` (m) is the vertical extent of the frame at the main (first)
    subject's depth; ``elevation`` (rad) the vertical angle of the camera seen from the
    subject (positive = camera above, looking down). ``warnings`` lists every constraint
    the director dropped or defaulted and why.
    """

    size: ShotSize
    framed_height: float
    subjects: tuple[SubjectSpec, ...]
    elevation: float
    transition: Transition = Transition.CONTINUOUS
    duration_s: float | None = None
    speed_mps: float | None = None
    drone: str | None = None
    over_shoulder: str | None = None
    shoulder_distance: float = 1.3
    elevation_given: bool = False
    warnings: tuple[str, ...] = ()
    text: str = ""

    @property
    def main(self) -> SubjectSpec:
        """The first-named subject: the one the size applies to."""
        return self.subjects[0]


@dataclass(frozen=True)
class CameraGoal:
    """Where the camera should be at time ``t`` (s): position (m), yaw and camera pitch (rad).

    ``framing`` carries the visual properties the goal realises (the planner's blend).
    """

    t: float
    position: Vec3
    yaw: float
    camera_pitch: float
    framing: object = None


@dataclass(frozen=True)
class NavSetpoint:
    """What the navigator asks of the controller: position (m), velocity (m/s), course (rad)."""

    t: float
    position: Vec3
    velocity: Vec3
    course: float


@dataclass(frozen=True)
class AttitudeCommand:
    """What the controller asks of the autopilot at time ``t`` (s): the generic controls.

    ``roll`` and ``pitch`` (rad) in aviation usage about the heading ``yaw``: roll positive
    puts the right side down, pitch positive puts the nose up (so forward flight is a
    negative pitch); both autopilots turn the thrust vector to this attitude's first, so
    the tilt acts in the frame of ``yaw``, whatever the drone's yaw is at that moment.
    ``yaw`` (rad, ENU, CCW from east) the absolute heading for the autopilot's attitude loop
    to track, or None to keep the last one sent (never integrated from a rate: a target
    integrated on the ground drifts from the real yaw). ``yaw_rate`` (rad/s, CCW seen from
    above) the body yaw-rate feed-forward sent with it (0: none). ``climb_rate`` (m/s, up
    positive) for autopilots that close the vertical loop (ArduPilot's default); ``thrust``
    (normalized collective, 0..1) for those that take thrust (PX4, ArduPilot with
    GUID_OPTIONS bit 3).
    """

    t: float
    roll: float
    pitch: float
    yaw_rate: float
    climb_rate: float
    thrust: float | None = None
    yaw: float | None = None


@dataclass(frozen=True)
class VehicleStatus:
    """What the driver reports at time ``t`` (s, the ground station's monotonic clock).

    ``battery`` as a fraction [0, 1] or None; ``attitude`` q_ENU<-FLU (w, x, y, z);
    ``link_ok`` False once heartbeats have stopped for the link-loss timeout.
    """

    t: float
    armed: bool
    mode: str
    battery: float | None
    attitude: Quat
    link_ok: bool
    voltage: float | None = None  # V
    autopilot: str = ""  # "ardupilot" | "px4" | ""
    system_status: int = 0  # MAV_STATE
    attitude_target: Quat | None = None  # the autopilot's echo, q_ENU<-FLU
    landed: bool | None = None
    #: on the ground and disarmed, confirmed by a heartbeat (or EXTENDED_SYS_STATE) newer
    #: than the last arm or land command (drivers/vehicle.py Vehicle.landed_disarmed)
    landed_disarmed: bool = False
    #: the gimbal's own report (GIMBAL_DEVICE_ATTITUDE_STATUS), or None: what the camera
    #: really does, not what it was asked
    gimbal: "GimbalAttitude | None" = None


@dataclass(frozen=True)
class GimbalAttitude:
    """A gimbal's reported attitude at ``t`` (s, station clock): ``pitch`` (rad, above the
    horizon), ``roll`` (rad) and ``yaw`` (rad, CCW): relative to the vehicle's heading when
    ``yaw_in_vehicle_frame``, else ENU (CCW from east)."""

    t: float
    pitch: float
    roll: float
    yaw: float
    yaw_in_vehicle_frame: bool = True
