"""A recipe run's record, RUN_DIR/manifest.json, and the rule that skips the stages it holds."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

from snaketrack.train.recipe_config import Recipe
from snaketrack.usage import UsageError

MANIFEST = "manifest.json"
POLICY_FILE = "policy.onnx"
"""The chosen policy in a seed's run folder."""


class RecipeInterrupted(Exception):
    """Ctrl-C during a PPO stage: its checkpoint is saved; running the recipe again resumes it."""


class Manifest:
    """RUN_DIR/manifest.json: the recipe, the seed, and per stage its config, outputs, steps, wall time and
    result.

    A folder made by another recipe (by name) or seed is refused. Within the same recipe a stage whose
    config (or the task's) has changed since it ran is run again, and so is every stage after it: a change
    to the selection reruns ``select`` and ``evaluate`` only."""

    def __init__(self, run_dir: Path, recipe: Recipe, seed: int):
        self.path = run_dir / MANIFEST
        self.recipe = json.loads(json.dumps(asdict(recipe)))  # as it reads back: tuples are lists
        self.data = {"recipe": self.recipe, "seed": seed, "budget_env_steps": recipe.env_steps, "stages": {}}
        if self.path.is_file():
            try:
                old = json.loads(self.path.read_text())
            except (OSError, json.JSONDecodeError) as err:
                raise UsageError(
                    f"{self.path} is not a readable manifest ({err}); give --overwrite to start again"
                ) from err
            old_recipe = old.get("recipe", {})
            if old_recipe.get("name") != recipe.name or old.get("seed") != seed:
                raise UsageError(
                    f"{run_dir} holds a run of another recipe or seed (recipe {old_recipe.get('name')!r}, "
                    f"seed {old.get('seed')}); give another --run-dir, or --overwrite to replace it"
                )
            self.data["stages"] = old.get("stages", {})
            for name, rec in self.data["stages"].items():
                # manifests written before stages recorded their config: every stage ran with the old recipe
                rec.setdefault("config", self.stage_config(name, old_recipe))
        self.ran_a_stage = False

    @staticmethod
    def stage_config(name: str, recipe: dict) -> dict:
        """What stage `name` depends on in `recipe` (as JSON): the task's settings and its own config."""
        return {"task": recipe.get("task"), name: recipe.get(name)}

    def changed(self, name: str) -> bool:
        """Whether stage `name` is recorded with another config than the recipe's."""
        rec = self.data["stages"].get(name)
        return rec is not None and rec["config"] != self.stage_config(name, self.recipe)

    def done(self, name: str) -> dict | None:
        """The stage's record when it finished with the recipe's config and its outputs are still there,
        else None. Once a stage has run again, every later one runs again too (its inputs changed)."""
        if self.ran_a_stage or self.changed(name):
            return None
        rec = self.data["stages"].get(name)
        if rec is None or not all(Path(p).exists() for p in rec["outputs"]):
            return None
        return rec

    def record(self, name: str, rec: dict) -> None:
        self.ran_a_stage = True
        self.data["stages"][name] = {"config": self.stage_config(name, self.recipe), **rec}
        stages = self.data["stages"].values()
        self.data["env_steps"] = sum(r.get("env_steps", 0) for r in stages)
        self.data["scoring_steps"] = sum(r.get("scoring_steps", 0) for r in stages)
        self.data["wall_s"] = round(sum(r.get("wall_s", 0.0) for r in stages), 1)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data, indent=1))
        tmp.replace(self.path)


def run_stage(manifest: Manifest, name: str, say, work: Callable[[], dict]) -> dict:
    """Run `work` (which returns the stage's record: ``outputs`` and the rest) unless the manifest has it."""
    rec = manifest.done(name)
    if rec is not None:
        say(f"[{name}] done before ({rec['wall_s']:.0f} s), skipped")
        return rec
    say(f"[{name}] starting" + (" (its config changed)" if manifest.changed(name) else ""))
    t0 = time.monotonic()
    rec = work()
    rec["wall_s"] = round(time.monotonic() - t0, 1)
    rec["outputs"] = [str(p) for p in rec["outputs"]]
    manifest.record(name, rec)
    say(f"[{name}] done in {rec['wall_s']:.0f} s")
    return rec
