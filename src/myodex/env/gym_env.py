"""A single MyoDM environment with the gymnasium API (``gymnasium.make("myodex/<task>-v0")``, Adroit:
``"myodex/adroit-<task>-v0"``)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from myodex.env.config import EnvConfig
from myodex.env.tracking import TrackingBatch
from myodex.env.vec_env import spaces
from myodex.overrides import override
from myodex.tasks import get_task


class MyoDexEnv(gym.Env):
    """One task, one simulation; the same code path as the batched env with N = 1."""

    metadata = {"render_modes": []}

    def __init__(self, task: str, config: EnvConfig | None = None, seed: int | None = None, **options: Any):
        if options and config is not None:
            raise TypeError("pass either config= or keyword options, not both")
        config = config or override(EnvConfig(), options)
        self.task = get_task(task)
        self.batch = TrackingBatch([self.task], config, seed)
        self.observation_space, self.action_space = spaces(self.batch)
        self._needs_reset = True

    @property
    def horizon(self) -> int:
        return int(self.batch.horizon[0])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.batch.reseed(seed)
        self.batch.reset(np.array([0]))
        self._needs_reset = False
        return self.batch.observe()[0], {"task": self.task.name}

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (the episode has ended or never started)")
        action = np.asarray(action, dtype=float)
        if action.shape != (self.batch.action_size,):
            raise ValueError(f"action must have shape ({self.batch.action_size},), got {action.shape}")
        return self._finish(self.batch.step(action[None]))

    def step_kinematic(self):
        """Advance with the object moved exactly along its reference (see ``TrackingBatch.step_kinematic``)."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step_kinematic()")
        return self._finish(self.batch.step_kinematic())

    def _finish(self, result):
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        info: dict[str, Any] = {"reward_terms": {k: float(v[0]) for k, v in result.terms.items()},
                                "physics_failure": bool(result.physics_failure[0])}
        if terminated or truncated:
            info["episode_metrics"] = self.batch.episode_metrics(0)
            self._needs_reset = True
        return result.observation[0], float(result.reward[0]), terminated, truncated, info
