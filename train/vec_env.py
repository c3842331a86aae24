"""Several envs per worker process: a stable-baselines3 ``VecEnv`` that splits its envs into groups, each
group stepped one after the other inside its own subprocess.

SB3's ``SubprocVecEnv`` runs one env per process. On this task the policy's forward pass costs about as much
as an env step (1.1 ms against 0.75-1.2 ms, single thread) and it is paid once per vector step, whatever the
number of envs; so more envs per step raise the throughput, but one process per env on a 2-core machine
spends the gain on process switches and pipe traffic. Here each worker holds a ``DummyVecEnv`` over its
group and answers one message per vector step (``bench/bench_ppo.py`` measures the layouts side by side).

Semantics are SB3's: auto-reset on done with ``terminal_observation`` in the info, per-env seeds and
options for the next ``reset``, and ``get_attr`` / ``set_attr`` / ``env_method`` / ``env_is_wrapped`` on
the envs' global indices.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper, VecEnv, VecEnvIndices

REPLY_TIMEOUT_S = 120.0
"""Longest wait for a live worker's reply (s): far above one vector step (milliseconds) or an env's
creation (seconds), short enough that a hung worker stops training with an error instead of forever."""
CLOSE_TIMEOUT_S = 10.0
"""Longest wait for a worker to exit on close (s) before it is killed."""
LIVENESS_CHECK_S = 0.5
"""While waiting, a worker's process is checked this often (s): a dead one is reported at once."""


def _worker(remote, parent_remote, thunks_wrapper: CloudpickleWrapper) -> None:
    parent_remote.close()
    envs = DummyVecEnv(thunks_wrapper.var)
    while True:
        try:
            cmd, data = remote.recv()
        except (EOFError, KeyboardInterrupt):
            break
        if cmd == "step":
            obs, rewards, dones, infos = envs.step(data)
            remote.send((obs, rewards, dones, infos, envs.reset_infos))
        elif cmd == "reset":
            seeds, options = data
            for i, (seed, option) in enumerate(zip(seeds, options, strict=True)):
                envs._seeds[i], envs._options[i] = seed, option
            remote.send((envs.reset(), envs.reset_infos))
        elif cmd == "get_spaces":
            remote.send((envs.observation_space, envs.action_space))
        elif cmd == "get_attr":
            name, indices = data
            remote.send(envs.get_attr(name, indices))
        elif cmd == "has_attr":
            remote.send(envs.has_attr(data))
        elif cmd == "set_attr":
            name, value, indices = data
            remote.send(envs.set_attr(name, value, indices))
        elif cmd == "env_method":
            name, args, kwargs, indices = data
            remote.send(envs.env_method(name, *args, indices=indices, **kwargs))
        elif cmd == "is_wrapped":
            wrapper, indices = data
            remote.send(envs.env_is_wrapped(wrapper, indices))
        elif cmd == "render":
            remote.send(envs.get_images())
        elif cmd == "close":
            envs.close()
            remote.close()
            break
        else:
            raise NotImplementedError(f"unknown command {cmd!r} for a vec-env worker")


def split_evenly(n_envs: int, n_workers: int) -> list[range]:
    """Global env indices per worker: `n_envs` envs over `n_workers` groups whose sizes differ by at most
    one (the first groups take the remainder)."""
    if n_envs < 1 or n_workers < 1:
        raise ValueError(f"need at least one env and one worker, got {n_envs} envs and {n_workers} workers")
    n_workers = min(n_workers, n_envs)
    size, extra = divmod(n_envs, n_workers)
    groups, start = [], 0
    for w in range(n_workers):
        stop = start + size + (w < extra)
        groups.append(range(start, stop))
        start = stop
    return groups


class GroupedSubprocVecEnv(VecEnv):
    """`env_fns` spread over `n_workers` subprocesses, each stepping its group of envs in turn.

    :param env_fns: one thunk per env, called inside its worker.
    :param n_workers: worker processes (at most one per env).
    :param start_method: multiprocessing start method ("forkserver", as ``snaketrack train`` uses).
    """

    def __init__(
        self, env_fns: list[Callable[[], gym.Env]], n_workers: int, start_method: str = "forkserver"
    ):
        self.groups = split_evenly(len(env_fns), n_workers)
        ctx = mp.get_context(start_method)
        pipes = [ctx.Pipe() for _ in self.groups]
        self.remotes = [parent for parent, _ in pipes]
        self.processes = []
        for (remote, work_remote), group in zip(pipes, self.groups, strict=True):
            thunks = CloudpickleWrapper([env_fns[i] for i in group])
            process = ctx.Process(target=_worker, args=(work_remote, remote, thunks), daemon=True)
            process.start()
            self.processes.append(process)
            work_remote.close()
        self.waiting = False
        self.closed = False
        self._send(0, ("get_spaces", None))
        observation_space, action_space = self._recv(0)
        super().__init__(len(env_fns), observation_space, action_space)

    def _send(self, worker: int, message: tuple) -> None:
        try:
            self.remotes[worker].send(message)
        except OSError as err:  # BrokenPipeError, ConnectionResetError: the worker is gone
            raise self._gone(worker, "died") from err

    def _name(self, worker: int) -> str:
        group = self.groups[worker]
        return f"vec-env worker {worker} (envs {group.start}-{group.stop - 1})"

    def _gone(self, worker: int, how: str) -> RuntimeError:
        """The error for a worker whose process ended (`how`: "died", "closed its pipe")."""
        return RuntimeError(f"{self._name(worker)} {how} with exit code {self.processes[worker].exitcode}; "
                            "its traceback, if any, is above")  # fmt: skip

    def _recv(self, worker: int) -> Any:
        """The worker's next reply; RuntimeError when its process died or it stays silent too long."""
        remote, process = self.remotes[worker], self.processes[worker]
        waited = 0.0
        while not remote.poll(LIVENESS_CHECK_S):
            waited += LIVENESS_CHECK_S
            if not process.is_alive() and not remote.poll(0):
                raise self._gone(worker, "died")
            if waited >= REPLY_TIMEOUT_S:
                raise RuntimeError(f"{self._name(worker)} did not answer within {REPLY_TIMEOUT_S:.0f} s")
        try:
            return remote.recv()
        except EOFError as err:
            raise self._gone(worker, "closed its pipe") from err

    def _local(self, indices: VecEnvIndices) -> list[tuple[int, list[int]]]:
        """(worker, its local indices) for each worker holding one of the global `indices`, in order."""
        wanted = set(self._get_indices(indices))
        out = []
        for w, group in enumerate(self.groups):
            local = [i - group.start for i in group if i in wanted]
            if local:
                out.append((w, local))
        return out

    def _ask(self, cmd: str, make_data: Callable[[list[int]], Any], indices: VecEnvIndices) -> list[Any]:
        """Send `cmd` to the workers holding `indices` and concatenate their list replies."""
        targets = self._local(indices)
        for w, local in targets:
            self._send(w, (cmd, make_data(local)))
        return [item for w, _ in targets for item in self._recv(w)]

    # -- stepping ----------------------------------------------------------------------------------------
    def step_async(self, actions: np.ndarray) -> None:
        for w, group in enumerate(self.groups):
            self._send(w, ("step", actions[group.start : group.stop]))
        self.waiting = True

    def step_wait(self):
        results = [self._recv(w) for w in range(len(self.groups))]
        self.waiting = False
        obs, rewards, dones, infos, reset_infos = zip(*results, strict=True)
        self.reset_infos = [i for part in reset_infos for i in part]
        infos = [i for part in infos for i in part]
        return np.concatenate(obs), np.concatenate(rewards), np.concatenate(dones), infos

    def reset(self):
        for w, group in enumerate(self.groups):
            self._send(w, ("reset", ([self._seeds[i] for i in group], [self._options[i] for i in group])))
        results = [self._recv(w) for w in range(len(self.groups))]
        obs, reset_infos = zip(*results, strict=True)
        self.reset_infos = [i for part in reset_infos for i in part]
        self._reset_seeds()
        self._reset_options()
        return np.concatenate(obs)

    def close(self) -> None:
        """Stop every worker; one that is dead or does not stop within CLOSE_TIMEOUT_S is killed."""
        if self.closed:
            return
        for w, remote in enumerate(self.remotes):
            try:
                if self.waiting:
                    self._recv(w)
                remote.send(("close", None))
            except (OSError, RuntimeError):
                pass  # gone already: killed below if still there
        for process in self.processes:
            process.join(CLOSE_TIMEOUT_S)
            if process.is_alive():
                process.kill()
                process.join(CLOSE_TIMEOUT_S)
        for remote in self.remotes:
            remote.close()
        self.closed = True

    # -- attributes and methods, on global indices ----------------------------------------------------
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._ask("get_attr", lambda local: (attr_name, local), indices)

    def has_attr(self, attr_name: str) -> bool:
        for w in range(len(self.groups)):
            self._send(w, ("has_attr", attr_name))
        replies = [self._recv(w) for w in range(len(self.groups))]  # every reply read, or the pipes desync
        return all(replies)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for w, local in self._local(indices):
            self._send(w, ("set_attr", (attr_name, value, local)))
            self._recv(w)

    def env_method(
        self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs
    ) -> list:
        return self._ask(
            "env_method", lambda local: (method_name, method_args, method_kwargs, local), indices
        )

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._ask("is_wrapped", lambda local: (wrapper_class, local), indices)

    def get_images(self) -> Sequence[np.ndarray | None]:
        for w in range(len(self.groups)):
            self._send(w, ("render", None))
        return [image for w in range(len(self.groups)) for image in self._recv(w)]
