"""Adroit pre-grasps retargeted from the MyoHand's: no Adroit pre-grasp ships with the MyoDM tasks.

For each task, the MyoHand's repaired pre-grasp gives the world positions of ten hand keypoints (five
fingertips, the four finger knuckles and the thumb's metacarpophalangeal joint) with the object at its
start pose; both scenes mount the object identically, so the Adroit sees the same object pose. Damped
least squares on the 30 Adroit joints (joint ranges clipped, the coupled distal joints' tendon limits
projected after every step, joints kept out of their limit margins) places the Adroit's matching
keypoints there, from the best of a few arm starts. The Adroit's fingers are thicker than the MyoHand's, so adjacent fingers then overlap (up to
13 mm) and press apart at the first step: a last DLS phase keeps the keypoint rows and adds, for every
contact deeper than ``PENETRATION_TOLERANCE`` (finger-finger, hand-object, hand-table), a heavily
weighted row that separates it, so the hand moves out of penetration while staying near the targets.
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
CONTACT_WEIGHT = 10.0  # weight of a penetration row against a keypoint row (1) in the last phase


@dataclass(frozen=True)
class Retargeted:
    qpos: np.ndarray  # (robot dofs + 6,) Adroit start: robot joints, then the object's pose (as the MyoHand's)
    residual_ik: np.ndarray  # (10,) m, keypoint distance after the IK
    residual: np.ndarray  # (10,) m, after pushing out of penetration (what is stored)
    penetration: float  # m, deepest remaining robot-world contact (0 if none)
    self_penetration: float  # m, deepest remaining contact between two robot geoms
    tendon_violation: float  # m, largest coupled-joint tendon outside its range


def joint_bounds(model: mujoco.MjModel, dofs: int) -> tuple[np.ndarray, np.ndarray]:
    """The first ``dofs`` joints' ranges shrunk by their limit margin (the Adroit's: 0.01 m or rad): a
    start inside a margin has its limit constraint active and is pushed off it (1.6 cm on ARTx)."""
    margin = model.jnt_margin[:dofs]
    return model.jnt_range[:dofs, 0] + margin, model.jnt_range[:dofs, 1] - margin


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
    """``q`` (nq,) or a batch (..., nq) with every limited fixed tendon over the first ``dofs`` joints moved
    into its range (minimum-norm change per tendon), then clipped to the joint ranges; a few sweeps."""
    q = np.array(q, dtype=float)
    low, high = joint_bounds(model, dofs)
    for _ in range(sweeps):
        for t in np.flatnonzero(model.tendon_limited):
            wraps = range(model.tendon_adr[t], model.tendon_adr[t] + model.tendon_num[t])
            joints = np.array([model.jnt_qposadr[model.wrap_objid[w]] for w in wraps])
            coef = np.array([model.wrap_prm[w] for w in wraps])
            if joints.max() >= dofs:
                continue
            length = q[..., joints] @ coef
            target = np.clip(length, *model.tendon_range[t])
            q[..., joints] += ((target - length) / (coef @ coef))[..., None] * coef
        q[..., :dofs] = np.clip(q[..., :dofs], low, high)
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
    low, high = joint_bounds(model, dofs)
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


def _contacts(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray, self_contacts: bool):
    """Contacts at ``q`` between two robot geoms (``self_contacts``) or between the robot and the rest."""
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    root = model.body_rootid[model.jnt_bodyid[0]]
    for contact in data.contact[:data.ncon]:
        robot = [model.body_rootid[model.geom_bodyid[g]] == root for g in (contact.geom1, contact.geom2)]
        if (robot[0] and robot[1]) == self_contacts and (self_contacts or robot[0] != robot[1]):
            yield contact


def max_penetration(model: mujoco.MjModel, q: np.ndarray, self_contacts: bool = False) -> float:
    """Deepest contact between the robot and anything else (object, table), or within the robot, m."""
    return float(max((-c.dist for c in _contacts(model, mujoco.MjData(model), q, self_contacts)), default=0.0))


def _penetration_rows(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray, dofs: int):
    """(rows, depths) for every contact deeper than the tolerance that involves the robot: the rate at
    which each separates per joint velocity, and its depth (``data`` is left at ``q``)."""
    rows, depths = [], []
    first, second = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for self_contacts in (True, False):
        for contact in _contacts(model, data, q, self_contacts):
            if contact.dist >= -PENETRATION_TOLERANCE:
                continue
            mujoco.mj_jac(model, data, first, None, contact.pos, model.geom_bodyid[contact.geom1])
            mujoco.mj_jac(model, data, second, None, contact.pos, model.geom_bodyid[contact.geom2])
            rows.append(contact.frame[:3] @ (second - first)[:, :dofs])  # normal points from geom1 to geom2
            depths.append(-contact.dist)
    return rows, depths


def resolve_penetration(model: mujoco.MjModel, q: np.ndarray, targets: np.ndarray, dofs: int,
                        iterations: int = 150) -> np.ndarray:
    """DLS on the keypoint rows plus ``CONTACT_WEIGHT`` x one row per penetrating contact (module
    docstring), with a backtracking line search: a step is taken only where it lowers the keypoint
    error plus the weighted penetration (the coupled joints and duplicate contacts make the plain
    step overshoot)."""
    data = mujoco.MjData(model)
    q = q.copy()
    low, high = joint_bounds(model, dofs)

    def cost(candidate):
        rows, depths = _penetration_rows(model, data, candidate, dofs)  # runs mj_forward at candidate
        error = (targets - keypoints(model, data, 1)).ravel()
        return float(error @ error + CONTACT_WEIGHT**2 * np.sum(np.square(depths))), rows, depths, error

    current, rows, depths, error = cost(q)
    for _ in range(iterations):
        if not rows:
            break
        jac = np.concatenate([_jacobian(model, data, dofs), CONTACT_WEIGHT * np.array(rows)])
        goal = np.concatenate([error, CONTACT_WEIGHT * np.array(depths)])
        step = np.clip(jac.T @ np.linalg.solve(jac @ jac.T + DAMPING * np.eye(len(goal)), goal), -MAX_STEP, MAX_STEP)
        for fraction in (1.0, 0.5, 0.25, 0.125, 0.0625):
            candidate = q.copy()
            candidate[:dofs] = np.clip(q[:dofs] + fraction * step, low, high)
            candidate = project_tendons(model, candidate, dofs, sweeps=1)
            trial = cost(candidate)
            if trial[0] < current:
                q, (current, rows, depths, error) = candidate, trial
                break
        else:
            break  # no step lowers the cost: a local minimum
        data.qpos[:] = q
        mujoco.mj_forward(model, data)  # the Jacobians of the next step are taken at q
    return q


def retarget(myohand: mujoco.MjModel, myohand_qpos: np.ndarray, adroit: mujoco.MjModel, adroit_dofs: int,
             object_body: int, seed_iterations: int = 60, iterations: int = 400) -> Retargeted:
    """The Adroit pre-grasp matching the MyoHand pre-grasp ``myohand_qpos`` (see the module docstring)."""
    data = mujoco.MjData(myohand)
    data.qpos[:] = myohand_qpos
    mujoco.mj_kinematics(myohand, data)
    targets = keypoints(myohand, data, 0)
    start = np.zeros(adroit.nq)
    start[adroit_dofs:] = myohand_qpos[-6:]  # the same object pose: both scenes mount it identically
    low, high = joint_bounds(adroit, adroit_dofs)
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
    q = resolve_penetration(adroit, q, targets, adroit_dofs)
    q = project_tendons(adroit, repair_posture(adroit, q, slice(0, adroit_dofs), object_body), adroit_dofs)
    return Retargeted(q, residual_ik, _distances(adroit, q, targets), max_penetration(adroit, q),
                      max_penetration(adroit, q, self_contacts=True), tendon_violation(adroit, q))


__all__ = ["KEYPOINTS", "KEYPOINT_NAMES", "PENETRATION_TOLERANCE", "Retargeted", "max_penetration",
           "project_tendons", "resolve_penetration", "retarget", "tendon_violation"]
