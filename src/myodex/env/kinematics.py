"""Forward kinematics of a few bodies, vectorised over a batch of joint configurations.

The batched physics returns only the state (qpos, qvel, act); the observation and reward need the
pose of the object and of the wrist. Recomputing them here with numpy over the whole batch avoids a
per-environment ``mj_kinematics`` call from Python. Semantics follow MuJoCo's ``mj_kinematics`` for
hinge and slide joints (the only joint types in the MyoHand scene); ``tests/test_rotations_kinematics.py``
checks the result against MuJoCo.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import least_squares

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


def object_following_arm(model: mujoco.MjModel, arm_joint: int, arm_qpos: np.ndarray, object_pos: np.ndarray,
                         object_quat: np.ndarray, bounds: np.ndarray | None = None) -> np.ndarray:
    """Arm joint values (T, 6) that carry the hand rigidly with an object moving through world poses
    ``object_pos`` (T, 3) / ``object_quat`` (T, 4), starting from ``arm_qpos`` (6,) at pose 0.

    The wanted arm frame is the object's motion since pose 0 applied to the start frame, solved for the
    slides and the intrinsic xyz angles (``ArmFrame``). That solution ignores the joint ranges; given
    ``bounds`` (6, 2) on the joint values, each pose outside them is solved within them (``carry_within_range``).
    """
    frame = ArmFrame.of(model, arm_joint)
    start_pos, start_quat = frame.pose(arm_qpos)
    motion = rotations.multiply(object_quat, rotations.conjugate(object_quat[0])[None])
    pos = object_pos + np.einsum("tij,j->ti", rotations.to_matrix(motion), start_pos - object_pos[0])
    quat = rotations.multiply(motion, np.broadcast_to(start_quat, motion.shape))
    arm = frame.joints(pos, quat)
    if bounds is not None:
        arm = carry_within_range(frame, arm_qpos, object_pos, object_quat, arm, bounds)
    return arm


# How far inside a joint's range the in-range carry keeps its targets (m or rad), so the servo holds the joint
# off its limit, and the length that weighs an orientation error against a position error there: position first,
# as the success metric (its position within 1 cm); 1 rad of the object's orientation counts as 1 cm.
RANGE_MARGIN = 1e-3
ORIENTATION_LENGTH = 0.01


class ArmFrame:
    """The world frame of an arm that is a body on the world with 3 slides then 3 hinges (x, y, z of the body
    frame, anchored at its origin): ``T(p0 + R0 slides) R0 Rx Ry Rz`` with the body's mounting pose (p0, R0)
    (the MyoHand's is unrotated, the Adroit's forearm turned 90 degrees about z), and back."""

    def __init__(self, origin: np.ndarray, mount: np.ndarray):
        self.origin, self.mount = origin, mount
        self.to_world = rotations.to_matrix(mount)

    @classmethod
    def of(cls, model: mujoco.MjModel, arm_joint: int) -> "ArmFrame":
        """The frame of the arm whose first joint is ``arm_joint``; an error for any other joint layout."""
        body = model.jnt_bodyid[arm_joint]
        joints = list(range(arm_joint, arm_joint + 6))
        slide, hinge = mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE
        if (model.body_parentid[body] != 0 or [model.jnt_type[j] for j in joints] != [slide] * 3 + [hinge] * 3
                or not np.allclose(model.jnt_axis[joints], np.eye(3)[[0, 1, 2, 0, 1, 2]])
                or not np.allclose(model.jnt_pos[joints], 0) or any(model.jnt_bodyid[j] != body for j in joints)):
            raise ValueError("the object-following arm needs 3 slides and 3 hinges (x, y, z) at the origin of a "
                             "body on the world")
        return cls(model.body_pos[body], model.body_quat[body])

    def pose(self, arm_qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World position and quaternion of the frame at joint values ``arm_qpos`` (..., 6)."""
        pos = self.origin + arm_qpos[..., :3] @ self.to_world.T
        mount = np.broadcast_to(self.mount, arm_qpos.shape[:-1] + (4,))
        return pos, rotations.multiply(mount, rotations.from_intrinsic_xyz(arm_qpos[..., 3:6]))

    def joints(self, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
        """Joint values (..., 6) that put the frame at world ``pos`` / ``quat`` (ranges ignored)."""
        in_mount = rotations.multiply(np.broadcast_to(rotations.conjugate(self.mount), quat.shape), quat)
        return np.concatenate([(pos - self.origin) @ self.to_world, rotations.to_intrinsic_xyz(in_mount)], axis=-1)

    def holding(self, arm_qpos: np.ndarray, object_pos: np.ndarray, object_quat: np.ndarray):
        """A function of joint values (..., 6) giving the world pose of an object held rigidly as it is at
        ``object_pos`` / ``object_quat`` with the arm at ``arm_qpos``."""
        start_pos, start_quat = self.pose(arm_qpos)
        held_pos = rotations.to_matrix(start_quat).T @ (object_pos - start_pos)
        held_quat = rotations.multiply(rotations.conjugate(start_quat), object_quat)

        def carried(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            pos, quat = self.pose(q)
            return (pos + np.einsum("...ij,j->...i", rotations.to_matrix(quat), held_pos),
                    rotations.multiply(quat, np.broadcast_to(held_quat, quat.shape)))
        return carried


# Solved carries by their inputs: a batch is built for every evaluation, and solving myodex14's out-of-range poses
# takes about 15 s on this machine (one entry per task and configuration a process sees).
_CARRIES: dict[bytes, np.ndarray] = {}


def carry_within_range(frame: ArmFrame, arm_qpos: np.ndarray, object_pos: np.ndarray, object_quat: np.ndarray,
                       arm: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """``arm`` (T, 6), the exact rigid carry, with every pose outside ``bounds`` (6, 2) replaced by the
    in-range joint values whose rigidly held object lands nearest its wanted pose: position error plus
    ``ORIENTATION_LENGTH`` times the rotation vector of the orientation error, least squares, each pose
    started from the one before. With the synthesised grasp the MyoDM references leave the MyoHand's arm
    ranges on every myodex14 task; clipped there, the arm stops at a limit and the object leaves its path
    (benchmarks/arm_path_range.py). ``arm`` is a function of the other inputs, so they alone key the cache."""
    inputs = (frame.origin, frame.mount, arm_qpos, object_pos, object_quat, bounds)
    key = hashlib.sha1(b"".join(np.ascontiguousarray(a, dtype=float).tobytes() + bytes(str(np.shape(a)), "ascii")
                                for a in inputs)).digest()
    if key not in _CARRIES:
        _CARRIES[key] = _solve_within_range(frame, arm_qpos, object_pos, object_quat, arm, bounds)
    return _CARRIES[key].copy()


def _solve_within_range(frame: ArmFrame, arm_qpos: np.ndarray, object_pos: np.ndarray, object_quat: np.ndarray,
                        arm: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    low, high = bounds[:, 0] + RANGE_MARGIN, bounds[:, 1] - RANGE_MARGIN
    carried = frame.holding(arm_qpos, object_pos[0], object_quat[0])

    def residual(q: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
        held_pos, held_quat = carried(q)
        error = rotations.relative(quat, held_quat)
        turn = 2.0 * np.arctan2(np.linalg.norm(error[1:]), error[0])
        axis = error[1:] / max(np.linalg.norm(error[1:]), 1e-12)
        return np.concatenate([held_pos - pos, ORIENTATION_LENGTH * turn * axis])

    out, previous = arm.copy(), np.clip(arm_qpos, low, high)
    for t in range(len(arm)):
        if np.any(arm[t] < low) or np.any(arm[t] > high):
            out[t] = least_squares(residual, previous, bounds=(low, high), args=(object_pos[t], object_quat[t])).x
        previous = out[t]
    return out


def minimum_jerk(phase: np.ndarray | float) -> np.ndarray | float:
    """The minimum-jerk blend 10 s^3 - 15 s^4 + 6 s^5 of a phase s in [0, 1]: 0 to 1 with zero velocity and
    acceleration at both ends (planned approaches, scripted lifts and closings)."""
    return 10 * phase**3 - 15 * phase**4 + 6 * phase**5
