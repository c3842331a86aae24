"""A recipe as one pipeline of stages, for one seed in one folder: ``snaketrack recipe NAME``.

Stages, each a function of a frozen config (:mod:`snaketrack.train.recipe_config`) whose result is recorded
in RUN_DIR/manifest.json (:mod:`snaketrack.train.recipe_manifest`):

1. ``clone``: DART demonstrations of a gait-equation teacher and a behaviour clone of them, the warm start
   (:mod:`snaketrack.train.recipe_learn`, :mod:`snaketrack.train.pretrain`);
2. ``anchored``: PPO from the clone, anchored to those demonstrations (DAPG-like);
3. ``self_demos``: demonstrations of the anchored stage's best policy (chosen on its validation track);
4. ``refined``: PPO resumed from that policy, now anchored to its own demonstrations;
5. ``select``: the clone and every checkpoint of the PPO stages scored on validation tracks only; the best
   becomes RUN_DIR/policy.onnx (:mod:`snaketrack.train.recipe_select`);
6. ``evaluate``: the chosen policy on the four test tracks against the baseline, the pace table, and in
   view on validation tracks (:mod:`snaketrack.train.recipe_evaluate`).

A recipe with a ``learned`` stage (:attr:`~snaketrack.train.recipe_config.Recipe.learned`) learns from
scratch instead: ``learned`` (PPO through the gait generator, no demonstrations), then ``select`` (its
checkpoints) and ``evaluate``.

The environment steps of every stage that simulates for learning (demonstrations and PPO) count against
the recipe's budget (:attr:`~snaketrack.train.recipe_config.Recipe.env_steps`); the scoring runs of
``select`` and ``evaluate`` are counted apart (``scoring_steps`` in the manifest).

A stage is skipped when the manifest records it done and its outputs exist, so a failure or a Ctrl-C in a
later stage does not redo the earlier ones: run the same command again to go on. An interrupted PPO stage
resumes from its last checkpoint. A stage whose config has changed since it ran runs again, with every
stage after it. Several seeds run as Ray trials (:mod:`snaketrack.train.recipe_ray`).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from snaketrack.train.recipe_config import Recipe
from snaketrack.train.recipe_evaluate import evaluate
from snaketrack.train.recipe_learn import demonstrations, ppo
from snaketrack.train.recipe_manifest import Manifest, run_stage
from snaketrack.train.recipe_select import select


def run_recipe(recipe: Recipe, run_dir: Path, seed: int, overwrite: bool = False, say=print) -> dict:
    """Run (or go on with) every stage of `recipe` for `seed` in `run_dir`; returns the manifest's data."""
    run_dir = Path(run_dir)
    if overwrite and run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    manifest = Manifest(run_dir, recipe, seed)
    if recipe.learned is not None:
        return _run_learned(recipe, run_dir, manifest, seed, say)
    clone_dir, anchored_dir = run_dir / "clone", run_dir / "anchored"
    self_dir, refined_dir = run_dir / "self_demos", run_dir / "refined"
    c = recipe.clone
    run_stage(manifest, "clone", say, lambda: demonstrations(recipe, clone_dir, seed, c.samples, c.action_noise,
                                                              teacher_cos_power=c.teacher_cos_power,
                                                              teacher_gait=c.teacher_gait,
                                                              teacher_spatial_freq=c.teacher_spatial_freq))  # fmt: skip
    run_stage(manifest, "anchored", say, lambda: ppo(
        recipe, recipe.anchored, anchored_dir, seed + 100, init_policy=str(clone_dir / "model.zip"),
        bc_demonstrations=str(clone_dir / "demonstrations.npz")))  # fmt: skip

    def self_demos() -> dict:
        from snaketrack.train.export import export_onnx

        best = anchored_dir / "best" / "model.zip"
        teacher = export_onnx(best, best.with_suffix(".onnx"))  # the name select() looks for: exported once
        return demonstrations(recipe, self_dir, seed + 200, recipe.self_demos.samples,
                              recipe.self_demos.action_noise, teacher_policy=str(teacher))  # fmt: skip

    run_stage(manifest, "self_demos", say, self_demos)
    best_steps = manifest.data["stages"]["anchored"]["result"]["best_steps"]
    run_stage(manifest, "refined", say, lambda: ppo(
        recipe, recipe.refined, refined_dir, seed + 300, start_steps=best_steps,
        resume=str(anchored_dir / "best" / "model.zip"), bc_demonstrations=str(self_dir / "demonstrations.npz")))  # fmt: skip
    run_stage(manifest, "select", say, lambda: select(recipe, run_dir, [anchored_dir, refined_dir],
                                                      clone=clone_dir / "model.zip"))  # fmt: skip
    run_stage(manifest, "evaluate", say, lambda: evaluate(recipe, run_dir))
    return manifest.data


def _run_learned(recipe: Recipe, run_dir: Path, manifest: Manifest, seed: int, say) -> dict:
    """The learned recipe's stages: PPO from scratch (``learned``), ``select`` and ``evaluate``."""
    learned_dir = run_dir / "learned"
    run_stage(manifest, "learned", say, lambda: ppo(recipe, recipe.learned, learned_dir, seed + 100))
    run_stage(manifest, "select", say, lambda: select(recipe, run_dir, [learned_dir]))
    run_stage(manifest, "evaluate", say, lambda: evaluate(recipe, run_dir))
    return manifest.data


def seed_dir(run_dir: str | Path, seed: int) -> Path:
    return Path(run_dir) / f"seed_{seed}"


def summary_line(seed: int, data: dict) -> str:
    """One line per seed: budget used, wall time, and whether the bars were met."""
    stages = data.get("stages", {})
    ev = stages.get("evaluate", {}).get("result", {})
    tests, pace = ev.get("test_tracks", {}), ev.get("pace_bar", {})
    met = sum(r["met"] for r in tests.get("runs", []))
    return (f"seed {seed}: {data.get('env_steps', 0):,} env steps (budget {data.get('budget_env_steps', 0):,}), "
            f"{data.get('wall_s', 0) / 60:.1f} min; test-track bar met on {met}/{len(tests.get('runs', []))} runs, "
            f"pace bar on {pace.get('runs_met', 0)}/{pace.get('runs', 0)}")  # fmt: skip
