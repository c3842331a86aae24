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


HELP_WIDTH = 100
"""Columns a help text fits in."""


def wrapped_help(doc: str, width: int = HELP_WIDTH) -> str:
    """A module docstring as a tyro description: :func:`plain_help`, each paragraph wrapped to `width`
    columns and every line indented by two spaces (tyro joins the lines of a paragraph that start with a
    letter, and keeps indented lines as they are). Indented blocks, such as examples, keep their lines."""
    import textwrap

    paragraphs = re.split(r"\n[ \t]*\n", plain_help(doc).strip("\n"))
    out = []
    for paragraph in paragraphs:
        lines = paragraph.splitlines()
        if all(line.startswith(" ") for line in lines) or any(
            line.lstrip().startswith("- ") for line in lines
        ):
            out.append("\n".join("  " + line.rstrip() for line in lines))
        else:
            out.append(textwrap.fill(" ".join(line.strip() for line in lines), width=width,
                                     initial_indent="  ", subsequent_indent="  "))  # fmt: skip
    return "\n\n".join(out)
