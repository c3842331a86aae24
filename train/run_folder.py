"""A training run's folder: what is saved where, and how to find a checkpoint's normalization.

::

    runs/NAME/
      config.json            the TrainConfig (and the policy interface it was trained against)
      progress.csv, log.txt  reward, episode length, tracking measures and losses per update
      events.out.tfevents.*  the same for TensorBoard (when the tensorboard package is installed)
      checkpoints/           ppo_<steps>_steps.zip + ppo_vecnormalize_<steps>_steps.pkl (also on Ctrl-C)
      best/                  model.zip + vecnormalize.pkl of the best deterministic validation evaluation,
                             best.json (its step and figures), final_eval.json (its end-of-run evaluation)
      model.zip, vecnormalize.pkl   the final policy and its observation normalization
      train.log              wall time and steps/s of each training session
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from snaketrack.interface import INTERFACES

CONFIG_NAME = "config.json"
"""The file whose presence marks a folder as holding a run."""
RUN_FILES = ("config.json", "progress.csv", "log.txt", "model.zip", "vecnormalize.pkl", "train.log")
"""Top-level files a run writes (``--overwrite`` removes them, with checkpoints/, best/ and the
TensorBoard event files; other files in the folder are left alone)."""
RUN_FOLDERS = ("checkpoints", "best")
BEST_FOLDER = "best"


def holds_run(run_dir: Path) -> bool:
    """Whether `run_dir` already holds a training run (it has a config.json)."""
    return (Path(run_dir) / CONFIG_NAME).is_file()


def clear_run(run_dir: Path) -> list[str]:
    """Remove a previous run's files from `run_dir` (see :data:`RUN_FILES`); return the names removed."""
    run_dir = Path(run_dir)
    removed = []
    for name in RUN_FILES:
        if (run_dir / name).is_file():
            (run_dir / name).unlink()
            removed.append(name)
    for name in RUN_FOLDERS:
        if (run_dir / name).is_dir():
            shutil.rmtree(run_dir / name)
            removed.append(name + "/")
    for events in sorted(run_dir.glob("events.out.tfevents.*")):
        events.unlink()
        removed.append(events.name)
    return removed


def write_run_config(run_dir: Path, train_config: dict, end_steps: int | None = None) -> Path:
    """Write ``config.json``: the training config, the policy interface it trains against, and the step
    count the session trains to (``end_steps``; a resumed run's ``total_steps`` counts from its start)."""
    path = Path(run_dir) / CONFIG_NAME
    interface = INTERFACES[train_config.get("interface", "paper")]
    doc = {"train": train_config, "interface": interface.to_dict(), "interface_hash": interface.hash}
    if end_steps is not None:
        doc["end_steps"] = int(end_steps)
    path.write_text(json.dumps(doc, indent=2))
    return path


def latest_checkpoint(run_dir: Path) -> tuple[Path, int] | None:
    """The checkpoint with the most steps in RUN_DIR/checkpoints, and its steps (None: none there)."""
    best = None
    for p in (Path(run_dir) / "checkpoints").glob("ppo_*_steps.zip"):
        try:
            steps = int(p.stem.split("_")[1])
        except (IndexError, ValueError):
            continue
        if best is None or steps > best[1]:
            best = (p, steps)
    return best


def latest_model(run_dir: Path) -> tuple[Path, int] | None:
    """Where a run in `run_dir` stands: its final model.zip when the last session finished (its steps from
    train.log), else its latest checkpoint; None when it has neither."""
    run_dir = Path(run_dir)
    last = latest_checkpoint(run_dir)
    log = run_dir / "train.log"
    if (run_dir / "model.zip").is_file() and log.is_file():
        lines = [ln for ln in log.read_text().splitlines() if ln.strip()]
        record = json.loads(lines[-1]) if lines else {}
        if not record.get("interrupted") and (last is None or record.get("total_steps", -1) >= last[1]):
            return run_dir / "model.zip", int(record["total_steps"])
    return last


def append_train_log(
    run_dir: Path, steps: int, wall_s: float, total_steps: int, interrupted: bool = False
) -> None:
    """Add one line (JSON) with a training session's steps, wall time (s) and rate to ``train.log``."""
    with open(Path(run_dir) / "train.log", "a") as f:
        record = {"steps": int(steps), "wall_s": round(wall_s, 1), "steps_per_s": round(steps / max(wall_s, 1e-9), 1),
                  "total_steps": int(total_steps)}  # fmt: skip
        if interrupted:
            record["interrupted"] = True
        f.write(json.dumps(record) + "\n")


def checkpoint_paths(run_dir: Path, steps: int) -> tuple[Path, Path]:
    """(model .zip, vecnormalize .pkl) of the checkpoint at `steps`, named as SB3's CheckpointCallback
    names them, so that :func:`vecnormalize_beside` and ``--resume`` find the pair."""
    folder = Path(run_dir) / "checkpoints"
    return folder / f"ppo_{int(steps)}_steps.zip", folder / f"ppo_vecnormalize_{int(steps)}_steps.pkl"


def vecnormalize_beside(model_zip: Path) -> Path:
    """The VecNormalize stats saved with a model: ppo_vecnormalize_<N>_steps.pkl or vecnormalize.pkl."""
    model_zip = Path(model_zip)
    name = model_zip.name
    candidates = [model_zip.with_name("vecnormalize.pkl")]
    if name.startswith("ppo_") and name.endswith("_steps.zip"):
        candidates.insert(
            0, model_zip.with_name(name.replace("ppo_", "ppo_vecnormalize_").replace(".zip", ".pkl"))
        )
    for c in candidates:
        if c.exists():
            return c
    raise FileNotFoundError(
        f"no observation normalization found beside {model_zip} (looked for {', '.join(c.name for c in candidates)}); "
        "a checkpoint needs its vecnormalize .pkl"
    )


APPENDED_LOGS = ("progress.csv", "log.txt")
"""The logger's files that a resumed run appends to (stable-baselines3's logger opens them anew)."""
HELD_SUFFIX = ".before_resume"


def hold_logs_for_resume(run_dir: Path) -> list[Path]:
    """Before a resumed run's logger opens RUN_DIR's logs anew: move each one aside (``NAME.before_resume``)
    so that :func:`append_held_logs` can put it back in front of what the resumed run writes. Returns the
    files moved. A file already held (a resumed run that died before appending) is kept, not replaced."""
    held = []
    for name in APPENDED_LOGS:
        path, aside = Path(run_dir) / name, Path(run_dir) / (name + HELD_SUFFIX)
        if path.is_file() and not aside.exists():
            path.replace(aside)
            held.append(aside)
    return held


def append_held_logs(run_dir: Path) -> None:
    """Put the logs held by :func:`hold_logs_for_resume` back in front of the new ones: log.txt as text,
    progress.csv row by row over the union of both files' columns (a column one of them lacks is empty)."""
    import csv

    run_dir = Path(run_dir)
    for name in APPENDED_LOGS:
        path, aside = run_dir / name, run_dir / (name + HELD_SUFFIX)
        if not aside.is_file():
            continue
        old, new = aside.read_text(), path.read_text() if path.is_file() else ""
        if name.endswith(".csv"):
            old_csv, new_csv = csv.DictReader(old.splitlines()), csv.DictReader(new.splitlines())
            old_rows, new_rows = list(old_csv), list(new_csv)
            columns = list(dict.fromkeys([*(old_csv.fieldnames or []), *(new_csv.fieldnames or [])]))
            tmp = path.with_suffix(".csv.tmp")
            with open(tmp, "w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=columns, restval="")
                writer.writeheader()
                writer.writerows(old_rows + new_rows)
            tmp.replace(path)
        else:
            path.write_text(old + new)
        aside.unlink()
