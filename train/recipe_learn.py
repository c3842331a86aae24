"""The recipe's learning stages: demonstrations and the clone (``clone``, ``self_demos``), and PPO
(``anchored``, ``refined``, or ``learned`` from scratch). Each returns its stage record: ``outputs``, ``env_steps`` and ``result``."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from snaketrack.train.recipe_config import PPOStage, Recipe
from snaketrack.train.recipe_manifest import RecipeInterrupted
from snaketrack.train.run_folder import latest_checkpoint


def train_config(recipe: Recipe, stage: PPOStage, run_dir: Path, seed: int, **extra):
    """The :class:`~snaketrack.train.train_config.TrainConfig` of PPO `stage` of `recipe` into `run_dir`;
    `extra` sets the start (``init_policy``, ``resume``, ``bc_demonstrations``, ``overwrite``)."""
    from snaketrack.train.train_config import TrainConfig

    t = recipe.task
    return TrainConfig(
        run_dir=str(run_dir), total_steps=stage.steps, seed=seed, n_envs=t.n_envs, workers=t.workers,
        n_steps=stage.n_steps,
        batch_size=stage.batch_size, n_epochs=stage.n_epochs, learning_rate=stage.learning_rate,
        critic_warmup_steps=stage.critic_warmup_steps, bc_steps=stage.bc_steps,
        freeze_log_std=stage.freeze_log_std, gamma=stage.gamma, gae_lambda=stage.gae_lambda,
        target_kl=stage.target_kl, log_std_init=stage.log_std_init, max_episode_steps=t.max_episode_steps,
        keep_weight=t.keep_weight, bearing_weight=t.bearing_weight, hold_weight=t.hold_weight, pace=t.pace,
        target_speed=t.target_speed,
        pace_segment_s=t.pace_segment_s, stop_share=t.stop_share, missed_share=t.missed_share,
        perception_noise=t.perception_noise,
        head_speed=t.head_speed,
        interface=t.interface, command_memory=t.command_memory,
        eval_every=stage.eval_every, checkpoint_every=stage.checkpoint_every, final_eval_seeds=(),
        freeze_obs_norm=stage.freeze_obs_norm,
        progress_bar=False, **extra,
    )  # fmt: skip


def demonstrations(recipe: Recipe, out: Path, seed: int, samples: int, noise: float, **teacher) -> dict:
    """DART demonstrations of a teacher into `out` (`teacher`: the gait's settings, or ``teacher_policy=`` an
    ONNX file), and a behaviour clone of them unless the teacher is a policy: the clone and self-demos
    stages."""
    from snaketrack.train.pretrain import PretrainConfig, pretrain

    fit_clone = "teacher_policy" not in teacher
    cfg = PretrainConfig(
        run_dir=str(out), samples=samples, action_noise=noise, seed=seed,
        epochs=recipe.clone.epochs, batch_size=recipe.clone.batch_size,
        train=train_config(recipe, recipe.anchored, out, seed), **teacher,
    )  # fmt: skip
    record = pretrain(cfg, fit_clone=fit_clone)
    outputs = [out / "demonstrations.npz"] + ([out / "model.zip"] if fit_clone else [])
    return {"outputs": outputs, "env_steps": samples, "result": {"collect": record["collect"],
            "validation_mse": record["validation_mse"]}}  # fmt: skip


def ppo(recipe: Recipe, stage: PPOStage, out: Path, seed: int, start_steps: int = 0, **start) -> dict:
    """A PPO stage into `out`; `start` is ``init_policy=`` or ``resume=`` (at `start_steps`) plus
    ``bc_demonstrations=``, or nothing (from scratch). An interrupted earlier attempt is resumed from its last checkpoint."""
    from snaketrack.train.ppo import train

    end = start_steps + stage.steps
    last = latest_checkpoint(out)
    if last is not None and last[1] > start_steps:
        start = {"resume": str(last[0]), "bc_demonstrations": start.get("bc_demonstrations")}
        cfg = train_config(recipe, replace(stage, steps=end - last[1]), out, seed, **start)
    else:  # a first attempt; one that failed before its first checkpoint is started again
        cfg = train_config(recipe, stage, out, seed, overwrite="resume" not in start, **start)
    if cfg.total_steps > 0:
        result = train(cfg)
        if result.interrupted:
            raise RecipeInterrupted(f"stopped at {result.steps:,} steps, saved {result.checkpoint}")
    best = json.loads((out / "best" / "best.json").read_text())
    return {"outputs": [out / "model.zip", out / "best" / "model.zip"], "env_steps": stage.steps,
            "result": {"best_steps": best["steps"], "best_figures": best["figures"], "end_steps": end}}  # fmt: skip
