"""Where the user says the ball is, per frame: a mask image, a point or a box.

Three sources, each read into one :class:`Label` per frame name:

- a folder of masks (:func:`read_mask_folder`): for frame ``shots/a.jpg`` the mask ``<folder>/a_mask.png``
  or ``<folder>/a.png`` (any image OpenCV reads, the frame's size; ball where it is brighter than 127).
  ``beside`` for the folder means each frame's own folder;
- a CSV file (:func:`read_labels_file`) with a header row and one row per frame: ``frame,x,y`` (a point
  on the ball) or ``frame,x,y,w,h`` (a box around it); a row may leave w and h empty for a point;
- a TOML file: one table per frame, ``["a.jpg"]`` with ``point = [x, y]`` or ``box = [x, y, w, h]``.

Coordinates are pixels from the top left, x to the right, y down. A frame is named by its file name
(``a.jpg``) or by the path as given on the command line. Every problem is a :class:`LabelError` whose
message names the file, the row or table and what to write instead.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib


class LabelError(ValueError):
    """A label source is missing, unreadable, malformed, or does not fit its frame."""


@dataclass(frozen=True, eq=False)
class Label:
    """Where the ball is in one frame. Exactly one of mask, point and box is given."""

    source: str
    """Where the label came from, for messages ("masks/a_mask.png", "labels.csv row 3")."""
    mask: np.ndarray | None = None
    """The ball's pixels, shape (H, W) bool."""
    point: tuple[float, float] | None = None
    """A pixel on the ball (x, y)."""
    box: tuple[int, int, int, int] | None = None
    """A box holding the ball (x, y, w, h), pixels."""

    @property
    def kind(self) -> str:
        return "mask" if self.mask is not None else "point" if self.point is not None else "box"

    def check(self, shape: tuple[int, int]) -> None:
        """Raise LabelError unless the label lies inside a frame of shape (H, W)."""
        h, w = shape
        if self.mask is not None and self.mask.shape != (h, w):
            raise LabelError(
                f"{self.source}: the mask is {self.mask.shape[1]}x{self.mask.shape[0]}, its frame {w}x{h}; "
                "give a mask of the frame's size"
            )
        if self.mask is not None and not self.mask.any():
            raise LabelError(f"{self.source}: the mask marks no pixel; mark the ball (white on black)")
        if self.point is not None and not (0 <= self.point[0] < w and 0 <= self.point[1] < h):
            raise LabelError(f"{self.source}: point {self.point} lies outside the {w}x{h} frame")
        if self.box is not None:
            x, y, bw, bh = self.box
            if bw <= 0 or bh <= 0 or x < 0 or y < 0 or x + bw > w or y + bh > h:
                raise LabelError(
                    f"{self.source}: box {self.box} (x, y, w, h) does not lie inside the {w}x{h} frame"
                )


def read_mask_folder(folder: str | Path, frame_paths: Sequence[str]) -> dict[str, Label]:
    """Masks for the frames that have one, keyed by the frame's path as given. ``folder == "beside"``
    looks in each frame's own folder."""
    out = {}
    if folder != "beside" and not Path(folder).is_dir():
        raise LabelError(
            f"--masks {folder}: no such folder; give the folder that holds <frame>_mask.png files"
        )
    for frame in frame_paths:
        p = Path(frame)
        where = p.parent if folder == "beside" else Path(folder)
        for candidate in (where / f"{p.stem}_mask.png", where / f"{p.stem}.png"):
            if candidate.is_file() and candidate.resolve() != p.resolve():
                img = cv2.imread(str(candidate), cv2.IMREAD_GRAYSCALE)
                if img is None:
                    raise LabelError(f"{candidate}: cannot read it as an image; write the mask as a PNG")
                out[frame] = Label(str(candidate), mask=img > 127)
                break
    return out


def _number(text: str, where: str, name: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise LabelError(f"{where}: {name} {text!r} is not a number") from None


def _read_csv(path: Path) -> dict[str, Label]:
    with path.open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows or [c.strip().lower() for c in rows[0][:3]] != ["frame", "x", "y"]:
        raise LabelError(
            f"{path}: the first row must be the header frame,x,y (a point) or frame,x,y,w,h (a box)"
        )
    out = {}
    for n, row in enumerate(rows[1:], start=2):
        if not row or not "".join(row).strip():
            continue
        where = f"{path} row {n}"
        cells = [c.strip() for c in row] + [""] * 2
        if len(row) < 3:
            raise LabelError(f"{where}: expected frame,x,y or frame,x,y,w,h, got {row!r}")
        name, x, y, w, h = cells[:5]
        if w or h:
            box = tuple(int(round(_number(v, where, k))) for v, k in ((x, "x"), (y, "y"), (w, "w"), (h, "h")))
            out[name] = Label(where, box=box)
        else:
            out[name] = Label(where, point=(_number(x, where, "x"), _number(y, where, "y")))
    return out


def _read_toml(path: Path) -> dict[str, Label]:
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise LabelError(f"{path}: not valid TOML ({err})") from None
    out = {}
    for name, table in doc.items():
        where = f'{path} ["{name}"]'
        if (
            not isinstance(table, dict)
            or len(set(table) & {"point", "box"}) != 1
            or set(table) - {"point", "box"}
        ):
            raise LabelError(f"{where}: expected a table with point = [x, y] or box = [x, y, w, h]")
        key, value = next(iter(table.items()))
        size = 2 if key == "point" else 4
        if (
            not isinstance(value, list)
            or len(value) != size
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        ):
            raise LabelError(f"{where}: {key} should be a list of {size} numbers, got {value!r}")
        if key == "point":
            out[name] = Label(where, point=(float(value[0]), float(value[1])))
        else:
            out[name] = Label(where, box=tuple(int(round(v)) for v in value))
    return out


def read_labels_file(path: str | Path) -> dict[str, Label]:
    """Points or boxes from a .csv or .toml file, keyed by the frame name written in it."""
    path = Path(path)
    if not path.is_file():
        raise LabelError(f"--labels {path}: no such file; give a .csv (frame,x,y[,w,h]) or .toml labels file")
    if path.suffix.lower() == ".csv":
        return _read_csv(path)
    if path.suffix.lower() == ".toml":
        return _read_toml(path)
    raise LabelError(f"--labels {path}: unknown kind of file; give a .csv or a .toml file")


def match_labels(labels: dict[str, Label], frame_paths: Sequence[str], source: str) -> list[Label | None]:
    """One label (or None) per frame, matched by the path as given or by the file name. Raises LabelError
    for a label that names no frame (a typo would otherwise leave that frame unlabelled silently)."""
    by_name: dict[str, int] = {}
    for i, p in enumerate(frame_paths):
        by_name.setdefault(p, i)
        by_name.setdefault(Path(p).name, i)
    out: list[Label | None] = [None] * len(frame_paths)
    for name, label in labels.items():
        if name not in by_name:
            raise LabelError(
                f"{label.source}: frame {name!r} is not among the frames given ({source}); "
                "name frames by their file name, e.g. " + Path(frame_paths[0]).name
            )
        out[by_name[name]] = label
    return out
