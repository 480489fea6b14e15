"""Throughput of the batched environment against the raw physics ceiling, measured in one run.

The two are measured in alternating time slices on the same tasks and the same number of
environments, so machine noise hits both alike and their ratio is meaningful.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from myodex.env.backend import RolloutBackend
from myodex.env.tracking import ACTION_SIZE


@dataclass
class EnvBenchmark:
    tasks: list[str]
    num_envs: int
    num_threads: int
    seconds: float
    env_steps_per_s: float
    physics_ceiling_steps_per_s: float
    ratio: float

    def as_dict(self) -> dict:
        return asdict(self)


def measure_env_throughput(tasks, num_envs: int = 32, seconds: float = 10.0, seed: int = 0, slices: int = 10) -> EnvBenchmark:
    """Random actions in ``make_vec_env(tasks, num_envs)`` vs. ``mujoco.rollout`` alone on the same models."""
    from myodex import make_vec_env

    vec_env = make_vec_env(tasks, num_envs, seed=seed)
    batch = vec_env.batch
    ceiling = RolloutBackend(batch.backend.models, batch.backend.num_threads)
    ceiling.state[:] = batch.backend.state
    substeps = batch.config.substeps
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (64, num_envs, ACTION_SIZE)).astype(np.float32)
    controls = np.stack([batch.controls(a) for a in actions])
    initial = ceiling.state.copy()
    vec_env.reset()
    counts, elapsed = np.zeros(2), np.zeros(2)
    for _ in range(slices):
        for which in (0, 1):
            start, k = time.perf_counter(), 0
            while time.perf_counter() - start < seconds / (2 * slices):
                if which == 0:
                    vec_env.step(actions[k % len(actions)])
                else:
                    failed = ceiling.step(controls[k % len(controls)], substeps)
                    ceiling.state[failed] = initial[failed]
                k += 1
            elapsed[which] += time.perf_counter() - start
            counts[which] += k * num_envs
    env_rate, ceiling_rate = counts / elapsed
    return EnvBenchmark(
        tasks=[t.name for t in batch.unique_tasks], num_envs=num_envs, num_threads=batch.backend.num_threads,
        seconds=float(elapsed.sum()), env_steps_per_s=float(env_rate),
        physics_ceiling_steps_per_s=float(ceiling_rate), ratio=float(env_rate / ceiling_rate),
    )
