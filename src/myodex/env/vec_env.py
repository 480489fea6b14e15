"""stable-baselines3 ``VecEnv`` over the batched tracking simulation (auto-reset, SB3 info conventions)."""

from __future__ import annotations

import time
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvObs, VecEnvStepReturn

from myodex.env.config import EnvConfig
from myodex.env.tracking import TrackingBatch
from myodex.tasks import Task


def spaces(batch: TrackingBatch) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    observation = gym.spaces.Box(-np.inf, np.inf, shape=(batch.layout.size,), dtype=np.float32)
    action = gym.spaces.Box(-1.0, 1.0, shape=(batch.action_size,), dtype=np.float32)
    return observation, action


def assign_tasks(tasks: Sequence[Task], num_envs: int) -> list[Task]:
    """Balanced, contiguous assignment: task k gets envs [k*N/T, (k+1)*N/T) (counts differ by <= 1)."""
    if num_envs < len(tasks):
        raise ValueError(f"num_envs={num_envs} is smaller than the {len(tasks)} tasks; every task needs an env")
    return [tasks[i * len(tasks) // num_envs] for i in range(num_envs)]


class MyoDexVecEnv(VecEnv):
    """N MyoDM environments stepped together; environment i runs ``env_tasks[i]``.

    At an episode end ``infos[i]`` carries ``terminal_observation``, ``TimeLimit.truncated``,
    ``episode`` (r, l, t as SB3's Monitor writes it), ``episode_metrics`` (the paper's S, E, O,
    solved, and per-term reward sums) and ``physics_failure``; the environment is then reset.
    """

    def __init__(self, env_tasks: Sequence[Task], config: EnvConfig | None = None, seed: int | None = 0):
        self.render_mode = None
        self.batch = TrackingBatch(env_tasks, config, seed)
        observation_space, action_space = spaces(self.batch)
        super().__init__(len(env_tasks), observation_space, action_space)
        self.env_tasks = list(env_tasks)
        self._actions: np.ndarray | None = None
        self._episode_start = np.full(self.num_envs, time.perf_counter())

    def reset(self) -> VecEnvObs:
        self.batch.reset(np.arange(self.num_envs))
        self._episode_start[:] = time.perf_counter()
        return self.batch.observe()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        result = self.batch.step(np.asarray(self._actions).reshape(self.num_envs, self.batch.action_size))
        self._actions = None
        done = result.terminated | result.truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        observation = result.observation
        done_ids = np.flatnonzero(done)
        if done_ids.size:
            now = time.perf_counter()
            for i in done_ids:
                metrics = self.batch.episode_metrics(i)
                infos[i] = {
                    "terminal_observation": observation[i].copy(),
                    "TimeLimit.truncated": bool(result.truncated[i]),
                    "physics_failure": bool(result.physics_failure[i]),
                    "episode_metrics": metrics,
                    "episode": {"r": metrics["return"], "l": metrics["episode_length"], "t": round(now - self._episode_start[i], 6)},
                }
            self.batch.reset(done_ids)
            self._episode_start[done_ids] = now
            observation = self.batch.observe(done_ids)
        return observation, result.reward.astype(np.float32), done, infos

    def close(self) -> None:
        pass

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        self.batch.reseed(seed)
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    # The batch is not a list of gym envs: attribute access goes to the shared batch.
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        owner = self.batch if hasattr(self.batch, attr_name) else self
        return [getattr(owner, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.batch, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        """Calls the method once on the shared batch and returns its result for each index."""
        result = getattr(self.batch, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))
