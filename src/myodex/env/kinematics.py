"""Forward kinematics of a few bodies, vectorised over a batch of joint configurations.

The batched physics returns only the state (qpos, qvel, act); the observation and reward need the
pose of the object and of the wrist. Recomputing them here with numpy over the whole batch avoids a
per-environment ``mj_kinematics`` call from Python. Semantics follow MuJoCo's ``mj_kinematics`` for
hinge and slide joints (the only joint types in the MyoHand scene); ``tests/test_rotations_kinematics.py``
checks the result against MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from myodex import rotations


@dataclass(frozen=True)
class _JointStep:
    qpos_index: int
    is_slide: bool
    axis: np.ndarray  # (3,) in body frame
    anchor: np.ndarray  # (3,) in body frame
    qpos0: float


@dataclass(frozen=True)
class _BodyStep:
    pos: np.ndarray  # (3,) in parent frame
    rot: np.ndarray  # (3, 3) in parent frame
    joints: tuple[_JointStep, ...]


class BodyKinematics:
    """World pose of one body as a function of qpos, for a batch."""

    def __init__(self, model: mujoco.MjModel, body_name: str):
        body_id = model.body(body_name).id
        chain = []
        while body_id != 0:
            joints = []
            for j in range(model.body_jntadr[body_id], model.body_jntadr[body_id] + model.body_jntnum[body_id]):
                joint_type = model.jnt_type[j]
                if joint_type not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                    raise ValueError(f"body '{body_name}': joint {j} is neither hinge nor slide")
                address = model.jnt_qposadr[j]
                joints.append(
                    _JointStep(
                        qpos_index=int(address),
                        is_slide=joint_type == mujoco.mjtJoint.mjJNT_SLIDE,
                        axis=model.jnt_axis[j].copy(),
                        anchor=model.jnt_pos[j].copy(),
                        qpos0=float(model.qpos0[address]),
                    )
                )
            chain.append(
                _BodyStep(
                    pos=model.body_pos[body_id].copy(),
                    rot=rotations.to_matrix(model.body_quat[body_id]),
                    joints=tuple(joints),
                )
            )
            body_id = model.body_parentid[body_id]
        self._chain = tuple(reversed(chain))
        self.com_offset = model.body_ipos[model.body(body_name).id].copy()

    def pose(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body frame origin (N, 3) and rotation matrix (N, 3, 3) for qpos (N, nq)."""
        n = qpos.shape[0]
        pos = np.zeros((n, 3))
        rot = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        for body in self._chain:
            pos = pos + rot @ body.pos
            rot = rot @ body.rot
            for joint in body.joints:
                value = qpos[:, joint.qpos_index] - joint.qpos0
                if joint.is_slide:
                    pos = pos + (rot @ joint.axis) * value[:, None]
                else:
                    anchor = pos + rot @ joint.anchor
                    rot = rot @ rotations.axis_angle_matrix(joint.axis, value)
                    pos = anchor - rot @ joint.anchor
        return pos, rot

    def com(self, qpos: np.ndarray) -> np.ndarray:
        """Centre of mass (MuJoCo's ``xipos``), (N, 3)."""
        pos, rot = self.pose(qpos)
        return pos + rot @ self.com_offset
