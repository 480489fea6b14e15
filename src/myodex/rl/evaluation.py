"""Policy evaluation with the paper's metrics: every (task, mode, episode) is one environment of a
single batch, so an evaluation of 14 tasks x 2 modes x 5 episodes costs one batched rollout."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from myodex.env.config import EnvConfig
from myodex.env.rollout import rollout
from myodex.env.tracking import TrackingBatch
from myodex.rl.policy import TrainedPolicy
from myodex.tasks import Task

MODES = ("deterministic", "stochastic", "expected")  # expected: the policy's expected control, noise-free
EVAL_SEED_OFFSET = 10_000  # evaluation episodes during training use their own fixed seed, the same every time
AVERAGED = ("success", "object_error", "orientation_error", "return", "episode_length", "max_lift",
            "steps_off_table", "lifted_success")


def evaluate(
    policy: TrainedPolicy,
    tasks: Sequence[Task],
    episodes: int = 5,
    modes: Sequence[str] = MODES,
    object_position_noise_mm: float = 0.0,  # replaces the env config's: the paper evaluates without
    seed: int = 0,
    env_config: EnvConfig | None = None,
) -> list[dict[str, Any]]:
    """One row per task and mode: mean S, E, O, return, length over ``episodes``; ``solved`` when the
    mean success reaches the env's ``solved_success`` (0.8). The env configuration defaults to the
    one the policy was trained with, so the observation layout always matches.

    Modes: ``deterministic`` (the mean action: the paper's evaluation), ``stochastic`` (sampled
    actions), ``expected`` (noise-free, but the control is the expectation of the control under the
    policy's Gaussian, ``TrackingBatch.expected_controls``: what the stochastic policy applies on
    average, which the mean action is not under the nonlinear muscle maps). The simulation is
    deterministic, so without reset or observation noise every deterministic or expected episode of
    a task is the same episode: those modes then run once (their rows say ``episodes: 1``).
    """
    unknown = set(modes) - set(MODES)
    if unknown or not modes:
        raise ValueError(f"modes must be a non-empty subset of {MODES}, got {list(modes)}")
    if episodes < 1:
        raise ValueError("episodes must be >= 1")
    config = (env_config or policy.train_config.env).for_evaluation(object_position_noise_mm / 1000.0)
    noiseless = config.object_position_noise == 0
    repeats = {mode: 1 if mode != "stochastic" and noiseless else episodes for mode in modes}
    slots = [(mode, task) for mode in modes for task in tasks for _ in range(repeats[mode])]
    batch = TrackingBatch([task for _, task in slots], config, seed=seed)
    if batch.layout.size != policy.model.observation_space.shape[0]:
        raise ValueError(f"{policy.path}: policy observes {policy.model.observation_space.shape[0]} floats, "
                         f"this environment configuration gives {batch.layout.size}")
    mode_of = np.array([mode for mode, _ in slots])
    rng = np.random.default_rng([seed, 1])
    expected = mode_of == "expected"

    def step(observation: np.ndarray):
        mean, std = policy.distribution(observation)
        sample = mean + std * rng.standard_normal(mean.shape).astype(np.float32)
        controls = batch.controls(policy.squash(np.where((mode_of == "stochastic")[:, None], sample, mean)))
        if expected.any():
            controls[expected] = batch.expected_controls(mean, std, policy.squash)[expected]
        return batch.step_controls(controls)

    finished: list[dict[str, Any]] = [{}] * len(slots)
    for done in rollout(batch, step):
        for i in done.ended[done.first_episode[done.ended]]:
            finished[i] = batch.episode_metrics(i)
    rows = []
    for mode in modes:
        for task in tasks:
            episodes_metrics = [m for (md, t), m in zip(slots, finished) if md == mode and t.name == task.name]
            row = {"task": task.name, "mode": mode, "episodes": len(episodes_metrics)}
            for key in AVERAGED:
                values = [m[key] for m in episodes_metrics]
                row[key] = float("nan") if np.isnan(values).all() else float(np.nanmean(values))
            row["solved"] = bool(row["success"] >= config.solved_success)
            rows.append(row)
    return rows
