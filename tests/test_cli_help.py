"""Every verb's --help: its own name in the usage line, a purpose, examples and exit codes, no markup, no
history (dates, attempt, round or issue numbers), and lines that fit 100 columns."""

import re

import pytest

from snaketrack import cli, usage

MARKUP = re.compile(r"``|::\s*$|:(mod|class|func|meth|attr|data):`", re.M)
HISTORY = re.compile(r"\battempt [0-9]|\bround [0-9]|\bissue [0-9]|\b20[0-9]{2}-[01][0-9]-[0-3][0-9]", re.I)
"""What belongs in CHANGELOG.md and commit bodies, not in help."""


def _help(verb: str, capsys) -> str:
    try:
        code = cli.main([verb, "--help"])
    except SystemExit as exc:  # argparse-style verbs exit from --help
        code = exc.code
    assert code in (0, None)
    return capsys.readouterr().out


@pytest.mark.parametrize("verb", sorted(cli.COMMANDS))
def test_help_names_the_verb_and_has_no_markup(verb, capsys):
    out = _help(verb, capsys)
    assert f"usage: snaketrack {verb}" in out
    assert not MARKUP.search(out), MARKUP.search(out).group(0)


@pytest.mark.parametrize("verb", sorted(cli.COMMANDS))
def test_help_has_examples_and_exit_codes_and_no_history(verb, capsys):
    out = _help(verb, capsys)
    assert re.search(r"^\s*examples:", out, re.M | re.I), "no examples section"
    assert re.search(r"exit codes?:", out, re.I), "no exit codes"
    found = HISTORY.findall(out)
    assert not found, found


@pytest.mark.parametrize("verb", sorted(cli.COMMANDS))
def test_help_lines_fit_100_columns(verb, capsys):
    long = [line for line in _help(verb, capsys).splitlines() if len(line) > 100]
    assert not long, long


def test_the_history_pattern_catches_what_it_should():
    for text in ("attempt 14", "Round 6", "issue 15's bar", "on 2026-12-18"):
        assert HISTORY.search(text), text
    for text in ("the paper's 49 inputs", "exit code 2", "seed 1"):
        assert not HISTORY.search(text), text


def test_plain_help_removes_the_markup():
    doc = "Usage::\n\n    snaketrack x\n\nSee :mod:`snaketrack.sim` and ``--seed``; a list::\n"
    assert (
        usage.plain_help(doc) == "examples:\n\n    snaketrack x\n\nSee snaketrack.sim and --seed; a list:\n"
    )
