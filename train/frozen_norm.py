"""Observation statistics that a fine-tune keeps as they were: ``snaketrack train --freeze-obs-norm``.

SB3's VecNormalize updates its running observation mean and variance on every step it trains on. A policy
started from trained weights (``--init-onnx``, ``--init-policy``) was fitted to the statistics it came with;
new statistics change what its first layer sees, and so the policy, without a single gradient step.
Measured on a pace fine-tune: during its 60k-step critic warm-up the actor's
weights stayed bit for bit the same, yet the deterministic policy's mean |d - 4 m| on the fixed validation
track went from 0.24 m to 0.97 m at 50k steps, because the target row's cells now had up to 7.5 times the
std the file was trained with (the ball is seen nearer when the target stops).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd


class FrozenRunningMeanStd(RunningMeanStd):
    """A RunningMeanStd whose :meth:`update` changes nothing: the mean and variance it was given stay."""

    def update(self, arr: np.ndarray) -> None:  # noqa: ARG002 - the point is to ignore the batch
        return None


def set_observation_statistics_frozen(vecnormalize, frozen: bool) -> None:
    """Make `vecnormalize`'s observation statistics frozen (or running again), keeping their values.

    Args:
        vecnormalize: an SB3 VecNormalize with ``norm_obs`` on (a flat observation space).
        frozen: True: :class:`FrozenRunningMeanStd`; False: SB3's own RunningMeanStd.
    """
    old = vecnormalize.obs_rms
    new = FrozenRunningMeanStd(shape=old.mean.shape) if frozen else RunningMeanStd(shape=old.mean.shape)
    new.mean, new.var, new.count = old.mean.copy(), old.var.copy(), old.count
    vecnormalize.obs_rms = new
