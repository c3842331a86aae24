"""A verb whose extra is not installed says which extra to install and exits 2, with no traceback."""

import sys

import pytest

from snaketrack import cli


@pytest.mark.parametrize(
    ("argv", "package", "extra"),
    [
        (["train", "--total-steps", "64"], "torch", "pip install torch==2.13.0 && pip install -e '.[train]'"),
        (
            ["export", "no_such_run/model.zip"],
            "torch",
            "pip install torch==2.13.0 && pip install -e '.[train]'",
        ),
    ],
)
def test_a_missing_training_package_names_the_extra(argv, package, extra, monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, package, None)  # `import torch` now raises ModuleNotFoundError
    monkeypatch.chdir(tmp_path)
    assert cli.main([*argv, *(["--run-dir", str(tmp_path / "run")] if argv[0] == "train" else [])]) == 2
    err = capsys.readouterr().err
    assert f"snaketrack {argv[0]}: needs the package {package!r}, which is not installed" in err
    assert extra in err and "Traceback" not in err
    assert not (tmp_path / "run").exists()


def test_the_message_names_each_extra():
    assert "[sim] extra: pip install -e '.[sim]'" in cli.missing_package_message("eval", "mujoco")
    assert "[inspect] extra" in cli.missing_package_message("inspect", "matplotlib.pyplot")
    assert cli.missing_package_message("deploy", "left_pad").endswith("which is not installed")


def test_another_missing_module_is_not_hidden(monkeypatch):
    def broken(argv):
        import no_such_module_of_ours  # noqa: F401

    monkeypatch.setitem(cli.COMMANDS, "broken", ("tests_broken_verb", "x"))
    monkeypatch.setitem(sys.modules, "tests_broken_verb", type(sys)("tests_broken_verb"))
    sys.modules["tests_broken_verb"].main = broken
    with pytest.raises(ModuleNotFoundError):
        cli.main(["broken"])
