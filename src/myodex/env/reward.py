"""Reward terms of the paper's eq. (1) and optional shaping terms, each returned by name so it can
be logged on its own. Terms are computed unscaled and weighted in one place by ``RewardConfig.scales``."""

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
    muscle_activation: np.ndarray,  # (N, 39) in [0, 1]; (N, 0) for a robot without muscles (no effort term)
    hand_object_distance: np.ndarray | None = None,  # (N,) m, object COM to wrist
    hand_pose_error: np.ndarray | None = None,  # (N,) rad^2, |q_robot - q_demonstrated(t)|^2 (arm and hand)
    hand_distance: np.ndarray | None = None,  # (N,) rad, |q_hand - q_demonstrated(t)| (the hand's joints only)
    grasp_distance: np.ndarray | None = None,  # (N,) rad, |q_hand - q_synthesised_grasp| (the hand's joints only)
    grip: np.ndarray | None = None,  # (N,) in [0, 1], thumb-finger opposition on the object (TrackingBatch.grip)
    object_on_table: np.ndarray | None = None,  # (N,) bool, the object touches the table (lift_off_table)
) -> dict[str, np.ndarray]:
    """Weighted terms; the reward is their sum. Terms with scale 0 are not computed (returned as 0)."""
    scales = config.scales()
    target_lifted = target_height >= lift_threshold
    zero = np.zeros_like(position_error, dtype=float)
    tracking = np.exp(-config.position_sharpness * position_error - config.orientation_sharpness * orientation_error)
    unscaled = {
        "tracking": lambda: tracking,
        "lift": lambda: ((object_height >= lift_threshold) & target_lifted
                         & (~object_on_table if config.lift_off_table else True)).astype(float),
        # Position-controlled robots have none: TCDM's ObjectMimic reward (Adroit) has no effort term.
        "effort": lambda: -np.sqrt(np.mean(np.square(muscle_activation), axis=1)) if muscle_activation.shape[1] else zero,
        "lifted_tracking": lambda: tracking * target_lifted,
        "proximity": lambda: np.exp(-config.proximity_sharpness * hand_object_distance),
        "hand_pose": lambda: np.exp(-config.hand_pose_sharpness * hand_pose_error),
        "coarse_tracking": lambda: np.exp(-config.coarse_position_sharpness * position_error),
        "coarse_hand_pose": lambda: np.exp(-config.coarse_hand_pose_sharpness * hand_distance),
        "grip": lambda: grip,
        "grasp_pose": lambda: np.exp(-config.grasp_pose_sharpness * grasp_distance),
    }
    return {name: scales[name] * term() if scales[name] else zero.copy() for name, term in unscaled.items()}
