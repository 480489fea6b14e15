"""Shared check: the batched env equals one gymnasium env per slot, step for step."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest


def assert_batched_equals_single(vec, actions: np.ndarray, env_id: str, seed: int) -> np.ndarray:
    """Step ``vec`` (made with ``seed``) through ``actions`` (steps, envs, action); replay every slot i
    alone as ``gym.make(env_id.format(task=...))`` reset with ``seed + i``: observations must be equal
    and rewards equal to 1e-6. Returns the batched ``done`` flags (steps, envs)."""
    vec_obs, vec_rew, dones = [vec.reset()], [], []
    for a in actions:
        obs, rew, done, _ = vec.step(a)
        vec_obs.append(obs)
        vec_rew.append(rew)
        dones.append(done)
    for i, task in enumerate(vec.env_tasks):
        env = gym.make(env_id.format(task=task.name)).unwrapped
        obs, _ = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs, vec_obs[0][i])
        for step, a in enumerate(actions):
            obs, rew, *_ = env.step(a[i])
            np.testing.assert_array_equal(obs, vec_obs[step + 1][i])
            assert rew == pytest.approx(vec_rew[step][i], abs=1e-6)
    return np.array(dones)
