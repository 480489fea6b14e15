"""Throughput of the batched environment against the raw physics ceiling, measured in one run.

The ceiling replays, with ``mujoco.rollout`` alone, exactly the physics the environment just did:
each slice of environment steps (random actions, episodes ending and resetting as they do) records
its states and controls, and the next ceiling slice steps the same states with the same controls.
Contact-rich states near the pre-grasp cost more than a hand flailing in free air, so replaying the
same states is what makes the ratio mean "overhead of everything that is not physics". Slices
alternate, so machine noise hits both alike.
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
    substeps = batch.config.substeps
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (64, num_envs, ACTION_SIZE)).astype(np.float32)
    controls = np.stack([batch.controls(a) for a in actions])
    vec_env.reset()
    counts, elapsed = np.zeros(2), np.zeros(2)
    for _ in range(slices):
        visited = []
        start = time.perf_counter()
        while time.perf_counter() - start < seconds / (2 * slices):
            k = len(visited)
            visited.append(batch.backend.state.copy())
            vec_env.step(actions[k % len(actions)])
        elapsed[0] += time.perf_counter() - start
        start = time.perf_counter()
        for k, state in enumerate(visited):
            ceiling.state[:] = state
            ceiling.step(controls[k % len(controls)], substeps)
        elapsed[1] += time.perf_counter() - start
        counts += len(visited) * num_envs
    env_rate, ceiling_rate = counts / elapsed
    return EnvBenchmark(
        tasks=[t.name for t in batch.unique_tasks], num_envs=num_envs, num_threads=batch.backend.num_threads,
        seconds=float(elapsed.sum()), env_steps_per_s=float(env_rate),
        physics_ceiling_steps_per_s=float(ceiling_rate), ratio=float(env_rate / ceiling_rate),
    )
