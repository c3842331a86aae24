"""A write-ahead journal of the recording's per-tick scalars, so that a killed run loses at most about a tick.

The rerun recording is written in batches by a writer thread (``Recorder.batch_ticks`` rows per send, and
rerun's own batcher flushes about once a second): cheap and compact, but a process killed with SIGKILL
loses what was not flushed yet (up to a second of ticks). Flushing rerun every tick costs about 5x the
writer's time and 17x the file size, so instead :class:`TickJournal` appends each tick's scalars to a small
side file, ``<recording>.journal``, in the loop's thread as the tick is handed to the recorder: one
``os.write`` of about 1.3 KiB, no buffering in this process, so the kernel holds it even if the process is
killed the next instant (a power cut is another matter: nothing is fsynced). Memory stays flat: nothing is
kept. The recorder deletes the journal once the recording is closed with everything in it; a journal left
beside a recording means the run was killed, and :func:`read_journal` gives ``snaketrack inspect`` the ticks
the recording lacks.

Format: ``MAGIC``, one JSON line ``{"entities": [...]}``, then one record per tick: ``<iHd`` (tick, number
of entities, loop time in s), then per entity ``<BH`` (index into the header's list, width) and ``width``
float64 values. A record cut short by the kill is ignored.
"""

from __future__ import annotations

import json
import logging
import os
import struct
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

MAGIC = b"SNAKETRACK-TICKS 1\n"
_HEAD = struct.Struct("<iHd")
_ENTRY = struct.Struct("<BH")


def journal_path(recording: str | Path) -> Path:
    """The journal beside ``recording``: ``run.rrd`` -> ``run.rrd.journal``."""
    recording = Path(recording)
    return recording.with_name(recording.name + ".journal")


class TickJournal:
    """Appends ticks to ``path`` (created, replacing a stale one). ``entities``: the entity names a record
    may hold, in a fixed order (at most 255). Writing never raises into the loop: a failed write is logged
    once and the journal stops."""

    def __init__(self, path: str | Path, entities: tuple[str, ...]) -> None:
        if len(entities) > 255:
            raise ValueError(f"at most 255 entities, got {len(entities)}")
        self.path = Path(path)
        self._index = {name: i for i, name in enumerate(entities)}
        header = MAGIC + json.dumps({"entities": list(entities)}).encode() + b"\n"
        self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o644)
        self._write(header)

    def append(self, tick: int, time_s: float, scalars: dict[str, np.ndarray | float]) -> None:
        """One tick's scalars (entity -> number or 1-D array); entities not in the header are skipped."""
        if self._fd is None:
            return
        parts = []
        for name, value in scalars.items():
            i = self._index.get(name)
            if i is None:
                continue
            a = np.asarray(value, dtype="<f8").reshape(-1)
            parts.append(_ENTRY.pack(i, a.size) + a.tobytes())
        self._write(_HEAD.pack(int(tick), len(parts), float(time_s)) + b"".join(parts))

    def _write(self, data: bytes) -> None:
        try:
            os.write(self._fd, data)
        except OSError:
            log.exception("writing the tick journal %s failed; it stops", self.path)
            self.close()

    def close(self) -> None:
        """Close the file (kept on disk). Safe to call twice."""
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)

    def remove(self) -> None:
        """Close and delete the file: the recording holds everything. Safe to call twice."""
        self.close()
        self.path.unlink(missing_ok=True)


def read_journal(path: str | Path) -> list[tuple[int, float, dict[str, np.ndarray]]]:
    """The complete records of the journal at ``path``: (tick, loop time s, entity -> values), in file
    order. Raises ValueError for a file that is not a journal."""
    data = Path(path).read_bytes()
    if not data.startswith(MAGIC):
        raise ValueError(f"{path} is not a tick journal")
    end = data.index(b"\n", len(MAGIC))
    entities = json.loads(data[len(MAGIC) : end])["entities"]
    pos, records = end + 1, []
    while pos + _HEAD.size <= len(data):
        tick, count, t = _HEAD.unpack_from(data, pos)
        p = pos + _HEAD.size
        values: dict[str, np.ndarray] = {}
        try:
            for _ in range(count):
                i, width = _ENTRY.unpack_from(data, p)
                p += _ENTRY.size
                if p + 8 * width > len(data):
                    raise struct.error("cut short")
                values[entities[i]] = np.frombuffer(data, "<f8", width, p).copy()
                p += 8 * width
        except (struct.error, IndexError):
            break  # the record the kill cut short
        records.append((tick, t, values))
        pos = p
    return records
