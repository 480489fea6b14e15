"""Start-state repairs: the muscle activations that hold a hand posture at rest (static optimisation),
and the nearest pre-grasp inside the joint ranges and out of the object.

The muscle analogue of TCDM's action-mean warm start (the pre-grasp pose as the initial position
target): with ``muscle_action="hold"``, action 0 maps to the activations that hold the task's
pre-grasp instead of a uniform tone that folds the hand within 0.2 s.

At rest, MuJoCo's muscle force is affine in the activation, ``f_i(a_i) = f_i(0) + a_i (f_i(1) - f_i(0))``,
with the force-length curve and moment arms of the posture; so the generalised forces on the hand
joints are ``G a + g``. The activations solve ``min |G a + g + passive - bias|^2 + reg |a|^2`` with
``0 <= a <= 1`` on the 23 hand and wrist joints (contacts and joint limits left out: the pre-grasp is
where the hand should be before touching).
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np
from scipy.optimize import lsq_linear

from myodex.env.observation import HAND_DOF, NUM_ARM

HOLD_REGULARISATION = 1e-3  # weight of |a|^2 (N m)^2: among postures held equally well, the least effort


def muscle_gains(model: mujoco.MjModel, qpos: np.ndarray, dofs: slice,
                 qvel: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The affine map from the muscles' activations to the net generalised force on ``dofs`` at this state,
    ``f(a) = gain @ a + rest``: actuator plus passive forces minus the bias (gravity, Coriolis), contacts
    and joint limits left out. Returns (gain (len(dofs), muscles), rest (len(dofs),))."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    if qvel is not None:
        data.qvel[:] = qvel
    muscles = np.flatnonzero(model.actuator_dyntype == mujoco.mjtDyn.mjDYN_MUSCLE)

    def generalised_force(activation: np.ndarray) -> np.ndarray:
        data.act[:] = 0.0
        data.act[model.actuator_actadr[muscles]] = activation
        mujoco.mj_forward(model, data)
        return (data.qfrc_actuator + data.qfrc_passive - data.qfrc_bias)[dofs].copy()

    rest = generalised_force(np.zeros(len(muscles)))
    columns = [generalised_force(np.eye(len(muscles))[i]) - rest for i in range(len(muscles))]
    return np.array(columns).T, rest


def activations_for(gain: np.ndarray, rest: np.ndarray, force: np.ndarray) -> np.ndarray:
    """Activations in [0, 1] whose generalised force (``muscle_gains``) is nearest ``force``, the least
    effort among equals (``HOLD_REGULARISATION``)."""
    muscles = gain.shape[1]
    regularised = np.vstack([gain, np.sqrt(HOLD_REGULARISATION) * np.eye(muscles)])
    return lsq_linear(regularised, np.concatenate([force - rest, np.zeros(muscles)]), bounds=(0.0, 1.0)).x


def hold_activations(model: mujoco.MjModel, qpos: np.ndarray, hand_dofs: slice) -> np.ndarray:
    """(39,) activations in [0, 1] that best balance the hand joints of ``model`` at ``qpos``, at rest."""
    gain, rest = muscle_gains(model, qpos, hand_dofs)
    return activations_for(gain, rest, np.zeros(len(rest)))


@functools.cache
def task_hold_activations(task_name: str, physics, pregrasp: str) -> np.ndarray:
    """Hold activations of a task's pre-grasp (``EnvConfig.pregrasp``), once per task and physics."""
    from myodex import physics as scene
    from myodex.tasks import get_task

    model = scene.load_model(get_task(task_name).object, physics)
    return hold_activations(model, start_pregrasp(task_name, physics, pregrasp), slice(NUM_ARM, HAND_DOF))


def start_pregrasp(task_name: str, physics, pregrasp: str) -> np.ndarray:
    """The MyoHand start qpos (hand and object) for ``EnvConfig.pregrasp``: shipped or one of the repairs."""
    if pregrasp == "shipped":
        return shipped_pregrasp(task_name, HAND_DOF + 6)
    return repaired_pregrasp(task_name, physics, pregrasp)


def shipped_pregrasp(task_name: str, nq: int) -> np.ndarray:
    """The pre-grasp as the reference file gives it: hand ``robot_init``, object ``object_init``."""
    from myodex import rotations
    from myodex.tasks import get_task

    ref = get_task(task_name).reference
    qpos = np.zeros(nq)
    qpos[:HAND_DOF] = ref.init_hand_qpos
    qpos[HAND_DOF:HAND_DOF + 6] = np.concatenate([ref.init_object_pos, rotations.to_intrinsic_xyz(ref.init_object_quat)])
    return qpos


@functools.cache
def repaired_pregrasp(task_name: str, physics, mode: str = "repaired") -> np.ndarray:
    """The task's pre-grasp qpos (hand and object) after ``repair_posture``, once per task and physics.
    ``mode="repaired-hand"``: the first repair (wrist and fingers only, out of the object only), kept
    because the start posture decides whether exploration finds a lift (docs/learning.md)."""
    from myodex import physics as scene
    from myodex.tasks import get_task

    task = get_task(task_name)
    model = scene.load_model(task.object, physics)
    hand_only = mode == "repaired-hand"
    return repair_posture(model, shipped_pregrasp(task_name, model.nq), slice(NUM_ARM if hand_only else 0, HAND_DOF),
                          model.body(task.object).id, object_only=hand_only)


def grasp_start_levels(levels: int) -> tuple[float, ...]:
    """The fractions of the way from the pre-grasp to the grasp that ``grasp_init`` starts at: 1/n, ..., 1."""
    return tuple((i + 1) / levels for i in range(levels))


RESTING_TOLERANCE = 0.005  # m: the reference object still rests while it is this close to its start


def last_resting_frame(task) -> int:
    """The reference step of the last frame on which the object still rests (at least 1; the horizon
    when it never moves): where the demonstrated hand holds its grasp before the motion starts."""
    from myodex.tasks import CONTROL_DT

    times = np.arange(1, task.horizon + 1) * CONTROL_DT
    positions = task.reference.object_pose_at(times)[0]
    rest = task.reference.init_object_pos
    if np.linalg.norm(positions[0] - rest) > RESTING_TOLERANCE:  # object_init away from the motion (knife-lift,
        rest = positions[0]  # fryingpan-cook2, cylindersmall-lift, hand-pass1): the motion's first scored frame
    displacement = np.linalg.norm(positions - rest, axis=1)
    moved = displacement > RESTING_TOLERANCE
    # moved[i] is frame i + 1, so the index of the first moving frame is the last resting frame's number
    return max(int(np.argmax(moved)), 1) if moved.any() else task.horizon


def robot_start(task_name: str, physics, pregrasp: str, robot: str = "myohand") -> np.ndarray:
    """The task's start qpos on ``robot`` (its ``Robot.pregrasp`` under these settings)."""
    from myodex.env.config import EnvConfig
    from myodex.robots import get_robot

    return get_robot(robot).pregrasp(task_name, EnvConfig(robot=robot, physics=physics, pregrasp=pregrasp))


@functools.cache
def grasp_starts(task_name: str, physics, pregrasp: str, target: str = "demonstrated",
                 robot: str = "myohand", levels: int = 4, synthesis: str = "v1") -> np.ndarray:
    """(levels, nq) start postures between the task's pre-grasp and a grasp, one per
    ``grasp_start_levels(levels)``: arm and hand moved that fraction of the way to the grasp, then out of the
    object (``repair_posture``; the object stays at rest). ``target="demonstrated"`` (MyoHand): the
    demonstrated posture (clipped into the ranges) of the last reference frame on which the object still
    rests; there the fingers sit 7-26 mm inside the object (a kinematic squeeze), repaired they touch it,
    or not (stamp-stamp1). ``"synthesised"`` (any robot): ``grasp_synthesis.synthesised_grasp``, version
    ``synthesis`` (a hand-only version keeps the arm at the pre-grasp at every level)."""
    from myodex import physics as scene
    from myodex.robots import get_robot
    from myodex.tasks import get_task

    task = get_task(task_name)
    model = scene.load_model(task.object, physics, robot)
    start = robot_start(task_name, physics, pregrasp, robot)
    dofs = slice(0, get_robot(robot).robot_dofs)
    if target == "synthesised":
        from myodex.env.grasp_synthesis import synthesised_grasp

        grasp = synthesised_grasp(task_name, physics, pregrasp, robot, version=synthesis)[0][dofs]
    elif target == "demonstrated":
        get_robot(robot).require_myohand("starts toward the demonstrated grasp (grasp_target='demonstrated')")
        grasp = _demonstrated_posture(task, model)
    else:
        raise ValueError(f"grasp target must be 'demonstrated' or 'synthesised', got {target!r}")
    from myodex.env.grasp_synthesis import HAND_ONLY_VERSIONS

    # a grasp searched with the arm at the pre-grasp keeps it there: repaired out of the object by the hand alone
    repaired = (slice(get_robot(robot).arm_dofs, dofs.stop) if target == "synthesised" and synthesis in HAND_ONLY_VERSIONS
                else dofs)
    postures = []
    for level in grasp_start_levels(levels):
        qpos = start.copy()
        qpos[dofs] = start[dofs] + level * (grasp - start[dofs])
        postures.append(repair_posture(model, qpos, repaired, model.body(task.object).id, object_only=True))
    return np.array(postures)


def _demonstrated_posture(task, model: mujoco.MjModel) -> np.ndarray:
    """(29,) the MyoHand's arm and hand joints at the last resting reference frame, clipped into their ranges."""
    from myodex.tasks import CONTROL_DT

    return np.clip(task.reference.hand_qpos_at(last_resting_frame(task) * CONTROL_DT), *model.jnt_range[:HAND_DOF].T)


@functools.cache
def demonstrated_grasp(task_name: str, physics, pregrasp: str) -> np.ndarray:
    """(nq,) the MyoHand start with arm and hand at the demonstrated grasp (``_demonstrated_posture``), out of
    the object, the object at rest: the last level of ``grasp_starts`` toward the demonstrated grasp."""
    from myodex import physics as scene
    from myodex.tasks import get_task

    task = get_task(task_name)
    model = scene.load_model(task.object, physics)
    qpos = start_pregrasp(task_name, physics, pregrasp).copy()
    qpos[:HAND_DOF] = _demonstrated_posture(task, model)
    return repair_posture(model, qpos, slice(0, HAND_DOF), model.body(task.object).id, object_only=True)


def repaired_reference_states(task_name: str, physics, states: np.ndarray) -> np.ndarray:
    """(steps, 29 + 6) reference-state starts out of penetration: ``states`` (steps, 29 + 6: the reachable
    demonstrated hand, then the object's reference pose) with each start step's hand moved by ``repair_posture``
    out of the object and the table (the object raised out of the table where its reference pose is inside it).
    The demonstrated postures are retargeted motion capture, 1-2 cm inside the object on lifted frames, so a start
    at one kicks the object at the first step. Once per task, reference and code version (``disk_cache``)."""
    import hashlib

    from myodex import physics as scene
    from myodex.disk_cache import cached_array
    from myodex.tasks import get_task

    def compute() -> tuple[np.ndarray, dict]:
        task = get_task(task_name)
        model = scene.load_model(task.object, physics)
        body = model.body(task.object).id
        repaired = states.copy()
        for step in range(1, task.horizon):  # the steps a reference-state start is drawn from
            qpos = np.zeros(model.nq)
            qpos[:HAND_DOF + 6] = states[step]
            repaired[step] = repair_posture(model, qpos, slice(0, HAND_DOF), body)[:HAND_DOF + 6]
        return repaired, {}

    digest = hashlib.sha256(np.ascontiguousarray(states).tobytes()).hexdigest()
    return cached_array("reference-states", (task_name, physics, digest[:32]), compute)[0]


PENETRATION_TOLERANCE = 0.001  # m of hand-object penetration a repaired pre-grasp may keep
REPAIR_DAMPING = 1e-4  # m^2, damped least squares
MAX_REPAIR_STEP = 0.05  # rad


def repair_posture(model: mujoco.MjModel, qpos: np.ndarray, dofs: slice, object_body: int,
                   iterations: int = 200, step: float = 0.5, object_only: bool = False) -> np.ndarray:
    """The nearby start with the object out of the table and the arm and hand inside their joint
    ranges and out of the object and the table.

    Retargeted motion-capture pre-grasps sit outside joint limits (up to 1.4 rad), inside the object
    (up to 2 cm) and, on a few tasks, inside the table with the object (wineglass-toast1: fingers
    3 cm, the glass 3.7 cm); each kicks at the first step. The object is raised by its deepest table
    penetration; the ``dofs`` (arm and hand) are clipped into their ranges and moved along the contact
    Jacobians (damped least squares) until no contact of the hand with anything else is deeper than
    ``PENETRATION_TOLERANCE``. ``object_only``: only contacts with the object count and the object
    stays where it is (the first version of this repair).
    """
    data = mujoco.MjData(model)
    q = qpos.copy()
    joints = [j for j in range(model.njnt) if dofs.start <= model.jnt_qposadr[j] < dofs.stop]
    low, high = model.jnt_range[joints, 0], model.jnt_range[joints, 1]
    q[dofs] = np.clip(q[dofs], low, high)
    hand_root = model.body_rootid[model.jnt_bodyid[joints[0]]]
    object_z = model.jnt_qposadr[model.body_jntadr[object_body] + 2]  # the object's z slide

    def contacts():
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        for contact in data.contact[:data.ncon]:
            if contact.dist < -PENETRATION_TOLERANCE:
                yield contact, model.geom_bodyid[contact.geom1], model.geom_bodyid[contact.geom2]

    table_depth = [-c.dist for c, b1, b2 in contacts()
                   if object_body in (b1, b2) and hand_root not in (model.body_rootid[b1], model.body_rootid[b2])]
    q[object_z] += 0.0 if object_only else max(table_depth, default=0.0)
    jacobian = np.zeros((3, model.nv))
    for _ in range(iterations):
        rows, depths = [], []
        for contact, first, second in contacts():
            hand_first = model.body_rootid[first] == hand_root
            if hand_first == (model.body_rootid[second] == hand_root):
                continue  # not a hand-versus-world contact
            if object_only and object_body not in (first, second):
                continue
            hand = first if hand_first else second
            mujoco.mj_jac(model, data, jacobian, None, contact.pos, hand)
            away = -contact.frame[:3] if hand_first else contact.frame[:3]  # from the other body to the hand
            rows.append(away @ jacobian[:, dofs])
            depths.append(-contact.dist)
        if not rows:
            break
        rows = np.array(rows)  # damped least squares, at most MAX_REPAIR_STEP per joint and iteration
        dq = rows.T @ np.linalg.solve(rows @ rows.T + REPAIR_DAMPING * np.eye(len(rows)), step * np.array(depths))
        q[dofs] = np.clip(q[dofs] + np.clip(dq, -MAX_REPAIR_STEP, MAX_REPAIR_STEP), low, high)
    return q
