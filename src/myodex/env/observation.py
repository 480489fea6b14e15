"""Observation layout: named slices of one flat float32 vector (documented in docs/environment.md)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from myodex import rotations

HAND_DOF = 29  # the MyoHand's arm + hand joints (``Robot.robot_dofs``; the Adroit has 30)
NUM_ARM = 6  # the shoulder dofs, first in qpos and in the actuators


@dataclass(frozen=True)
class ObservationLayout:
    lookahead: tuple[int, ...]
    time_dims: int
    muscle_activations: int = 0  # 39 when the observation includes the muscles' activation state
    robot_dofs: int = HAND_DOF  # arm + hand joints: 29 (MyoHand), 30 (Adroit)

    @property
    def parts(self) -> list[tuple[str, int]]:
        parts = [
            ("hand_qpos", self.robot_dofs),  # 6 arm + 23 (MyoHand) or 24 (Adroit) hand joint positions
            ("hand_qvel", self.robot_dofs),
            ("object_pos", 3),  # object position, reference frame
            ("object_quat", 4),
            ("object_vel", 6),  # object joint velocities: 3 linear (m/s), 3 intrinsic-xyz angle rates
            ("hand_to_object", 3),  # object COM minus wrist COM (MyoHand lunate, Adroit wrist), world frame
        ]
        for k in self.lookahead:
            parts.append((f"target_pos_error_{k}", 3))  # target(t+k) position minus object position
            parts.append((f"target_rotation_{k}", 4))  # rotation from object to target(t+k), w >= 0
        parts.append(("time_encoding", self.time_dims))
        if self.muscle_activations:
            parts.append(("muscle_activation", self.muscle_activations))  # MuJoCo act, in [0, 1]
        return parts

    @property
    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, size in self.parts:
            out[name] = slice(start, start + size)
            start += size
        return out

    @property
    def size(self) -> int:
        return sum(size for _, size in self.parts)


def time_encoding(step: np.ndarray, dims: int) -> np.ndarray:
    """Vaswani et al. sinusoidal encoding of integer steps: sin/cos pairs at 1/10000^(2i/dims)."""
    frequencies = 1.0 / 10000.0 ** (np.arange(dims // 2) * 2.0 / dims)
    angles = np.asarray(step, dtype=float)[:, None] * frequencies
    return np.concatenate([np.sin(angles), np.cos(angles)], axis=1)


def build_observation(
    layout: ObservationLayout,
    qpos: np.ndarray,
    qvel: np.ndarray,
    object_pos: np.ndarray,
    object_quat: np.ndarray,
    hand_to_object: np.ndarray,
    target_pos: np.ndarray,  # (N, len(lookahead), 3)
    target_quat: np.ndarray,  # (N, len(lookahead), 4)
    step: np.ndarray,
    activation: np.ndarray | None = None,  # (N, 39), when the layout observes muscle activations
) -> np.ndarray:
    n, dofs = qpos.shape[0], layout.robot_dofs
    pieces = [
        qpos[:, :dofs],
        qvel[:, :dofs],
        object_pos,
        object_quat,
        qvel[:, dofs : dofs + 6],
        hand_to_object,
    ]
    position_error = target_pos - object_pos[:, None, :]
    rotation = rotations.relative(object_quat[:, None, :], target_quat)
    pieces.append(np.concatenate([position_error, rotation], axis=2).reshape(n, -1))
    pieces.append(time_encoding(step, layout.time_dims))
    if layout.muscle_activations:
        pieces.append(activation)
    return np.concatenate(pieces, axis=1).astype(np.float32)
