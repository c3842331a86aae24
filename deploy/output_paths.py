"""Output files of the robot-side verbs, checked before anything runs: nothing recorded is overwritten unasked.

:func:`check_output_path` refuses (with a :class:`~snaketrack.usage.UsageError`, exit code 2) a path that is
a directory, one whose folder cannot be written, one with a suffix the writer does not know, and an existing
file unless ``overwrite`` is set; it creates nothing, so a refused run leaves every file as it was.
:func:`reserve_unique_path` gives a default name that no other run holds (two runs in the same second
included).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from snaketrack.usage import UsageError


def check_output_path(
    path: str | Path, flag: str, *, overwrite: bool, suffixes: tuple[str, ...] | None = None
) -> Path:
    """``path`` as a Path when the verb may write it; raises :class:`UsageError` naming ``flag`` otherwise.
    ``suffixes``: the file name endings the writer knows (e.g. ``(".rrd",)``); None: any."""
    path = Path(path)
    if suffixes is not None and not str(path).lower().endswith(tuple(s.lower() for s in suffixes)):
        raise UsageError(
            f"{flag} {path}: unknown file type {path.suffix or '(no suffix)'!r}; use one of "
            f"{', '.join(suffixes)}"
        )
    if path.is_dir():
        raise UsageError(
            f"{flag} {path} is a directory; give a file name, e.g. {path / ('run' + (suffixes or ('',))[0])}"
        )
    probe = path.parent if str(path.parent) else Path(".")
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise UsageError(f"{flag} {path}: {probe} is a file, not a folder; choose another path")
    problem = _cannot_create_in(probe)
    if problem:
        raise UsageError(f"{flag} {path} cannot be written ({problem} in {probe}); choose another path")
    if path.exists() or path.is_symlink():
        if not overwrite:
            raise UsageError(
                f"{flag} {path} already exists; not overwriting it. Pass --overwrite to replace it"
            )
        if not _can_open_for_writing(path):
            raise UsageError(
                f"{flag} {path} exists and cannot be written (no write permission); choose another path"
            )
    return path


def _cannot_create_in(folder: Path) -> str | None:
    """Why no file can be created in ``folder`` (tried with a probe file that is removed at once), or None.
    Tried rather than asked (``os.access``): root passes every permission check, but not a read-only or
    special file system."""
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".snaketrack-probe-"):
            pass
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    return None


def _can_open_for_writing(path: Path) -> bool:
    """``path`` (an existing file) opens for appending; nothing is written, so the file does not change."""
    try:
        with open(path, "ab"):
            pass
    except OSError:
        return False
    return True


def reserve_unique_path(path: str | Path) -> Path:
    """Create an empty file at ``path``, or at the first free one of ``<stem>-2<suffix>``, ``<stem>-3<suffix>``,
    ... (exclusive creation: two processes started in the same second never get the same name), and return
    it. The folder is created if needed. The caller writes the file (the recorder replaces the empty one)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = 1
    while True:
        candidate = path if n == 1 else path.with_name(f"{path.stem}-{n}{path.suffix}")
        try:
            os.close(os.open(candidate, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644))
            return candidate
        except FileExistsError:
            n += 1
