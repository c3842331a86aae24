"""Target tracks and the target's pace along them.

A :class:`Track` is a polyline in the track frame, starting at the origin heading along +x with a straight
segment. The env places the track's origin 4 m ahead of the robot's head. Tracks are made by name from
:data:`TRACKS`; add your own with :func:`register_track`.

The target's arc-length position along the track is advanced by a :class:`TargetPacer`:

- ``constant``: the target moves at its speed whatever the robot does (the strict measure of tracking);
- ``authors``: the authors' rule (docs/reference.md section 6): the target advances only while the head is
  2 to 6 m away, waits while the robot is more than 6 m behind, and is pushed ahead to stay 2 m away when
  the robot comes closer. Training and the paper's evaluation protocol use this one.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from snaketrack.task import TASK

TARGET_SPEED = TASK.target_speed_m_s
"""The paper's target speed v_t (m/s)."""


class Track:
    """A polyline path. Positions in m, headings in rad (0 along +x, counter-clockwise positive)."""

    def __init__(self, name: str, points: np.ndarray):
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2 or len(points) < 2:
            raise ValueError(f"track {name!r}: points must have shape (N >= 2, 2), got {points.shape}")
        seg = np.diff(points, axis=0)
        seg_len = np.linalg.norm(seg, axis=1)
        keep = np.concatenate([[True], seg_len > 1e-9])
        self.name = name
        self.points = points[keep]
        seg = np.diff(self.points, axis=0)
        self._seg_len = np.linalg.norm(seg, axis=1)
        self._seg_heading = np.arctan2(seg[:, 1], seg[:, 0])
        self._cum = np.concatenate([[0.0], np.cumsum(self._seg_len)])
        # The same values as plain floats for pose(), which runs a few times per control step: per segment
        # its start point (m), arc length at its start (m), heading (rad) and (cos, sin) of the heading.
        self._seg_start = self.points[:-1].tolist()
        self._seg_cum = self._cum[:-1].tolist()
        self._seg_heading_list = self._seg_heading.tolist()
        self._seg_dir = [(math.cos(h), math.sin(h)) for h in self._seg_heading_list]

    @property
    def length(self) -> float:
        """Length of the polyline (m). Beyond it the track goes on straight along its last heading."""
        return float(self._cum[-1])

    def pose(self, s: float) -> tuple[np.ndarray, float]:
        """Position (2,) and heading (rad) at arc length `s` (m) from the start."""
        s = max(0.0, float(s))
        # the segment holding s: the last one starting at or before it (the last one beyond the end)
        i = max(bisect.bisect_right(self._seg_cum, s) - 1, 0)
        (x0, y0), (c, sn) = self._seg_start[i], self._seg_dir[i]
        along = s - self._seg_cum[i]
        return np.array([x0 + along * c, y0 + along * sn]), self._seg_heading_list[i]


def _polyline_from_headings(lengths, headings) -> np.ndarray:
    steps = np.stack([np.cos(headings), np.sin(headings)], axis=1) * np.asarray(lengths)[:, None]
    return np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])


def line_track(seed: int | None = None, length: float = 200.0) -> Track:
    """A straight line along +x."""
    return Track("line", np.array([[0.0, 0.0], [length, 0.0]]))


def wave_track(
    seed: int | None = None,
    straight: float = 5.0,
    amplitude: float = 5.0,
    wavenumber: float = 0.2,
    length: float = 200.0,
) -> Track:
    """Straight for `straight` m, then y = amplitude * sin(wavenumber * (x - straight)) (the authors' wave)."""
    x = np.concatenate([[0.0], np.linspace(straight, straight + length, int(length / 0.1) + 1)])
    y = np.where(x <= straight, 0.0, amplitude * np.sin(wavenumber * (x - straight)))
    return Track("wave", np.stack([x, y], axis=1))


def zigzag_track(
    seed: int | None = None, straight: float = 5.0, turn_deg: float = 60.0, leg: float = 10.0, legs: int = 30
) -> Track:
    """Straight for `straight` m, then legs of `leg` m joined by alternating abrupt turns of `turn_deg`.

    The legs head +-turn_deg/2 from +x, so the path zigzags about the x axis; the first leg is half as
    long so that the zigzag is centred on the line of the straight start.
    """
    half = np.radians(turn_deg) / 2
    headings = [0.0] + [half if k % 2 == 0 else -half for k in range(legs)]
    lengths = [straight, leg / 2] + [leg] * (legs - 1)
    return Track("zigzag", _polyline_from_headings(np.array(lengths), np.array(headings)))


def random_track(
    seed: int | None = None, segments: int = 15, segment_length: float = 5.0, max_turn_deg: int = 60
) -> Track:
    """Straight segments joined by abrupt turns of an integer number of degrees in [-max, max], seeded.

    The first segment is straight ahead; each following one turns from the previous heading.
    """
    rng = np.random.default_rng(seed)
    turns = np.radians(rng.integers(-max_turn_deg, max_turn_deg, endpoint=True, size=segments - 1))
    headings = np.concatenate([[0.0], np.cumsum(turns)])
    return Track("random", _polyline_from_headings(np.full(segments, segment_length), headings))


def mixed_track(seed: int | None = None) -> Track:
    """A training track of a random kind and shape, seeded: a random polyline (half of the seeds), a sine
    wave or a zigzag whose sizes are drawn away from the test tracks' (amplitude 2-4 or 5.5-6.5 m,
    wavenumber 0.1-0.15 or 0.24-0.28 /m; legs 6-8 or 12-16 m, turns 40-55 or 65-80 deg), so that a policy meets
    continuous curves and regular abrupt turns in training without seeing the test tracks themselves."""
    rng = np.random.default_rng(seed)
    kind = rng.choice(["random", "random", "wave", "zigzag"])

    def away(a, b, c, d):  # uniform on [a, b] or [c, d]
        return float(rng.uniform(a, b) if rng.random() < 0.5 else rng.uniform(c, d))

    if kind == "wave":
        track = wave_track(amplitude=away(2, 4, 5.5, 6.5), wavenumber=away(0.1, 0.15, 0.24, 0.28))
    elif kind == "zigzag":
        track = zigzag_track(turn_deg=away(40, 55, 65, 80), leg=away(6, 8, 12, 16))
    else:
        track = random_track(int(rng.integers(2**31)))
    track.name = f"mixed:{track.name}"
    return track


def sharp_track(seed: int | None = None) -> Track:
    """Held out: a random polyline of 4-m segments with turns of up to 90 deg, seeded (the test tracks' turn
    at most 60 deg every 5 m)."""
    track = random_track(seed, segments=40, segment_length=4.0, max_turn_deg=90)
    track.name = "sharp"
    return track


def tight_wave_track(seed: int | None = None) -> Track:
    """Held out: a sine wave of 3 m amplitude and wavenumber 0.35 /m, its bends about 2.5x as sharp as the
    test wave's (curvature radius at the crests 2.7 m against 5 m)."""
    track = wave_track(amplitude=3.0, wavenumber=0.35, length=300.0)
    track.name = "tight_wave"
    return track


def circle_track(seed: int | None = None, radius: float = 8.0, turns: float = 4.0) -> Track:
    """Held out: straight for 5 m, then round a circle of `radius` m to the left, `turns` times: a target
    that is never straight ahead for long."""
    t = np.linspace(0.0, 2 * np.pi * turns, int(2 * np.pi * turns * radius / 0.1) + 1)
    arc = np.stack([5.0 + radius * np.sin(t), radius * (1.0 - np.cos(t))], axis=1)
    return Track("circle", np.vstack([[0.0, 0.0], arc]))


TrackFactory = Callable[[int | None], Track]
TRACKS: dict[str, TrackFactory] = {}
"""Track factories by name; each takes a seed (used by random tracks) and returns a Track."""


def register_track(name: str, factory: TrackFactory) -> None:
    """Make `factory(seed) -> Track` available by `name` (to the env, eval and deploy)."""
    TRACKS[name] = factory


for _name, _factory in (
    ("line", line_track),
    ("wave", wave_track),
    ("zigzag", zigzag_track),
    ("random", random_track),
    ("mixed", mixed_track),
    ("sharp", sharp_track),
    ("tight_wave", tight_wave_track),
    ("circle", circle_track),
):
    register_track(_name, _factory)

HELDOUT_TRACKS = ("sharp", "tight_wave", "circle")
"""Tracks no training, selection or tuning in this project uses: sharper turns and tighter curves than the
test tracks'. Reported apart from the validation tracks (``snaketrack eval --tracks sharp tight_wave
circle --steps 6000``)."""

TEST_TRACKS = ("line", "wave", "zigzag", "random")
"""The paper's four test tracks, in its order."""


def make_track(name: str, seed: int | None = None) -> Track:
    """The track called `name`, built with `seed`. Raises ValueError naming the known tracks."""
    if name not in TRACKS:
        raise ValueError(f"unknown track {name!r}; known tracks: {', '.join(sorted(TRACKS))}")
    return TRACKS[name](seed)


PACES = ("constant", "authors")


@dataclass(frozen=True)
class PaceRule:
    """How the target moves along its track."""

    mode: str = "authors"
    """"constant" or "authors" (see the module docstring)."""
    speed: float = TARGET_SPEED
    """Target speed along the track (m/s)."""
    d_min: float = TASK.pace_band_m[0]
    """authors: closer than this (m) the target is pushed ahead."""
    d_max: float = TASK.pace_band_m[1]
    """authors: farther than this (m) the target waits."""

    def __post_init__(self):
        if self.mode not in PACES:
            raise ValueError(f"unknown target pace {self.mode!r}; choose one of {PACES}")


@dataclass(frozen=True)
class SpeedProfile:
    """A target that stops, starts and changes pace: piecewise-constant speeds over time.

    ``starts_s[k]`` (s, increasing, the first 0) is when speed ``speeds_m_s[k]`` (m/s, >= 0; 0 is a stop)
    begins; the last speed holds to the end of the episode.
    """

    starts_s: tuple[float, ...]
    speeds_m_s: tuple[float, ...]

    def __post_init__(self):
        if len(self.starts_s) != len(self.speeds_m_s) or not self.starts_s or self.starts_s[0] != 0.0:
            raise ValueError("a speed profile needs one start time per speed, the first at 0 s")
        if any(b <= a for a, b in zip(self.starts_s, self.starts_s[1:], strict=False)):
            raise ValueError(f"speed profile start times must increase, got {self.starts_s}")
        if any(not math.isfinite(v) or v < 0 for v in self.speeds_m_s):
            raise ValueError(f"speed profile speeds must be finite and >= 0 m/s, got {self.speeds_m_s}")

    def speed_at(self, t_s: float) -> float:
        """The target's speed (m/s) at time `t_s` (s) since the episode started."""
        k = bisect.bisect_right(self.starts_s, t_s) - 1
        return self.speeds_m_s[max(k, 0)]

    @classmethod
    def constant(cls, speed_m_s: float) -> SpeedProfile:
        return cls((0.0,), (float(speed_m_s),))


def draw_speed_profile(
    rng: np.random.Generator,
    speed_m_s: tuple[float, float],
    segment_s: tuple[float, float],
    stop_share: float,
    duration_s: float,
) -> SpeedProfile:
    """Random pace changes over `duration_s` seconds: segments of U(segment_s) seconds, each a stop with
    probability `stop_share`, else a speed drawn from U(speed_m_s) m/s."""
    starts, speeds, t = [], [], 0.0
    while t < duration_s:
        starts.append(t)
        stop = rng.random() < stop_share
        speeds.append(0.0 if stop else float(rng.uniform(*speed_m_s)))
        t += float(rng.uniform(*segment_s))
    return SpeedProfile(tuple(starts), tuple(speeds))


def start_point(head_xy, distance_m: float, bearing_rad: float = 0.0) -> np.ndarray:
    """Where the target starts (world xy, m, shape (2,)): `distance_m` from the head `head_xy` and
    `bearing_rad` off the +x axis, the heading of a straight robot at reset (+ left, counter-clockwise)."""
    return np.asarray(head_xy, float) + distance_m * np.array([np.cos(bearing_rad), np.sin(bearing_rad)])


class TargetPacer:
    """The target's arc-length position along a track, advanced once per control step.

    The rule's ``speed`` is the target's pace unless a :class:`SpeedProfile` is given, which then sets the
    speed at every moment (the rule's mode still decides whether the target waits or is pushed ahead).
    """

    def __init__(
        self,
        track: Track,
        origin: np.ndarray,
        rule: PaceRule = PaceRule(),
        profile: SpeedProfile | None = None,
    ):
        self.track = track
        self.origin = np.asarray(origin, dtype=np.float64)
        self.rule = rule
        self.profile = profile
        self.s = 0.0
        self.t = 0.0

    def pose(self) -> tuple[np.ndarray, float]:
        """Target position (2,) in the world frame (m) and heading (rad)."""
        p, h = self.track.pose(self.s)
        return self.origin + p, h

    def speed(self) -> float:
        """The pace (m/s) the target moves at from now: the rule's, or the profile's at the pacer's time."""
        return self.rule.speed if self.profile is None else self.profile.speed_at(self.t)

    def advance(self, dt: float, head_xy: np.ndarray) -> None:
        """Move the target for `dt` seconds given the robot head's position (2,) in m."""
        rule = self.rule
        speed = self.speed()
        self.t = round(self.t + dt, 9)  # whole control periods stay exact: a pace change lands on its tick
        step = speed * dt
        if rule.mode == "constant":
            self.s += step
            return
        if self._distance_to(head_xy) > rule.d_max:
            return
        self.s += step
        # pushed ahead: advance in small increments until it is d_min away again (bounded)
        for _ in range(200):
            if self._distance_to(head_xy) >= rule.d_min:
                break
            self.s += 0.01

    def _distance_to(self, xy: np.ndarray) -> float:
        """Distance (m) from the target to the point `xy` (2,) in m: ``np.linalg.norm`` of the difference,
        computed as norm computes it for a vector (the square root of its dot product with itself) without
        norm's Python overhead, so the result is the same to the bit."""
        delta = self.pose()[0] - xy
        return math.sqrt(delta.dot(delta))
