"""The stable-baselines3 callbacks of ``snaketrack train``: tracking measures, the critic warm-up, the
behaviour-cloning anchor, the periodic deterministic evaluation (which keeps the best checkpoint), the
terminal progress and the stop on Ctrl-C.

Each ``*_callback`` function returns a fresh callback; stable-baselines3 is imported inside them so that
importing this module needs no training stack.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np

from snaketrack import metrics
from snaketrack.interface import INTERFACES, PAPER_INTERFACE, PolicyInterface
from snaketrack.task import TASK

if TYPE_CHECKING:
    from snaketrack.train.train_config import TrainConfig


def tracking_callback():
    from stable_baselines3.common.callbacks import BaseCallback

    class TrackingMetrics(BaseCallback):
        """Logs tracking measures per finished episode: steps in view, mean |d - 4|, share truncated."""

        def _on_training_start(self):
            n = self.training_env.num_envs
            self._err = [[] for _ in range(n)]
            self._done = []

        def _on_step(self):
            for i, info in enumerate(self.locals["infos"]):
                self._err[i].append(abs(info["distance"] - TASK.desired_distance_m))
                if self.locals["dones"][i]:
                    # SB3's vec envs mark an episode that ended at the step limit (not by losing the target)
                    kept = bool(info.get("TimeLimit.truncated", False))
                    self._done.append((len(self._err[i]), float(np.mean(self._err[i])), kept))
                    self._err[i] = []
            return True

        def _on_rollout_end(self):
            if self._done:
                arr = np.array(self._done, dtype=float)
                self.logger.record("tracking/episode_steps", float(arr[:, 0].mean()))
                self.logger.record("tracking/mean_distance_error_m", float(arr[:, 1].mean()))
                self.logger.record("tracking/share_kept_to_limit", float(arr[:, 2].mean()))
                self._done = []

    return TrackingMetrics()


def set_actor_trainable(model, cfg: TrainConfig, trainable: bool) -> None:
    """Let PPO change the policy (mean network, and the std unless frozen) or only the value function."""
    policy = model.policy
    for p in list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters()):
        p.requires_grad_(trainable)
    policy.log_std.requires_grad_(trainable and not cfg.freeze_log_std)


def critic_warmup_callback(cfg: TrainConfig):
    from stable_baselines3.common.callbacks import BaseCallback

    class CriticWarmup(BaseCallback):
        """Unfreezes the policy once `critic_warmup_steps` env steps have trained the value function."""

        def _on_step(self):
            return True

        def _on_rollout_end(self):
            warm = self.num_timesteps >= cfg.critic_warmup_steps
            set_actor_trainable(self.model, cfg, trainable=warm)
            self.logger.record("train/actor_trainable", float(warm))

    return CriticWarmup()


def bc_anchor_callback(cfg: TrainConfig, venv):
    """After each PPO update, `bc_steps` Adam steps of mean-action MSE toward the demonstrations."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    data = np.load(cfg.bc_demonstrations)
    obs_raw, actions = data["obs"], torch.as_tensor(data["actions"], dtype=torch.float32)
    rng = np.random.default_rng(cfg.seed)

    class BehaviourCloningAnchor(BaseCallback):
        def _on_step(self):
            return True

        def _on_rollout_start(self):  # runs right after each PPO update (and once before the first)
            if self.num_timesteps < cfg.critic_warmup_steps:
                return
            policy = self.model.policy
            losses = []
            for _ in range(cfg.bc_steps):
                idx = rng.integers(len(obs_raw), size=cfg.bc_batch_size)
                x = torch.as_tensor(venv.normalize_obs(obs_raw[idx]), dtype=torch.float32)
                loss = torch.mean((policy.action_net(policy.mlp_extractor.policy_net(x)) - actions[idx]) ** 2)
                policy.optimizer.zero_grad()
                loss.backward()
                policy.optimizer.step()
                losses.append(loss.item())
            self.logger.record("train/bc_anchor_mse", float(np.mean(losses)))

    return BehaviourCloningAnchor()


VALIDATION_TRACK_SEED = 10_001
"""Random-track seed of the periodic deterministic evaluation (never a report's or select_policy's)."""


def tracking_figures(distance: np.ndarray, bearing: np.ndarray, visible: np.ndarray) -> dict:
    """One deterministic evaluation's figures from per-step arrays (N,): d (m), bearing error (rad) and
    target in view (bool). Keys: ``steps_kept`` (N), ``mean_distance_error_m`` (mean |d - d_t|, m),
    ``mean_distance_m``, ``distance_std_m``, ``time_in_view`` (share of steps, 0-1) and ``ate`` (equation 2)."""
    d = np.asarray(distance, float)
    return {
        "steps_kept": int(d.size),
        "mean_distance_m": float(d.mean()) if d.size else math.nan,
        "mean_distance_error_m": float(np.abs(d - TASK.desired_distance_m).mean()) if d.size else math.nan,
        "distance_std_m": float(d.std()) if d.size else math.nan,
        "time_in_view": metrics.time_in_view(visible),
        "ate": metrics.ate(d, bearing),
    }


def figures_score(figures: dict) -> tuple[int, float]:
    """Rank of an evaluation, higher is better: first the steps kept (losing the target is worst), then the
    lower mean |d - d_t|. Not the ATE: a policy that faces the target from 6 m scores a low ATE."""
    return figures["steps_kept"], -figures["mean_distance_error_m"]


def format_figures(figures: dict, kept: str = "") -> str:
    """'distance 4.12 +- 0.20 m, |d - 4 m| 0.28 m, in view 100%, ATE 0.0123' and then `kept` (e.g. 'kept
    600/600 steps'); the distance's mean and std only when the figures hold them."""
    spread = (
        f"distance {figures['mean_distance_m']:.2f} +- {figures['distance_std_m']:.2f} m, "
        if "mean_distance_m" in figures
        else ""
    )
    text = spread + (
        f"|d - {TASK.desired_distance_m:g} m| {figures['mean_distance_error_m']:.2f} m, "
        f"in view {figures['time_in_view']:.0%}, ATE {figures['ate']:.4f}"
    )
    return f"{text}, {kept}" if kept else text


def format_duration(seconds: float) -> str:
    """'1:02:03' (h:mm:ss), '?' when not finite."""
    if not math.isfinite(seconds):
        return "?"
    m, s = divmod(round(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}"


def validation_env(
    seed: int,
    max_steps: int,
    head_speed: str = "velocimeter",
    interface: PolicyInterface = PAPER_INTERFACE,
    critic_inputs: bool = False,
):
    """The deterministic evaluation's env: random track `seed`, target at constant pace, no randomization,
    the head speed from the source the policy trains on, observing the policy's `interface` (and, for a
    model with a privileged critic, the critic's inputs after it, which its actor does not read)."""
    from snaketrack.sim.tracks import PaceRule
    from snaketrack.train.env import EnvConfig, SnakeTrackingEnv

    config = EnvConfig(
        track="random",
        track_seed=seed,
        pace=PaceRule(mode="constant"),
        max_steps=max_steps,
        head_speed=head_speed,
        interface=interface,
    )
    env = SnakeTrackingEnv(config)
    if critic_inputs:
        from snaketrack.train.privileged_critic import CriticInputs

        return CriticInputs(env)
    return env


def run_deterministic(env, model, normalize_obs, seed: int) -> dict:
    """One episode of `model`'s deterministic policy in `env` (reset with `seed`); its
    :func:`tracking_figures`. `normalize_obs` maps raw observations to the model's input."""
    obs, _ = env.reset(seed=seed)
    distance, bearing, visible = [], [], []
    while True:
        action, _ = model.predict(normalize_obs(obs), deterministic=True)
        obs, _, term, trunc, info = env.step(action)
        distance.append(info["distance"])
        bearing.append(info["bearing_error"])
        visible.append(info["target_visible"])
        if term or trunc:
            break
    return tracking_figures(np.array(distance), np.array(bearing), np.array(visible, bool))


def evaluate_saved(
    model_zip: Path,
    seeds: tuple[int, ...],
    max_steps: int,
    head_speed: str = "velocimeter",
    interface: PolicyInterface = PAPER_INTERFACE,
) -> dict:
    """A saved model (its vecnormalize .pkl beside it) of `interface` on validation tracks `seeds`: per-seed
    figures and their mean (``mean``; ``steps_kept`` there is the number of runs that kept the target to the
    end)."""
    import pickle

    from stable_baselines3 import PPO

    from snaketrack.train.run_folder import vecnormalize_beside

    model = PPO.load(str(model_zip), device="cpu")
    with open(vecnormalize_beside(Path(model_zip)), "rb") as f:
        norm = pickle.load(f)
    from snaketrack.train.privileged_critic import critic_inputs_of

    critic = critic_inputs_of(model)
    size = model.observation_space.shape[0] - critic
    if size != interface.obs_size:
        raise ValueError(
            f"{model_zip} observes {size} values, but its interface {interface.hash} has {interface.obs_size}; "
            "pass the interface the model was trained on (its run folder's config.json names it)"
        )
    runs = {}
    for seed in seeds:
        env = validation_env(seed, max_steps, head_speed, interface, critic_inputs=critic > 0)
        runs[seed] = run_deterministic(env, model, norm.normalize_obs, seed)
        env.close()
    keys = ("mean_distance_error_m", "distance_std_m", "time_in_view", "ate")
    mean = {k: float(np.mean([r[k] for r in runs.values()])) for k in keys}
    mean["steps_kept"] = sum(r["steps_kept"] == max_steps for r in runs.values())
    return {"seeds": list(seeds), "max_steps": max_steps, "runs": {str(s): r for s, r in runs.items()},
            "mean": mean}  # fmt: skip


class TerminalProgress:
    """A run's progress on the terminal: steps, steps/s and ETA, with evaluation lines that stay.

    ``live``: a tqdm bar on stderr (for a person at a terminal). Otherwise plain lines on stdout (for a log
    file): one after the first update, then one every `every` env steps.
    """

    def __init__(self, start: int, end: int, live: bool, every: int, stream: TextIO | None = None):
        self.start, self.end, self.every = int(start), int(end), max(1, int(every))
        self.stream = stream
        self._t0 = time.monotonic()
        self._next_line = self.start
        self._bar = None
        if live:
            from tqdm import tqdm

            self._bar = tqdm(total=self.end, initial=self.start, unit="step", unit_scale=True,
                             smoothing=0.05, dynamic_ncols=True, file=sys.stderr, desc="train")  # fmt: skip

    def _out(self) -> TextIO:
        return self.stream or sys.stdout

    def update(self, steps: int, rollout_end: bool = False) -> None:
        """Env steps done so far (the run's count, `start` <= steps <= `end`)."""
        if self._bar is not None:
            self._bar.update(steps - self._bar.n)
        elif rollout_end and steps >= self._next_line:
            self._next_line = steps + self.every
            self.line(self.status(steps))

    def status(self, steps: int) -> str:
        """'steps 4,096/3,000,000 (0.1%), 812 steps/s, ETA 1:01:23'."""
        rate = (steps - self.start) / max(time.monotonic() - self._t0, 1e-9)
        eta = (self.end - steps) / rate if rate > 0 else math.inf
        share = (steps / self.end) if self.end else 1.0
        return f"steps {steps:,}/{self.end:,} ({share:.1%}), {rate:,.0f} steps/s, ETA {format_duration(eta)}"

    def note(self, text: str) -> None:
        """A short postfix on the live bar (the latest evaluation)."""
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=False)

    def line(self, text: str) -> None:
        """A line that stays (above the live bar)."""
        if self._bar is not None:
            self._bar.write(text, file=self._out())
        else:
            print(text, file=self._out(), flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def progress_callback(progress: TerminalProgress):
    from stable_baselines3.common.callbacks import BaseCallback

    class Progress(BaseCallback):
        """Feeds the env step count to a :class:`TerminalProgress`."""

        def _on_step(self):
            progress.update(self.num_timesteps)
            return True

        def _on_rollout_end(self):
            progress.update(self.num_timesteps, rollout_end=True)

    return Progress()


class InterruptRequest:
    """While entered, the first SIGINT (Ctrl-C) only sets :attr:`requested`, so that training stops at the
    next env step and saves; a second SIGINT raises KeyboardInterrupt at once (quit without saving)."""

    def __init__(self):
        self.requested = False
        self._previous = None

    def _handle(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self):
        self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc):
        signal.signal(signal.SIGINT, self._previous)
        return False

    @contextlib.contextmanager
    def ignored(self):
        """Ignore SIGINT inside (while the checkpoint is written), then handle it as before."""
        handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, handler)


def stop_on_interrupt_callback(request: InterruptRequest, progress: TerminalProgress):
    from stable_baselines3.common.callbacks import BaseCallback

    class StopOnInterrupt(BaseCallback):
        """Ends ``learn`` at the first env step after a Ctrl-C (the caller saves the checkpoint)."""

        def _on_step(self):
            if request.requested:
                progress.line(
                    f"Ctrl-C at {self.num_timesteps:,} steps: stopping to save a checkpoint "
                    "(Ctrl-C again quits without saving)"
                )
                return False
            return True

    return StopOnInterrupt()


def deterministic_eval_callback(cfg: TrainConfig, venv, progress: TerminalProgress | None = None,
                                best_dir: Path | None = None):  # fmt: skip
    """Every `eval_every` steps (and at the first step): the deterministic policy (what export ships) on a
    fixed random track (:data:`VALIDATION_TRACK_SEED`) with the target at constant pace, no randomization.
    Logs its :func:`tracking_figures` under eval_deterministic/, prints them to `progress`, and saves the
    best one so far by :func:`figures_score` into `best_dir` (model.zip, vecnormalize.pkl, best.json; a
    best.json already there, from the run this one resumes, is the score to beat)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class DeterministicTracking(BaseCallback):
        def _init_callback(self):
            self._env = validation_env(
                VALIDATION_TRACK_SEED, cfg.max_episode_steps, cfg.head_speed,
                INTERFACES[cfg.interface], critic_inputs=cfg.privileged_critic,
            )  # fmt: skip
            self._next = 0
            self._best = None
            if best_dir is not None and (best_dir / "best.json").is_file():
                try:
                    self._best = figures_score(json.loads((best_dir / "best.json").read_text())["figures"])
                except (ValueError, KeyError, TypeError):
                    self._best = None

        def _on_step(self):
            if self.num_timesteps < self._next:
                return True
            self._next = self.num_timesteps + cfg.eval_every
            fig = run_deterministic(self._env, self.model, venv.normalize_obs, VALIDATION_TRACK_SEED)
            self.logger.record("eval_deterministic/steps_kept", fig["steps_kept"])
            self.logger.record("eval_deterministic/mean_distance_error_m", fig["mean_distance_error_m"])
            self.logger.record("eval_deterministic/mean_distance_m", fig["mean_distance_m"])
            self.logger.record("eval_deterministic/distance_std_m", fig["distance_std_m"])
            self.logger.record("eval_deterministic/time_in_view", fig["time_in_view"])
            self.logger.record("eval_deterministic/ate", fig["ate"])
            better = best_dir is not None and (self._best is None or figures_score(fig) > self._best)
            if better:
                self._best = figures_score(fig)
                best_dir.mkdir(parents=True, exist_ok=True)
                self.model.save(best_dir / "model.zip")
                venv.save(str(best_dir / "vecnormalize.pkl"))
                record = {"steps": int(self.num_timesteps), "track_seed": VALIDATION_TRACK_SEED,
                          "pace": "constant", "figures": fig}  # fmt: skip
                (best_dir / "best.json").write_text(json.dumps(record, indent=1))
            if progress is not None:
                text = format_figures(fig, f"kept {fig['steps_kept']}/{cfg.max_episode_steps} steps")
                progress.line(
                    f"eval at step {self.num_timesteps:,}: {text}" + (" (best so far)" if better else "")
                )
                progress.note(f"last eval |d-4| {fig['mean_distance_error_m']:.2f} m, ATE {fig['ate']:.4f}")
            return True

        def _on_training_end(self):
            self._env.close()

    return DeterministicTracking()
