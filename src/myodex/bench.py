"""Throughput of the batched environment against the raw physics ceiling, measured in one run.

The ceiling replays, with ``mujoco.rollout`` alone, exactly the physics the environment just did:
each slice of environment steps (random actions, episodes ending and resetting as they do) records
its states and controls, and the next ceiling slice steps the same states with the same controls.
Contact-rich states near the pre-grasp cost more than a hand flailing in free air, so replaying the
same states is what makes the ratio mean "overhead of everything that is not physics". Slices
alternate, so machine noise hits both alike.
"""

from __future__ import annotations

import contextlib
import io
import time
from dataclasses import dataclass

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


# myosuite ids of some myodex14 tasks (as registered in myosuite.envs.myo.myodm), for the paper's stack
TRACK_ENV_IDS = {
    "airplane-fly1": "MyoHandAirplaneFly-v0", "stamp-stamp1": "MyoHandStampStamp-v0",
    "mouse-lift": "MyoHandMouseLift-v0", "cup-drink1": "MyoHandCupDrink-v0",
}


def make_track_env(task: str):
    """One myosuite 2.12.2 TrackEnv (its registration prints a banner, silenced here)."""
    with contextlib.redirect_stdout(io.StringIO()):
        import myosuite  # noqa: F401
        from myosuite.utils import gym

        return gym.make(TRACK_ENV_IDS[task])


@dataclass
class TrainBenchmark:
    tasks: list[str]
    num_envs: int
    iterations: int
    train_samples_per_s: float
    env_only_steps_per_s: float
    ratio: float
    update_overhead_s_per_iteration: float


def measure_train_throughput(tasks, num_envs: int = 32, iterations: int = 4, seed: int = 0) -> TrainBenchmark:
    """PPO iterations (rollout + update, the paper's settings) alternating with the same number of
    env-steps of random actions on an identical vector env, after one warm-up iteration each."""
    from myodex.env.vec_env import MyoDexVecEnv
    from myodex.rl.config import TrainConfig
    from myodex.rl.training import build_model, make_training_env

    config = TrainConfig(tasks=",".join(tasks) if not isinstance(tasks, str) else tasks, num_envs=num_envs, seed=seed)
    spi = config.ppo.samples_per_iteration
    env = make_training_env(config)
    model = build_model(env, config)
    plain = MyoDexVecEnv(env.venv.env_tasks, config.env, seed=seed)
    plain.reset()
    actions = np.random.default_rng(seed).uniform(-1, 1, (config.n_steps, num_envs, ACTION_SIZE)).astype(np.float32)
    elapsed = np.zeros(2)
    for k in range(iterations + 1):
        start = time.perf_counter()
        model.learn(total_timesteps=spi, reset_num_timesteps=False)
        train_time = time.perf_counter() - start
        start = time.perf_counter()
        for step_actions in actions:
            plain.step(step_actions)
        env_time = time.perf_counter() - start
        if k > 0:
            elapsed += (train_time, env_time)
    train_rate, env_rate = iterations * spi / elapsed
    return TrainBenchmark(
        tasks=[t.name for t in env.venv.batch.unique_tasks], num_envs=num_envs, iterations=iterations,
        train_samples_per_s=float(train_rate), env_only_steps_per_s=float(env_rate),
        ratio=float(train_rate / env_rate), update_overhead_s_per_iteration=float((elapsed[0] - elapsed[1]) / iterations),
    )


def measure_paper_stack(task: str, num_envs: int = 4, iterations: int = 2, subprocess: bool = True, seed: int = 0) -> float:
    """Training samples/s of the paper's stack: SB3 PPO (same settings) on myosuite TrackEnvs in a
    SubprocVecEnv (or DummyVecEnv), after one warm-up iteration."""
    import functools

    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from myodex.rl.config import TrainConfig
    from myodex.rl.training import build_model

    factories = [functools.partial(make_track_env, task) for _ in range(num_envs)]
    venv = SubprocVecEnv(factories) if subprocess else DummyVecEnv(factories)
    config = TrainConfig(tasks=task, num_envs=num_envs, seed=seed)
    model = build_model(venv, config)
    spi = config.ppo.samples_per_iteration
    model.learn(total_timesteps=spi)
    start = time.perf_counter()
    model.learn(total_timesteps=iterations * spi, reset_num_timesteps=False)
    rate = iterations * spi / (time.perf_counter() - start)
    venv.close()
    return float(rate)
