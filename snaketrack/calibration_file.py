"""The calibration file: a camera's colour model with where, when and from what it was made (TOML).

Format version 2::

    format = "snaketrack-colour-calibration"
    version = 2

    [colour_model]            # snaketrack.colour_model.ColourModel: the per-pixel target classifier (HSV)
    hue_low = 172             # hue window [hue_low, hue_high] in OpenCV units (0-179, 2 deg each);
    hue_high = 8              #   hue_low > hue_high wraps through 0 (red)
    min_saturation = 120      # 0-255
    min_value = 25            # 0-255

    [camera]
    name = "sim head_cam"     # free text: which camera this is
    device = "mujoco:head_cam"  # how it was opened: "images", "video:PATH", "cv2:INDEX", ...
    width = 160               # resolution the frames had (pixels)
    height = 100

    [made]
    utc = 2025-01-01T12:00:00Z  # when (TOML datetime, UTC)
    by = "snaketrack calibrate"
    frame_count = 24          # frames given
    sources = ["frames/*.png"]  # paths, globs or device the frames came from
    roi = [10, 20, 40, 30]    # optional: hand-given target region (x, y, w, h), pixels

    [separation]              # Separation (made by snaketrack.calibration.fit), shares in [0, 1]
    target_found = 0.99       # of the target's inner pixels, pooled over frames
    background_taken = 0.0    # of the background pixels, pooled
    worst_frame_target_found = 0.97
    worst_frame_background_taken = 0.0004
    ...

A reader of version 2 refuses any other version and any unknown field, since a field it does not know
could change what the colour model means. Version 1 files held a redness threshold and full scale (the row
was red intensity, which confounds light with distance); they are refused with a message that says how
to recalibrate.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import tomli_w

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: same API from the tomli backport
    import tomli as tomllib

from snaketrack.colour_model import ColourModel

FORMAT = "snaketrack-colour-calibration"
VERSION = 2
DEFAULT_SIM_PATH = Path(__file__).resolve().parent / "calibrations" / "default_sim.toml"
"""The shipped calibration of the simulated head camera (made by
:mod:`snaketrack.sim.make_default_calibration`)."""


class CalibrationFileError(ValueError):
    """A calibration file is missing, unreadable, of another version, or holds bad values."""


class CalibrationFileNotFound(CalibrationFileError, FileNotFoundError):
    """No calibration file at the given path."""


@dataclass(frozen=True)
class CameraInfo:
    """The camera a calibration belongs to."""

    name: str
    """Free text naming the camera."""
    device: str
    """How the frames were obtained: "images", "video:PATH", "cv2:INDEX", "mujoco:head_cam"."""
    width: int
    """Frame width (pixels)."""
    height: int
    """Frame height (pixels)."""


@dataclass(frozen=True)
class Provenance:
    """When and from what a calibration was made."""

    utc: datetime
    """Time of the calibration, timezone-aware UTC."""
    frame_count: int
    """Number of frames given to the fit."""
    sources: tuple[str, ...]
    """Paths, globs or device the frames came from."""
    by: str = "snaketrack calibrate"
    """Tool (and command) that made it."""
    roi: tuple[int, int, int, int] | None = None
    """Hand-given target region (x, y, w, h) in pixels, if any."""


@dataclass(frozen=True)
class Separation:
    """How well the classifier separates target from background on the frames it was fitted to.

    Target pixels are the detected target's inner pixels (fully covered: the ball's edge, which it only
    partly covers, is left out); background is everything beyond a ring around the target.
    """

    target_found: float
    """Share of target pixels the classifier takes as target, pooled over frames, in [0, 1]."""
    background_taken: float
    """Share of background pixels the classifier takes as target (wrongly), pooled, in [0, 1]."""
    worst_frame_target_found: float
    """The lowest per-frame share of target pixels found (over frames with inner pixels)."""
    worst_frame_background_taken: float
    """The highest per-frame share of background pixels taken."""
    target_pixels: int
    background_pixels: int
    frames_used: int
    """Frames in which a target was found and which went into the fit."""
    frames_total: int
    frames_below_bar: int
    """Frames used that on their own find less of the target or take more of the background than the bar
    (95% and 0.1% by default)."""


@dataclass(frozen=True)
class Calibration:
    """Contents of one calibration file."""

    colour_model: ColourModel
    camera: CameraInfo
    made: Provenance
    separation: Separation
    version: int = VERSION


def now_utc() -> datetime:
    """The current time, UTC, to the second."""
    return datetime.now(timezone.utc).replace(microsecond=0)


def to_toml_dict(cal: Calibration) -> dict:
    """The TOML document of a calibration, as a dict (for tomli-w)."""
    made = {
        "utc": cal.made.utc.astimezone(timezone.utc),
        "by": cal.made.by,
        "frame_count": cal.made.frame_count,
        "sources": list(cal.made.sources),
    }
    if cal.made.roi is not None:
        made["roi"] = list(cal.made.roi)
    return {
        "format": FORMAT,
        "version": cal.version,
        "colour_model": dataclasses.asdict(cal.colour_model),
        "camera": dataclasses.asdict(cal.camera),
        "made": made,
        "separation": {  # six significant digits are plenty for a score and keep the file readable
            k: float(f"{v:.6g}") if isinstance(v, float) else v
            for k, v in dataclasses.asdict(cal.separation).items()
        },
    }


def save_calibration(cal: Calibration, path: str | Path, overwrite: bool = False) -> Path:
    """Write `cal` to `path` (TOML). Refuses to replace an existing file unless overwrite=True.

    Raises:
        FileExistsError: the file exists and overwrite is False.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(
            f"{path} already exists; not overwriting it. Choose another path or pass overwrite=True "
            "(`--overwrite` on the command line)"
        )
    text = tomli_w.dumps(to_toml_dict(cal))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


class _Reader:
    """Typed access to one table of a parsed file, with errors that name the file and the field."""

    def __init__(self, path: Path, table: dict, prefix: str):
        self.path, self.table, self.prefix = path, table, prefix

    def fail(self, key: str, problem: str) -> CalibrationFileError:
        return CalibrationFileError(
            f"{self.path}: field '{self.prefix}{key}' {problem}. Fix the file or make a new one with "
            "`snaketrack calibrate`"
        )

    def get(self, key: str, kinds: tuple[type, ...], what: str, optional: bool = False):
        if key not in self.table:
            if optional:
                return None
            raise self.fail(key, "is missing")
        value = self.table[key]
        if isinstance(value, bool) and bool not in kinds or not isinstance(value, kinds):
            raise self.fail(key, f"should be {what}, got {value!r}")
        return value

    def number(self, key: str, lo: float = -math.inf, hi: float = math.inf) -> float:
        value = float(self.get(key, (int, float), "a number"))
        if not (lo <= value <= hi):
            raise self.fail(key, f"should be in [{lo:g}, {hi:g}], got {value:g}")
        return value

    def count(self, key: str, lo: int = 0) -> int:
        value = self.get(key, (int,), "a whole number")
        if value < lo:
            raise self.fail(key, f"should be at least {lo}, got {value}")
        return value

    def text(self, key: str) -> str:
        return self.get(key, (str,), "a string")

    def sub(self, key: str, allowed: set[str]) -> _Reader:
        table = self.get(key, (dict,), "a table")
        unknown = sorted(set(table) - allowed)
        if unknown:
            raise self.fail(
                key, f"has unknown fields {unknown} (this reader knows version {VERSION}: {sorted(allowed)})"
            )
        return _Reader(self.path, table, f"{self.prefix}{key}.")


_SEPARATION_FIELDS = {f.name for f in dataclasses.fields(Separation)}


def parse_calibration(doc: dict, path: str | Path = "<calibration>") -> Calibration:
    """Check and convert a parsed TOML document. Raises CalibrationFileError naming the field."""
    path = Path(path)
    root = _Reader(path, doc, "")
    fmt = doc.get("format")
    if fmt != FORMAT:
        raise CalibrationFileError(
            f"{path}: not a snaketrack colour calibration file (field 'format' is {fmt!r}, expected {FORMAT!r}); "
            "make one with `snaketrack calibrate`"
        )
    version = doc.get("version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise CalibrationFileError(f"{path}: field 'version' should be a whole number, got {version!r}")
    if version > VERSION:
        raise CalibrationFileError(
            f"{path}: calibration format version {version} is newer than this snaketrack reads ({VERSION}); "
            "upgrade snaketrack or recalibrate with this one"
        )
    if version == 1:
        raise CalibrationFileError(
            f"{path}: calibration format version 1 (a redness threshold and full scale) is no longer read: the "
            "policy's row is now the share of each cell the target covers, decided per pixel by a hue, "
            "saturation and value classifier, so light no longer passes for distance. Recalibrate this camera "
            "from pictures of the red ball: `snaketrack calibrate 'shots/*.png' --out "
            f"{path.name} --overwrite`"
        )
    if version != VERSION:
        raise CalibrationFileError(
            f"{path}: calibration format version {version} is not supported (this snaketrack reads version "
            f"{VERSION}); recalibrate with `snaketrack calibrate`"
        )
    unknown = sorted(set(doc) - {"format", "version", "colour_model", "camera", "made", "separation"})
    if unknown:
        raise CalibrationFileError(f"{path}: unknown top-level fields {unknown} for format version {VERSION}")

    cm = root.sub("colour_model", {f.name for f in dataclasses.fields(ColourModel)})
    values = {f.name: cm.count(f.name) for f in dataclasses.fields(ColourModel)}
    try:
        model = ColourModel(**values)
    except ValueError as err:
        raise CalibrationFileError(f"{path}: bad [colour_model]: {err}") from None

    cam = root.sub("camera", {"name", "device", "width", "height"})
    camera = CameraInfo(cam.text("name"), cam.text("device"), cam.count("width", 1), cam.count("height", 1))

    made = root.sub("made", {"utc", "by", "frame_count", "sources", "roi"})
    utc = made.get("utc", (datetime, str), "a UTC date-time such as 2025-01-01T12:00:00Z")
    if isinstance(utc, str):
        try:
            utc = datetime.fromisoformat(utc.replace("Z", "+00:00"))
        except ValueError:
            raise made.fail(
                "utc", f"should be an ISO date-time such as 2025-01-01T12:00:00Z, got {utc!r}"
            ) from None
    if utc.tzinfo is None:
        raise made.fail("utc", "has no time zone; write it in UTC with a trailing Z")
    sources = made.get("sources", (list,), "a list of strings")
    if not all(isinstance(s, str) for s in sources):
        raise made.fail("sources", f"should be a list of strings, got {sources!r}")
    roi = made.get("roi", (list,), "a list of 4 whole numbers [x, y, w, h]", optional=True)
    if roi is not None and (
        len(roi) != 4 or not all(isinstance(v, int) and not isinstance(v, bool) for v in roi)
    ):
        raise made.fail("roi", f"should be a list of 4 whole numbers [x, y, w, h], got {roi!r}")
    provenance = Provenance(
        utc=utc.astimezone(timezone.utc),
        frame_count=made.count("frame_count"),
        sources=tuple(sources),
        by=made.text("by"),
        roi=None if roi is None else tuple(roi),
    )

    sep = root.sub("separation", _SEPARATION_FIELDS)
    sep_values = {
        f.name: sep.count(f.name) if f.type in ("int", int) else sep.number(f.name, 0.0, 1.0)
        for f in dataclasses.fields(Separation)
    }
    return Calibration(model, camera, provenance, Separation(**sep_values), version)


def load_calibration(path: str | Path) -> Calibration:
    """Read and check a calibration file.

    Raises:
        CalibrationFileNotFound: no file at `path`.
        CalibrationFileError: not valid TOML, another format or version, or a missing or bad field
            (the message names the file and the field).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise CalibrationFileNotFound(
            f"{path}: no such calibration file; make one with `snaketrack calibrate --out {path}`"
        ) from None
    except OSError as err:
        raise CalibrationFileError(f"{path}: cannot read the calibration file ({err.strerror})") from None
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise CalibrationFileError(
            f"{path}: not valid TOML ({err}); fix it or make a new one with `snaketrack calibrate`"
        ) from None
    return parse_calibration(doc, path)


def default_calibration() -> Calibration:
    """The shipped calibration of the simulated head camera (:data:`DEFAULT_SIM_PATH`)."""
    return load_calibration(DEFAULT_SIM_PATH)


@functools.cache
def default_colour_model() -> ColourModel:
    """The colour model of the shipped simulated-camera calibration (read once, then cached)."""
    return default_calibration().colour_model
