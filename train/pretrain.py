"""Behaviour cloning of the gait-equation baseline into a PPO policy, to start PPO from a moving gait.

Why: PPO from scratch on this task explores with white Gaussian noise on 8 joint targets, which almost
never produces the travelling wave that moves a snake; docs/reference.md section 10 and this project's own
plain runs show it creeping (returns no better than a near-motionless random policy after ~1M steps).
Cloning the baseline gives PPO a policy of the paper's form (observations in, joint targets out, one MLP)
that already slithers and steers, and PPO then improves the tracking itself.

The data are collected DART-style: the executed action is the expert's plus Gaussian noise, the label is
the expert's clean action, so the clone learns to recover from its own deviations. Domain randomization
is on, tracks are random, the target follows the authors' pace rule, as in training.

Usage::

    python -m snaketrack.train.pretrain --run-dir runs/bc --samples 200000 --seed 1
    snaketrack train --init-policy runs/bc/model.zip --run-dir runs/ppo_bc
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import tyro

from snaketrack.controller import (
    PACED_GAIT_PARAMS,
    GaitEquationController,
    GaitParams,
    PacedGaitController,
    Sensed,
)
from snaketrack.hardware.head_speed import KinematicHeadSpeed
from snaketrack.interface import PAPER_INTERFACE
from snaketrack.train.train_config import TrainConfig, policy_interface

JOINT_POS = PAPER_INTERFACE.obs_slice("joint_pos")
JOINT_VEL = PAPER_INTERFACE.obs_slice("joint_vel")
HEAD_SPEED = PAPER_INTERFACE.obs_slice("head_speed").start


@dataclass(frozen=True)
class PretrainConfig:
    """Behaviour cloning of the baseline."""

    run_dir: str = "runs/bc"
    samples: int = 200_000
    """Expert-labelled observations to collect."""
    action_noise: float = 0.15
    """Std (raw action units, ~0.16 rad) of the noise added to the executed expert action (DART)."""
    epochs: int = 30
    batch_size: int = 512
    learning_rate: float = 1e-3
    seed: int = 1
    teacher_cos_power: float = 0.0
    """The teacher's ``GaitParams.coverage_cos_power``: 0 clones the tuned baseline itself, 1 the baseline
    with the perspective-corrected distance estimate (the "tuned" gait only; the "paced" one always uses 1)."""
    teacher_gait: str = "tuned"
    """Which gait-equation controller demonstrates (when `teacher_policy` is None): "tuned", the paper's
    baseline (:class:`GaitEquationController`, speed on the wave's frequency), or "paced"
    (:class:`PacedGaitController`, speed on the amplitude, for a target at any pace)."""
    teacher_spatial_freq: float | None = None
    """The "paced" teacher's wave: its spatial frequency (rad between neighbouring joints), None that of
    :data:`snaketrack.controller.PACED_GAIT_PARAMS` (0.4708). The loop-memory input does not depend on it."""
    teacher_policy: str | None = None
    """An exported policy (.onnx) to demonstrate instead of the baseline: its demonstrations can anchor a
    fine-tune to a trained policy rather than to the baseline (``snaketrack train --bc-demonstrations``)."""
    teacher_retired_interface: bool = False
    """Let `teacher_policy` be a file of a retired interface (its weights on this interface's inputs): how
    a policy for a new row or head-speed source is fine-tuned from an earlier one."""
    train: TrainConfig = TrainConfig()
    """The PPO setup the clone is written into (network size, log_std_init, ...)."""


TEACHER_GAITS = ("tuned", "paced")


def teacher_gait(name: str, cos_power: float, spatial_freq: float | None = None) -> GaitEquationController:
    """The gait-equation teacher `name` (one of :data:`TEACHER_GAITS`); raises ValueError naming the choices.
    `spatial_freq` (rad) replaces the paced gait's wave's (None: :data:`PACED_GAIT_PARAMS`'s)."""
    if name == "tuned":
        return GaitEquationController(replace(GaitParams(), coverage_cos_power=cos_power))
    if name == "paced":
        wave = (
            PACED_GAIT_PARAMS
            if spatial_freq is None
            else replace(PACED_GAIT_PARAMS, spatial_freq=spatial_freq)
        )
        return PacedGaitController(params=wave)
    raise ValueError(f"unknown teacher gait {name!r}; choose one of {TEACHER_GAITS}")


class _Expert:
    """The demonstrator: the baseline gait (stateful: ``reset`` each episode), or a trained policy file."""

    def __init__(self, cfg: PretrainConfig):
        from snaketrack.onnx_policy import OnnxPolicyController

        self.policy = (
            None
            if cfg.teacher_policy is None
            else OnnxPolicyController(
                cfg.teacher_policy, allow_retired_interface=cfg.teacher_retired_interface
            )
        )
        self.baseline = (
            None
            if self.policy is not None
            else teacher_gait(cfg.teacher_gait, cfg.teacher_cos_power, cfg.teacher_spatial_freq)
        )

        self._own_head_speed = None
        """For a teacher policy trained on another head-speed source than the env observes: that source,
        read off the same simulated robot (None: the env's observation is the teacher's)."""

    def reset(self, env) -> None:
        """Start an episode in `env` (a :class:`SnakeTrackingEnv` just reset)."""
        if self.policy is not None and self.policy.interface.obs_size > env.interface.obs_size:
            raise ValueError(
                f"the teacher {self.policy.path} observes its previous command, which this env does not; "
                "collect with --train.previous-command"
            )
        if self.baseline is not None:
            self.baseline.reset()
        source = None if self.policy is None else self.policy.head_speed_source
        if source is None or source == env.config.head_speed:
            self._own_head_speed = None
        elif source == "velocimeter":
            self._own_head_speed = lambda obs: env.robot.head_speed()
        else:
            estimate = KinematicHeadSpeed(env.config.snake)
            self._own_head_speed = lambda obs: estimate.update(obs[JOINT_POS], obs[JOINT_VEL])

    def act(self, obs: np.ndarray, sensed: Sensed) -> np.ndarray:
        """Joint targets (rad, (8,)) for the env's observation `obs` (49, or 57 with the previous command)
        and the same step's `sensed`. A teacher policy of the 49 observations is given their first 49: the
        layouts share them.

        A teacher policy trained on another head-speed source is given that source's value in place of the
        env's (the student learns the teacher's actions from the env's observation: how a policy trained on
        the simulator's velocimeter is carried over to the robot's kinematic estimate)."""
        if self.policy is not None:
            if self._own_head_speed is not None:
                obs = obs.copy()
                obs[HEAD_SPEED] = self._own_head_speed(obs)
            return self.policy.act_on_observation(obs[: self.policy.interface.obs_size])
        return self.baseline.act(sensed)


def collect(cfg: PretrainConfig) -> tuple[np.ndarray, np.ndarray, dict]:
    """(observations (N, obs_size), expert raw actions (N, 8), stats) from noisy expert rollouts."""
    from snaketrack.train.env import SnakeTrackingEnv
    from snaketrack.train.train_config import env_config

    env = SnakeTrackingEnv(env_config(cfg.train))
    rng = np.random.default_rng(cfg.seed)
    scale = PAPER_INTERFACE.action_scale
    # With the previous command observed, the samples' memory input follows the rule PPO's rollouts will
    # use (--train.command-memory): "executed", the action the env executed (the teacher's label plus the
    # DART noise), as rollouts that feed back the sampled action hold; "mean", the teacher's clean label,
    # as rollouts that feed back the policy's mean action hold (and the deployed policy sees). The clean
    # label makes a closer clone (side by side on the same demonstrations: validation MSE 0.0022 against
    # 0.0047), but PPO with rollouts that feed back the noisy sample took that clone apart.
    memory = env.interface.obs_slice("previous_command") if env.interface.previous_command else None
    clean_memory = memory is not None and cfg.train.command_memory == "mean"
    low, high = env.interface.action_low, env.interface.action_high
    obs_buf = np.empty((cfg.samples, env.interface.obs_size), np.float32)
    act_buf = np.empty((cfg.samples, PAPER_INTERFACE.num_joints), np.float32)
    expert = _Expert(cfg)
    n, episodes, lengths = 0, 0, []
    while n < cfg.samples:
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        expert.reset(env)
        for k in range(cfg.train.max_episode_steps):
            sensed = Sensed(k * env.dt, obs[JOINT_POS], obs[JOINT_VEL], float(obs[HEAD_SPEED]), env.last_frame,
                            env.last_mask)  # fmt: skip
            label = expert.act(obs, sensed) / scale
            obs_buf[n], act_buf[n] = obs, label
            n += 1
            executed = np.clip(label + rng.normal(0, cfg.action_noise, label.shape), low, high)
            obs, _, term, trunc, _ = env.step(executed)
            if clean_memory:  # what the env is told of the clean label: clipped (and the deadband's output)
                obs[memory] = env.interface.sent_action(label)
            if term or trunc or n >= cfg.samples:
                break
        episodes += 1
        lengths.append(k + 1)
    env.close()
    return obs_buf, act_buf, {"episodes": episodes, "mean_episode_steps": float(np.mean(lengths))}


def fit(cfg: PretrainConfig, obs: np.ndarray, actions: np.ndarray):
    """A PPO model whose actor imitates `actions`, and the VecNormalize holding the obs statistics."""
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from snaketrack.train.env import SnakeTrackingEnv
    from snaketrack.train.ppo import new_ppo
    from snaketrack.train.train_config import env_config

    torch.manual_seed(cfg.seed)
    torch.set_num_threads(1)  # the same result on every machine for a seed
    tc = cfg.train
    venv = VecNormalize(
        DummyVecEnv([lambda: SnakeTrackingEnv(env_config(tc))]),
        norm_obs=True,
        norm_reward=True,
        gamma=tc.gamma,
        clip_obs=10.0,
    )
    venv.obs_rms.mean = obs.mean(axis=0).astype(np.float64)
    venv.obs_rms.var = obs.var(axis=0).astype(np.float64)
    venv.obs_rms.count = len(obs)
    model = new_ppo(tc, venv)
    x = torch.as_tensor(venv.normalize_obs(obs), dtype=torch.float32)
    y = torch.as_tensor(actions, dtype=torch.float32)
    policy = model.policy
    params = list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    opt = torch.optim.Adam(params, lr=cfg.learning_rate)
    n_val = len(x) // 10
    perm = torch.randperm(len(x))
    val, tr = perm[:n_val], perm[n_val:]
    history = []
    for epoch in range(cfg.epochs):
        order = tr[torch.randperm(len(tr))]
        for i in range(0, len(order), cfg.batch_size):
            idx = order[i : i + cfg.batch_size]
            pred = policy.action_net(policy.mlp_extractor.policy_net(x[idx]))
            loss = torch.mean((pred - y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            v = torch.mean((policy.action_net(policy.mlp_extractor.policy_net(x[val])) - y[val]) ** 2).item()
        history.append(v)
        print(f"epoch {epoch + 1}/{cfg.epochs}: validation MSE {v:.5f} (raw action units^2)", flush=True)
    return model, venv, history


def pretrain(cfg: PretrainConfig, fit_clone: bool = True) -> dict:
    """Collect `cfg.samples` demonstrations into RUN_DIR/demonstrations.npz and (with `fit_clone`) fit
    the clone into RUN_DIR/model.zip with its vecnormalize.pkl; returns what RUN_DIR/config.json records."""
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    data_path = run_dir / "demonstrations.npz"
    obs, actions, stats = collect(cfg)
    np.savez_compressed(data_path, obs=obs, actions=actions)
    t1 = time.time()
    print(f"collected {len(obs)} samples in {t1 - t0:.0f} s: {stats}", flush=True)
    history = []
    if fit_clone:
        model, venv, history = fit(cfg, obs, actions)
        model.save(run_dir / "model.zip")
        venv.save(str(run_dir / "vecnormalize.pkl"))
    train_cfg = replace(cfg.train, run_dir=str(run_dir))
    interface = policy_interface(cfg.train)
    record = {
        "train": asdict(train_cfg), "pretrain": asdict(cfg), "interface": interface.to_dict(),
        "interface_hash": interface.hash, "collect": stats, "validation_mse": history,
        "collect_s": round(t1 - t0, 1), "fit_s": round(time.time() - t1, 1),
    }  # fmt: skip
    (run_dir / "config.json").write_text(json.dumps(record, indent=2))
    if fit_clone:
        print(f"wrote {run_dir / 'model.zip'}")
    return record


def main(argv: list[str] | None = None) -> int:
    cfg = tyro.cli(PretrainConfig, args=argv, description=__doc__)
    pretrain(cfg)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
