"""The `snaketrack` command: one subcommand per job, each implemented where its layer lives.

Subcommand modules are imported only when run, so the robot-side install (no torch, no MuJoCo) can run
`deploy`, `inspect` and `calibrate` without the training stack.
"""

from __future__ import annotations

import importlib
import sys

COMMANDS: dict[str, tuple[str, str]] = {
    "deploy": ("snaketrack.deploy.deploy_cli", "run the control loop on the robot or the simulated robot"),
    "inspect": ("snaketrack.deploy.inspect_cli", "summarize a rerun recording, export CSV and plots"),
    "calibrate": (
        "snaketrack.calibration.calibrate_cli",
        "calibrate the camera's colour model for the red target",
    ),
    "eval": ("snaketrack.train.eval_cli", "evaluate controllers on the test tracks with the paper's metrics"),
    "train": ("snaketrack.train.train_cli", "train a PPO policy in the simulated env (one run)"),
    "recipe": ("snaketrack.train.recipe_cli", "run a recipe: the whole pipeline that makes a policy file"),
    "export": ("snaketrack.train.export", "export a trained checkpoint to one ONNX file"),
    "servos": (
        "snaketrack.hardware.servos_cli",
        "scan the CAN bus, read/write servo registers, zero, clear faults, enable/disable one servo",
    ),
}


EXTRA_OF_PACKAGE = {
    "torch": "train", "stable_baselines3": "train", "ray": "train", "pandas": "train", "onnxscript": "train",
    "mujoco": "sim", "gymnasium": "sim", "matplotlib": "inspect", "datafusion": "inspect",
}  # fmt: skip
"""The optional extra that installs each third-party package a verb may need (pyproject.toml)."""


def missing_package_message(verb: str, package: str | None) -> str:
    """What to tell a user whose `verb` needs `package`, which is not installed: the extra to install."""
    root = (package or "").split(".")[0]
    extra = EXTRA_OF_PACKAGE.get(root)
    if extra is None:
        return f"snaketrack {verb}: needs the package {package!r}, which is not installed"
    install = f"pip install -e '.[{extra}]'"
    if extra == "train":  # the CPU build of torch first: a plain install downloads a CUDA build
        install = f"pip install torch==2.13.0 && {install}"
    return (f"snaketrack {verb}: needs the package {package!r}, which is not installed; it comes with the "
            f"[{extra}] extra: {install}")  # fmt: skip


def _usage() -> str:
    lines = [
        "usage: snaketrack COMMAND [options]   (snaketrack COMMAND --help for its options and examples)",
        "       snaketrack --version",
        "",
        "commands:",
    ]
    lines += [f"  {name:<10} {text}" for name, (_, text) in COMMANDS.items()]
    return "\n".join(lines)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"snaketrack {version('snaketrack')}"
    except PackageNotFoundError:  # run from a source tree that was not installed
        from snaketrack import __version__

        return f"snaketrack {__version__}"


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except KeyboardInterrupt:  # Ctrl-C while a verb was still importing: nothing has started
        print("snaketrack: interrupted (Ctrl-C) during start-up; nothing was started", file=sys.stderr)
        return 2


def _main(argv: list[str] | None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    if argv[0] in ("-V", "--version"):
        print(_version())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"snaketrack: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module_name, _ = COMMANDS[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        print(missing_package_message(name, err.name), file=sys.stderr)
        return 2
    # verbs that leave their usage line to argparse/tyro show "snaketrack VERB", not the script's path
    sys.argv[0] = f"snaketrack {name}"
    try:
        return int(module.main(rest) or 0)
    except ModuleNotFoundError as err:  # an extra's package imported when the verb needed it
        if err.name is None or err.name.split(".")[0] not in EXTRA_OF_PACKAGE:
            raise
        print(missing_package_message(name, err.name), file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
