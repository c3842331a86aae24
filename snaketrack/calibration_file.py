"""The calibration file: a camera's colour model with where, when and from what it was made (TOML).

Format version 4::

    format = "snaketrack-colour-calibration"
    version = 4

    [colour_model]            # the per-pixel target classifier (OpenCV HSV units)
    kind = "hsv-box"          # "hsv-box" (snaketrack.colour_model.ColourModel) or "colour-table" (ColourLut)
    hue_low = 172             # hue window [hue_low, hue_high] in OpenCV units (0-179, 2 deg each);
    hue_high = 8              #   hue_low > hue_high wraps through 0 (red)
    min_saturation = 120      # 0-255
    min_value = 25            # 0-255; for a colour table these four are its gate

    [colour_table]            # only for kind = "colour-table"
    sv_step = 8               # saturation and value units per cell
    cells = 5120              # target cells (a check on data)
    data = "eJzt..."          # base64 of zlib of the bits of ColourLut.table (numpy.packbits, C order)

    [choice]
    reason = "the HSV box is enough: ..."   # why this kind (the report's words)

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
    labels = "masks:shots"    # optional: where the ball's labels came from ("masks:DIR", "labels:FILE")

    [separation]              # Separation (made by snaketrack.calibration.fit), shares in [0, 1]
    measured_against = "labels"   # or "detection" (the tool's own), or "labels and detection"
    target_found = 0.99       # of the target's inner pixels, pooled over frames
    background_taken = 0.0    # of the background pixels, pooled
    worst_frame_target_found = 0.97
    worst_frame_background_taken = 0.0004
    held_out_target_found = 0.98  # cross-validation: each group of frames scored by a fit without it
    held_out_background_taken = 0.0001
    held_out_frames = 24
    disc_band_low = 0.975     # with point or box labels: found with the fitted discs 0.5 px smaller ...
    disc_band_high = 0.992    # ... or larger (nan with masks)
    ...

A reader refuses an unknown version and any unknown field, since a field it does not know
could change what the colour model means. Version 3 files (no disc band) and version 2 files (an
HSV box, no choice, no held-back figures) are read as they are. Version 1 files held a redness threshold and full scale (the row was red intensity,
which confounds light with distance); they are refused with a message that says how to recalibrate.
"""

from __future__ import annotations

import base64
import dataclasses
import functools
import math
import zlib
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import tomli_w

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: same API from the tomli backport
    import tomli as tomllib

import numpy as np

from snaketrack.colour_model import Classifier, ColourLut, ColourModel

FORMAT = "snaketrack-colour-calibration"
VERSION = 4
READS = (2, 3, 4)
"""Format versions this reader takes."""
KINDS = ("hsv-box", "colour-table")
"""The classifier kinds a file may hold: :class:`ColourModel`, :class:`ColourLut`."""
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
    labels: str | None = None
    """Where the user's labels of the ball came from ("masks:DIR", "labels:FILE"), if any."""


@dataclass(frozen=True)
class Separation:
    """How well the classifier separates target from background on the frames it was fitted to, and on
    frames held back from the fit.

    Target pixels are the target's inner pixels (fully covered: the ball's edge, which it only partly
    covers, is left out); background is everything beyond a ring around the target. Where the target is
    comes from the user's labels or from the tool's own detection: ``measured_against`` says which.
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
    measured_against: str = "detection"
    """"labels" (the user's), "detection" (the tool's own: figures only as good as it) or both mixed."""
    held_out_target_found: float = float("nan")
    """Cross-validation: share of target pixels found on frames held back from the fit, pooled (NaN: no
    frame could be held back)."""
    held_out_background_taken: float = float("nan")
    """Cross-validation: share of background taken on held-back frames, pooled."""
    held_out_frames: int = 0
    """Frames scored held back."""
    disc_band_low: float = float("nan")
    """With point or box labels the target is the ball's disc fitted to the frame: the lowest pooled share
    of target pixels found, with the discs as fitted or with every disc's radius half a pixel smaller or
    larger (NaN: no fitted disc)."""
    disc_band_high: float = float("nan")
    """... and the highest. How far the figure depends on the discs' precision."""


@dataclass(frozen=True)
class ModelChoice:
    """Which kind of classifier a calibration chose and why."""

    kind: str
    """One of KINDS."""
    reason: str
    """In words, with the figures that decided."""


@dataclass(frozen=True)
class Calibration:
    """Contents of one calibration file."""

    colour_model: Classifier
    camera: CameraInfo
    made: Provenance
    separation: Separation
    version: int = VERSION
    choice: ModelChoice | None = None
    """Why this kind of classifier (None in version 2 files)."""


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
    if cal.made.labels is not None:
        made["labels"] = cal.made.labels
    model = cal.colour_model
    gate = model.gate if isinstance(model, ColourLut) else model
    doc = {"format": FORMAT, "version": VERSION}
    doc["colour_model"] = {"kind": KINDS[isinstance(model, ColourLut)], **dataclasses.asdict(gate)}
    if isinstance(model, ColourLut):
        bits = np.packbits(np.ascontiguousarray(model.table).reshape(-1))
        doc["colour_table"] = {
            "sv_step": model.sv_step,
            "cells": model.cells,
            "data": base64.b64encode(zlib.compress(bits.tobytes(), 9)).decode("ascii"),
        }
    if cal.choice is not None:
        doc["choice"] = {"reason": cal.choice.reason}
    doc |= {
        "camera": dataclasses.asdict(cal.camera),
        "made": made,
        "separation": {  # six significant digits are plenty for a score and keep the file readable
            k: float(f"{v:.6g}") if isinstance(v, float) else v
            for k, v in dataclasses.asdict(cal.separation).items()
        },
    }
    return doc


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


_SEPARATION_SINCE = {"measured_against": 3, "held_out_target_found": 3, "held_out_background_taken": 3,
                     "held_out_frames": 3, "disc_band_low": 4, "disc_band_high": 4}  # fmt: skip
"""Separation fields newer than format version 2, with the version they came in."""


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
    if version not in READS:
        raise CalibrationFileError(
            f"{path}: calibration format version {version} is not supported (this snaketrack reads versions "
            f"{', '.join(map(str, READS))}); recalibrate with `snaketrack calibrate`"
        )
    tables = {"format", "version", "colour_model", "camera", "made", "separation"}
    if version >= 3:
        tables |= {"colour_table", "choice"}
    unknown = sorted(set(doc) - tables)
    if unknown:
        raise CalibrationFileError(f"{path}: unknown top-level fields {unknown} for format version {version}")

    box_fields = {f.name for f in dataclasses.fields(ColourModel)}
    cm = root.sub("colour_model", box_fields | ({"kind"} if version >= 3 else set()))
    kind = cm.text("kind") if version >= 3 else KINDS[0]
    if kind not in KINDS:
        raise cm.fail("kind", f"should be one of {list(KINDS)}, got {kind!r}")
    values = {f.name: cm.count(f.name) for f in dataclasses.fields(ColourModel)}
    try:
        model = ColourModel(**values)
    except ValueError as err:
        raise CalibrationFileError(f"{path}: bad [colour_model]: {err}") from None
    if kind == KINDS[1]:
        model = _read_table(root, model, path)
    elif "colour_table" in doc:
        raise CalibrationFileError(
            f"{path}: a [colour_table] with kind = {kind!r}; remove one or recalibrate"
        )
    choice = None
    if "choice" in doc:
        choice = ModelChoice(kind, root.sub("choice", {"reason"}).text("reason"))

    cam = root.sub("camera", {"name", "device", "width", "height"})
    camera = CameraInfo(cam.text("name"), cam.text("device"), cam.count("width", 1), cam.count("height", 1))

    made = root.sub(
        "made", {"utc", "by", "frame_count", "sources", "roi"} | ({"labels"} if version >= 3 else set())
    )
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
        labels=made.text("labels") if "labels" in made.table else None,
    )

    fields = [f for f in dataclasses.fields(Separation) if version >= _SEPARATION_SINCE.get(f.name, 2)]
    sep = root.sub("separation", {f.name for f in fields})
    sep_values = {}
    for f in fields:
        if f.name == "measured_against":
            sep_values[f.name] = sep.text(f.name)
        elif f.type in ("int", int):
            sep_values[f.name] = sep.count(f.name)
        elif (
            f.name.startswith(("held_out", "disc_band"))
            and isinstance(sep.table.get(f.name), float)
            and math.isnan(sep.table[f.name])
        ):
            sep_values[f.name] = float("nan")
        else:
            sep_values[f.name] = sep.number(f.name, 0.0, 1.0)
    return Calibration(model, camera, provenance, Separation(**sep_values), version, choice)


def _read_table(root: _Reader, gate: ColourModel, path: Path) -> ColourLut:
    """The [colour_table] of a colour-table file, checked against its gate and its cell count."""
    t = root.sub("colour_table", {"sv_step", "cells", "data"})
    step = t.count("sv_step", 1)
    if step not in (1, 2, 4, 8, 16, 32):
        raise t.fail("sv_step", f"should be a power of two up to 32, got {step}")
    bins = 256 // step
    shape = (gate.hue_width, bins, bins)
    try:
        bits = np.frombuffer(zlib.decompress(base64.b64decode(t.text("data"), validate=True)), np.uint8)
    except (ValueError, zlib.error):
        raise t.fail("data", "is not base64 of zlib-compressed bits") from None
    size = int(np.prod(shape))
    if bits.size != (size + 7) // 8:
        raise t.fail("data", f"holds {bits.size * 8} bits, the table {shape} needs {size}")
    table = np.unpackbits(bits)[:size].astype(bool).reshape(shape)
    if int(table.sum()) != t.count("cells"):
        raise t.fail("cells", f"says {t.table['cells']} target cells, the data holds {int(table.sum())}")
    return ColourLut(gate, table, step)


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
def default_colour_model() -> Classifier:
    """The colour model of the shipped simulated-camera calibration (read once, then cached)."""
    return default_calibration().colour_model
