"""Every verb's --help: its own name in the usage line, and no reStructuredText markup."""

import re

import pytest

from snaketrack import cli, usage

MARKUP = re.compile(r"``|::\s*$|:(mod|class|func|meth|attr|data):`", re.M)


@pytest.mark.parametrize(
    "argv", [[verb, "--help"] for verb in cli.COMMANDS] + [["train", "--recipe", "x", "--help"]]
)
def test_help_names_the_verb_and_has_no_markup(argv, capsys):
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse-style verbs exit from --help
        code = exc.code
    assert code in (0, None)
    out = capsys.readouterr().out
    assert f"usage: snaketrack {argv[0]}" in out
    assert not MARKUP.search(out), MARKUP.search(out).group(0)


def test_plain_help_removes_the_markup():
    doc = "Usage::\n\n    snaketrack x\n\nSee :mod:`snaketrack.sim` and ``--seed``; a list::\n"
    assert usage.plain_help(doc) == "examples:\n\n    snaketrack x\n\nSee snaketrack.sim and --seed; a list:\n"
