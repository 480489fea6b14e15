"""The one rollout loop over a ``TrackingBatch``, shared by evaluation, distillation, synergy
recording, rendering and the benchmarks (SB3 drives ``MyoDexVecEnv`` itself with the same reset rule).

Every env steps in lock-step; an env whose episode ends is reset at once, so no env runs past the
end of its reference table. Consumers read what they need from each yielded ``RolloutStep`` (the
batch is not reset until the consumer asks for the next step, so ``batch.episode_metrics(i)`` of an
env that just ended is its finished episode).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np

from myodex.env.tracking import StepResult, TrackingBatch


@dataclass
class RolloutStep:
    observation: np.ndarray  # what the step was chosen from, (N, obs)
    result: StepResult  # what the step did
    first_episode: np.ndarray  # (N,) bool: the env was still in its first episode during this step
    ended: np.ndarray  # env ids whose episode ended with this step (reset before the next step)


def rollout(batch: TrackingBatch, step: Callable[[np.ndarray], StepResult], steps: int | None = None
            ) -> Iterator[RolloutStep]:
    """Advance ``batch`` with ``step(observation) -> StepResult`` and yield every step.

    ``steps=None``: until every env has finished its first episode; envs that finish early go on
    in fresh episodes (``first_episode`` False) so the batch stays in lock-step. ``steps=N``: exactly
    N steps, episodes restarting as they end (a stream of samples).
    """
    first_episode = np.ones(batch.num_envs, dtype=bool)
    observation = batch.observe()
    for k in itertools.count():
        if steps is not None and k >= steps:
            return
        result = step(observation)
        ended = np.flatnonzero(result.terminated | result.truncated)
        yield RolloutStep(observation, result, first_episode.copy(), ended)
        first_episode[ended] = False
        if steps is None and not first_episode.any():
            return
        observation = result.observation
        if ended.size:
            batch.reset(ended)
            observation = batch.observe(ended)
