"""Adroit pre-grasps retargeted from the MyoHand's: no Adroit pre-grasp ships with the MyoDM tasks.

For each task, the MyoHand's repaired pre-grasp gives the world positions of ten hand keypoints (five
fingertips, the four finger knuckles and the thumb's metacarpophalangeal joint) with the object at its
start pose; both scenes mount the object identically, so the Adroit sees the same object pose. Damped
least squares on the 30 Adroit joints (joint ranges clipped, the coupled distal joints' tendon limits
projected after every step) places the Adroit's matching keypoints there, from the best of a few arm
starts; ``repair_posture`` (the MyoHand's repair) then pushes the hand out of the object and the table.
``scripts/adroit_pregrasps.py`` runs this for every task and stores the result as package data.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import mujoco
import numpy as np

from myodex.env.muscle_hold import PENETRATION_TOLERANCE, repair_posture

# (MyoHand, Adroit) keypoint pairs: ("site"|"body", name). Body keypoints are the body frame origins,
# which sit on the joint axes (knuckles).
KEYPOINTS: tuple[tuple[tuple[str, str], tuple[str, str]], ...] = (
    (("site", "THtip"), ("site", "S_thtip")),
    (("site", "IFtip"), ("site", "S_fftip")),
    (("site", "MFtip"), ("site", "S_mftip")),
    (("site", "RFtip"), ("site", "S_rftip")),
    (("site", "LFtip"), ("site", "S_lftip")),
    (("body", "proxph2"), ("body", "ffproximal")),
    (("body", "proxph3"), ("body", "mfproximal")),
    (("body", "proxph4"), ("body", "rfproximal")),
    (("body", "proxph5"), ("body", "lfproximal")),
    (("body", "proximal_thumb"), ("body", "thmiddle")),
)
KEYPOINT_NAMES = ("thumb_tip", "index_tip", "middle_tip", "ring_tip", "little_tip",
                  "index_knuckle", "middle_knuckle", "ring_knuckle", "little_knuckle", "thumb_mcp")
DAMPING = 1e-3  # m^2, damped least squares
MAX_STEP = 0.1  # rad or m per joint and iteration
ARM_STARTS = {3: (-1.0, 0.0, 1.0), 4: (-1.0, 0.0, 1.0), 5: (-2.0, -1.0, 0.0, 1.0, 2.0)}  # ARRx/y/z seeds (rad)


@dataclass(frozen=True)
class Retargeted:
    qpos: np.ndarray  # (robot dofs + 6,) Adroit start: robot joints, then the object's pose (as the MyoHand's)
    residual_ik: np.ndarray  # (10,) m, keypoint distance after the IK
    residual: np.ndarray  # (10,) m, after pushing out of penetration (what is stored)
    penetration: float  # m, deepest remaining robot-world contact (0 if none)
    tendon_violation: float  # m, largest coupled-joint tendon outside its range


def keypoints(model: mujoco.MjModel, data: mujoco.MjData, which: int) -> np.ndarray:
    """(10, 3) world keypoints; ``which`` 0: MyoHand names, 1: Adroit names (``data`` after kinematics)."""
    points = []
    for pair in KEYPOINTS:
        kind, name = pair[which]
        points.append(data.site(name).xpos if kind == "site" else data.body(name).xpos)
    return np.array(points)


def _jacobian(model: mujoco.MjModel, data: mujoco.MjData, dofs: int) -> np.ndarray:
    """(30, dofs) position Jacobian of the Adroit keypoints."""
    rows, jac = [], np.zeros((3, model.nv))
    for _, (kind, name) in KEYPOINTS:
        if kind == "site":
            mujoco.mj_jacSite(model, data, jac, None, model.site(name).id)
        else:
            mujoco.mj_jacBody(model, data, jac, None, model.body(name).id)
        rows.append(jac[:, :dofs].copy())
    return np.concatenate(rows)


def project_tendons(model: mujoco.MjModel, q: np.ndarray, dofs: int, sweeps: int = 5) -> np.ndarray:
    """``q`` with every limited fixed tendon over the first ``dofs`` joints moved into its range
    (minimum-norm change per tendon), then clipped to the joint ranges; a few sweeps."""
    q = q.copy()
    low, high = model.jnt_range[:dofs, 0], model.jnt_range[:dofs, 1]
    for _ in range(sweeps):
        for t in np.flatnonzero(model.tendon_limited):
            wraps = range(model.tendon_adr[t], model.tendon_adr[t] + model.tendon_num[t])
            joints = np.array([model.jnt_qposadr[model.wrap_objid[w]] for w in wraps])
            coef = np.array([model.wrap_prm[w] for w in wraps])
            if joints.max() >= dofs:
                continue
            length = coef @ q[joints]
            target = np.clip(length, *model.tendon_range[t])
            q[joints] += coef * (target - length) / (coef @ coef)
        q[:dofs] = np.clip(q[:dofs], low, high)
    return q


def tendon_violation(model: mujoco.MjModel, q: np.ndarray) -> float:
    worst = 0.0
    for t in np.flatnonzero(model.tendon_limited):
        wraps = range(model.tendon_adr[t], model.tendon_adr[t] + model.tendon_num[t])
        length = sum(model.wrap_prm[w] * q[model.jnt_qposadr[model.wrap_objid[w]]] for w in wraps)
        low, high = model.tendon_range[t]
        worst = max(worst, low - length, length - high)
    return float(worst)


def solve_ik(model: mujoco.MjModel, q0: np.ndarray, targets: np.ndarray, dofs: int, iterations: int,
             weights: np.ndarray | None = None) -> np.ndarray:
    """Damped least squares from ``q0`` towards ``targets`` (10, 3), joint ranges and tendons enforced."""
    data = mujoco.MjData(model)
    q = q0.copy()
    low, high = model.jnt_range[:dofs, 0], model.jnt_range[:dofs, 1]
    w = np.repeat(np.ones(len(KEYPOINTS)) if weights is None else weights, 3)
    for _ in range(iterations):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        error = w * (targets - keypoints(model, data, 1)).ravel()
        jac = w[:, None] * _jacobian(model, data, dofs)
        step = jac.T @ np.linalg.solve(jac @ jac.T + DAMPING * np.eye(len(error)), error)
        q[:dofs] = np.clip(q[:dofs] + np.clip(step, -MAX_STEP, MAX_STEP), low, high)
        q = project_tendons(model, q, dofs, sweeps=1)
    return q


def _distances(model: mujoco.MjModel, q: np.ndarray, targets: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    return np.linalg.norm(keypoints(model, data, 1) - targets, axis=1)


def max_penetration(model: mujoco.MjModel, q: np.ndarray, dofs: int) -> float:
    """Deepest contact between the robot and anything else (object, table), m."""
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    root = model.body_rootid[model.jnt_bodyid[0]]
    deepest = 0.0
    for contact in data.contact[:data.ncon]:
        robot = [model.body_rootid[model.geom_bodyid[g]] == root for g in (contact.geom1, contact.geom2)]
        if robot[0] != robot[1]:
            deepest = max(deepest, -contact.dist)
    return float(deepest)


def retarget(myohand: mujoco.MjModel, myohand_qpos: np.ndarray, adroit: mujoco.MjModel, adroit_dofs: int,
             object_body: int, seed_iterations: int = 60, iterations: int = 400) -> Retargeted:
    """The Adroit pre-grasp matching the MyoHand pre-grasp ``myohand_qpos`` (see the module docstring)."""
    data = mujoco.MjData(myohand)
    data.qpos[:] = myohand_qpos
    mujoco.mj_kinematics(myohand, data)
    targets = keypoints(myohand, data, 0)
    start = np.zeros(adroit.nq)
    start[adroit_dofs:] = myohand_qpos[-6:]  # the same object pose: both scenes mount it identically
    low, high = adroit.jnt_range[:adroit_dofs, 0], adroit.jnt_range[:adroit_dofs, 1]
    start[:adroit_dofs] = np.clip(0.0, low, high)
    palm_only = np.array([0.3] * 5 + [1.0] * 5)  # arm seeds: place the palm (knuckles) first
    best, best_cost = start, np.inf
    for angles in itertools.product(*ARM_STARTS.values()):
        q0 = start.copy()
        q0[list(ARM_STARTS)] = np.clip(angles, low[list(ARM_STARTS)], high[list(ARM_STARTS)])
        q = solve_ik(adroit, q0, targets, adroit_dofs, seed_iterations, palm_only)
        cost = float(np.sum((palm_only * _distances(adroit, q, targets)) ** 2))
        if cost < best_cost:
            best, best_cost = q, cost
    q = solve_ik(adroit, best, targets, adroit_dofs, iterations)
    residual_ik = _distances(adroit, q, targets)
    q = repair_posture(adroit, q, slice(0, adroit_dofs), object_body)
    q = project_tendons(adroit, q, adroit_dofs)
    return Retargeted(q, residual_ik, _distances(adroit, q, targets), max_penetration(adroit, q, adroit_dofs),
                      tendon_violation(adroit, q))


__all__ = ["KEYPOINTS", "KEYPOINT_NAMES", "PENETRATION_TOLERANCE", "Retargeted", "max_penetration",
           "project_tendons", "retarget", "tendon_violation"]
