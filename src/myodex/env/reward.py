"""Reward terms of the paper's eq. (1), each returned by name so it can be logged on its own."""

from __future__ import annotations

import numpy as np

from myodex.env.config import RewardConfig


def reward_terms(
    config: RewardConfig,
    position_error: np.ndarray,  # (N,) m
    orientation_error: np.ndarray,  # (N,) rad
    object_height: np.ndarray,  # (N,) m, reference frame
    target_height: np.ndarray,  # (N,)
    lift_threshold: np.ndarray,  # (N,) initial object height + lift_height
    muscle_activation: np.ndarray,  # (N, 39) in [0, 1]
) -> dict[str, np.ndarray]:
    lifted = (object_height >= lift_threshold) & (target_height >= lift_threshold)
    effort = np.sqrt(np.mean(np.square(muscle_activation), axis=1))
    return {
        "tracking": config.tracking_scale
        * np.exp(-config.position_sharpness * position_error - config.orientation_sharpness * orientation_error),
        "lift": config.lift_scale * lifted.astype(float),
        "effort": -config.effort_scale * effort,
    }
