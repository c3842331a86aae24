"""One PPO run (stable-baselines3) on SnakeTracking-v0: build the envs and the model, train, save.

:func:`train` runs a :class:`~snaketrack.train.train_config.TrainConfig`; a run's folder holds everything
needed to export and reproduce it (:mod:`snaketrack.train.run_folder`); the callbacks that log and steer
training are in :mod:`snaketrack.train.callbacks`.
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from snaketrack.train.callbacks import (
    InterruptRequest,
    TerminalProgress,
    bc_anchor_callback,
    critic_warmup_callback,
    deterministic_eval_callback,
    evaluate_saved,
    format_figures,
    progress_callback,
    set_actor_trainable,
    stop_on_interrupt_callback,
    tracking_callback,
)
from snaketrack.train.run_folder import (
    BEST_FOLDER,
    append_held_logs,
    append_train_log,
    checkpoint_paths,
    clear_run,
    hold_logs_for_resume,
    holds_run,
    vecnormalize_beside,
    write_run_config,
)
from snaketrack.train.train_config import (
    TrainConfig,
    check_config,
    env_config,
    policy_interface,
    worker_count,
)
from snaketrack.usage import UsageError

INTERRUPTED_EXIT = 130
"""Exit code after Ctrl-C (128 + SIGINT, as a shell reports an interrupted command): the checkpoint is
saved, but a script or make that runs later stages (export, selection) should stop, not go on."""


def _make_env(env_cfg, rank: int, seed: int, critic_inputs: bool = False):
    def thunk():
        import multiprocessing
        import signal

        from stable_baselines3.common.monitor import Monitor

        from snaketrack.train.env import SnakeTrackingEnv

        if multiprocessing.parent_process() is not None:
            # a worker: Ctrl-C reaches the whole process group, and the main process handles it (it saves)
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        env = SnakeTrackingEnv(env_cfg)
        if critic_inputs:
            from snaketrack.train.privileged_critic import CriticInputs

            env = CriticInputs(env)
        env = Monitor(env)
        env.reset(seed=seed + 1000 * rank)
        return env

    return thunk


def make_vec_env(cfg: TrainConfig):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from snaketrack.train.vec_env import GroupedSubprocVecEnv

    env_cfg = env_config(cfg)
    thunks = [_make_env(env_cfg, i, cfg.seed, cfg.privileged_critic) for i in range(cfg.n_envs)]
    workers = worker_count(cfg)
    if workers == 1:
        return DummyVecEnv(thunks)
    return GroupedSubprocVecEnv(thunks, workers, start_method="forkserver")


def new_ppo(cfg: TrainConfig, venv):
    """A fresh PPO model with the config's hyperparameters and network on `venv`: with --privileged-critic, or
    an interface whose actor reads only some of its fields, an
    :class:`~snaketrack.train.privileged_critic.AsymmetricActorCritic`."""
    import torch
    from stable_baselines3 import PPO

    policy, extra = "MlpPolicy", {}
    interface = policy_interface(cfg)
    if cfg.privileged_critic or interface.actor_fields:
        from snaketrack.train.privileged_critic import AsymmetricActorCritic

        policy = AsymmetricActorCritic
        extra = {"actor_inputs": interface.obs_size, "actor_index": interface.actor_index}
    return PPO(
        policy, venv, n_steps=cfg.n_steps, batch_size=cfg.batch_size, n_epochs=cfg.n_epochs,
        learning_rate=cfg.learning_rate, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda, clip_range=cfg.clip_range,
        ent_coef=cfg.ent_coef, target_kl=cfg.target_kl, seed=cfg.seed, device="cpu", verbose=0,
        use_sde=cfg.sde_sample_freq > 0, sde_sample_freq=cfg.sde_sample_freq if cfg.sde_sample_freq > 0 else -1,
        policy_kwargs=dict(net_arch=dict(pi=list(cfg.hidden_sizes), vf=list(cfg.hidden_sizes)),
                           log_std_init=cfg.log_std_init, activation_fn=torch.nn.Tanh, **extra),
    )  # fmt: skip


def _load_start(cfg: TrainConfig, venv):
    """(model, venv) continued from --resume or warm-started from --init-policy; load errors as UsageError."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    start_from = cfg.resume or cfg.init_policy
    option = "--resume" if cfg.resume else "--init-policy"
    try:
        venv = VecNormalize.load(str(vecnormalize_beside(Path(start_from))), venv)
        venv.training = True
        # the config's PPO settings apply to a resumed or warm-started run too (load sets them before setup)
        model = PPO.load(
            start_from, env=venv, device="cpu", n_steps=cfg.n_steps, batch_size=cfg.batch_size,
            n_epochs=cfg.n_epochs, learning_rate=cfg.learning_rate, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda,
            clip_range=cfg.clip_range, ent_coef=cfg.ent_coef, target_kl=cfg.target_kl, seed=cfg.seed,
        )  # fmt: skip
    except Exception as err:  # SB3 raises ValueError on other spaces, KeyError/RuntimeError on odd files
        venv.close()
        raise UsageError(
            f"{option} {start_from!r} cannot start this run: {type(err).__name__}: {err}"
        ) from err
    return model, venv


def _logger_formats(run_dir: Path, say) -> list[str]:
    formats = ["csv", "log"]
    try:
        import tensorboard  # noqa: F401
    except ModuleNotFoundError:
        say(
            "TensorBoard: off (the tensorboard package is not installed; `pip install tensorboard` turns it on)"
        )
        return formats
    say(f"TensorBoard: on (`tensorboard --logdir {run_dir}`)")
    return [*formats, "tensorboard"]


@dataclass(frozen=True)
class TrainResult:
    """What a call of :func:`train` did."""

    run_dir: Path
    steps: int
    """The model's env step count at the end (a resumed run counts the steps before it too)."""
    interrupted: bool
    """Stopped by Ctrl-C; the last checkpoint is ``checkpoint``, and no final model.zip was written."""
    checkpoint: Path
    """The model .zip saved last (``run_dir/model.zip`` after a full run)."""
    best_eval: dict | None = None
    """The best checkpoint's evaluation on ``final_eval_seeds`` (see callbacks.evaluate_saved)."""


def train(cfg: TrainConfig, progress_stream=None) -> TrainResult:
    """Run PPO as configured; raises UsageError for a bad config (before config.json is written).

    A first SIGINT (Ctrl-C) while stepping stops training at the next env step and saves a checkpoint
    and its normalization; `progress_stream` (default stdout) gets the progress and evaluation lines.
    """
    import torch

    def say(text: str) -> None:
        print(text, file=progress_stream or sys.stdout, flush=True)

    check_config(cfg)
    torch.set_num_threads(1)
    run_dir = Path(cfg.run_dir)
    if cfg.overwrite and holds_run(run_dir):
        say(f"--overwrite: removed the previous run's {', '.join(clear_run(run_dir))} from {run_dir}")
    (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
    request = InterruptRequest()
    with request:  # from here a first Ctrl-C stops at the first step it can and saves a checkpoint
        result = _train(cfg, run_dir, request, say, progress_stream)
    best = run_dir / BEST_FOLDER / "model.zip"
    if result.interrupted or not cfg.final_eval_seeds or not best.is_file():
        return result
    import json

    best_eval = evaluate_saved(best, cfg.final_eval_seeds, cfg.max_episode_steps, cfg.head_speed,
                               policy_interface(cfg))  # fmt: skip
    best_eval["checkpoint_steps"] = json.loads((best.parent / "best.json").read_text())["steps"]
    (best.parent / "final_eval.json").write_text(json.dumps(best_eval, indent=1))
    seeds = cfg.final_eval_seeds
    kept = f"{best_eval['mean']['steps_kept']}/{len(seeds)} runs kept the target to the end"
    say(f"best checkpoint ({best}, from step {best_eval['checkpoint_steps']:,}) on validation tracks "
        f"{', '.join(map(str, seeds))}: {format_figures(best_eval['mean'], kept)} (means over runs)")  # fmt: skip
    return replace(result, best_eval=best_eval)


def _train(cfg: TrainConfig, run_dir: Path, request: InterruptRequest, say, progress_stream) -> TrainResult:
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecNormalize

    venv = make_vec_env(cfg)
    if cfg.resume or cfg.init_policy:
        model, venv = _load_start(cfg, venv)
        if cfg.init_policy:
            model.num_timesteps = 0
            with torch.no_grad():
                model.policy.log_std.fill_(cfg.log_std_init)
    else:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=cfg.gamma, clip_obs=10.0)
        model = new_ppo(cfg, venv)
        if cfg.init_onnx:
            from snaketrack.train.onnx_init import load_into, policy_weights

            load_into(
                model,
                venv,
                policy_weights(cfg.init_onnx, policy_interface(cfg)),
            )
    from snaketrack.train.frozen_norm import set_observation_statistics_frozen

    set_observation_statistics_frozen(venv, cfg.freeze_obs_norm)
    if cfg.command_memory == "mean":
        venv = _with_mean_command_memory(cfg, model, venv)
    # a resumed run that is already past the warm-up trains the actor from its first update
    set_actor_trainable(model, cfg, trainable=model.num_timesteps >= cfg.critic_warmup_steps)
    start = model.num_timesteps if cfg.resume else 0
    end = start + cfg.total_steps
    # only now: a start that fails to load leaves no run behind
    write_run_config(run_dir, asdict(cfg), end_steps=end)
    if cfg.resume:  # the logger opens progress.csv and log.txt anew: what the run logged so far is kept
        hold_logs_for_resume(run_dir)
    model.set_logger(configure(str(run_dir), _logger_formats(run_dir, say)))
    rollout = cfg.n_steps * cfg.n_envs
    workers = worker_count(cfg)
    say(f"training {run_dir}: steps {start:,} to {end:,} with {cfg.n_envs} env{'s' if cfg.n_envs > 1 else ''} "
        f"in {workers} process{'es' if workers > 1 else ''} "
        f"({rollout:,} steps per update); Ctrl-C saves a checkpoint and stops")  # fmt: skip
    progress = TerminalProgress(start, end, live=cfg.progress_bar and sys.stderr.isatty(),
                                every=max(rollout, cfg.total_steps // 50), stream=progress_stream)  # fmt: skip
    callbacks = CallbackList(
        [
            stop_on_interrupt_callback(request, progress),
            CheckpointCallback(
                save_freq=max(1, cfg.checkpoint_every // cfg.n_envs),
                save_path=str(run_dir / "checkpoints"),
                name_prefix="ppo",
                save_vecnormalize=True,
            ),
            tracking_callback(),
            deterministic_eval_callback(cfg, venv, progress, best_dir=run_dir / BEST_FOLDER),
            critic_warmup_callback(cfg),
            *([bc_anchor_callback(cfg, venv)] if cfg.bc_demonstrations else []),
            progress_callback(progress),
        ]
    )
    t0 = time.monotonic()
    try:
        model.learn(total_timesteps=cfg.total_steps, callback=callbacks,
                    reset_num_timesteps=cfg.resume is None, progress_bar=False)  # fmt: skip
    finally:
        progress.close()
        if cfg.resume:
            model.logger.close()
            append_held_logs(run_dir)
    wall = time.monotonic() - t0
    with request.ignored():  # a Ctrl-C now would leave half-written files
        if request.requested:
            model_zip, stats = checkpoint_paths(run_dir, model.num_timesteps)
        else:
            model_zip, stats = run_dir / "model.zip", run_dir / "vecnormalize.pkl"
        model.save(model_zip)
        venv.save(str(stats))
        append_train_log(run_dir, model.num_timesteps - start, wall, model.num_timesteps, request.requested)
    venv.close()
    if request.requested:
        left = end - model.num_timesteps
        say(f"interrupted at {model.num_timesteps:,} steps; saved {model_zip} and {stats.name} "
            f"(config: {run_dir / 'config.json'}). Go on with: snaketrack train --resume {run_dir} "
            f"({left:,} steps left)")  # fmt: skip
    return TrainResult(run_dir, int(model.num_timesteps), request.requested, model_zip)


def _with_mean_command_memory(cfg: TrainConfig, model, venv):
    """`venv` wrapped so that the rollouts' previous-command input is `model`'s mean action."""
    from snaketrack.train.mean_command import MeanCommandMemory

    I = policy_interface(cfg)  # noqa: E741 - the interface, as elsewhere
    # with the deadband, the memory holds what the env is told: the deadband's output
    to_command = I.sent_action if I.wave_deadband_rad else None
    wrapped = MeanCommandMemory(
        venv, I.obs_slice("previous_command"), I.action_low, I.action_high, to_command=to_command
    )
    wrapped.attach(model.policy)
    model.set_env(wrapped)
    return wrapped
