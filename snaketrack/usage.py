"""What every verb's command line shares: the usage error each verb exits 2 on, and docstrings as help.

Every verb module (``deploy``, ``servos``, ``calibrate``, ``train``, ...) imports these from here, not
from the dispatcher :mod:`snaketrack.cli`, which imports the verbs.
"""

from __future__ import annotations

import re


class UsageError(ValueError):
    """A command's arguments are wrong; the message says what to do. Each verb exits 2 on it."""


def plain_help(doc: str) -> str:
    """A module docstring as terminal help: its reStructuredText markup removed (``x`` and :mod:`x` become
    x, a closing "::" becomes ":", "Usage::" becomes "examples:")."""
    text = re.sub(r":\w+:`~?([^`]+)`", r"\1", doc)
    text = text.replace("``", "")
    text = re.sub(r"^([ \t]*)Usage::[ \t]*$", r"\1examples:", text, flags=re.M)
    return re.sub(r"::[ \t]*$", ":", text, flags=re.M)
