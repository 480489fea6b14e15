"""Grasp synthesis: a hand posture that holds the task's object between the thumb and two fingers.

The demonstrated grasps cannot serve as targets on every task: clipped into the MyoHand's joint ranges
(10 of 23 hand joints of the stamp-stamp1 and cup-drink1 grasps sit at a limit) and moved out of the
object, stamp-stamp1's holds the thumb 24 mm off the stamp, and from it a search over muscle commands
only tips the stamp (``benchmarks/grasp_feasibility.py``). This search starts there (on the Adroit, which
has no demonstrated joints: at its pre-grasp) and moves arm and hand (kinematics only, inside the joint
ranges) to the lowest ``GraspCost``: the thumb and the two nearest fingers touching the object (MuJoCo
geom distances), thumb and fingers on opposite sides of the piece the thumb touches, no hand geom deeper
than ``SQUEEZE`` in the object or inside the table, and near the start posture.
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from myodex.disk_cache import cached_array
from myodex.env.observation import NUM_ARM

DIGITS = ("thumb", "index", "middle", "ring", "little")  # the order of Robot.grip_digits
REACH = 0.05  # m: geom distances are computed up to this far
TOUCH = 0.002  # m: a digit this close to the object touches it
SQUEEZE = 0.003  # m of hand-object penetration allowed (what the contact solver squeezes)
POSTURE_WEIGHT = 0.01  # per rad^2 from the start posture: among equal grasps, the nearest
# Versions of the search (EnvConfig.grasp_synthesis), each kept so that a run resumes with the starts it began with.
# "v1" (ninth session): opposition as the cosine of the thumb's and the finger's directions from the centre of the
# mesh piece the thumb touches; hand self-contacts and tendon limits unchecked. "v2" (tenth): opposition from the
# object's outward surface normals at the digits' nearest points (on the cup's cylinder v1 passed a thumb and finger
# nearly at right angles: v1 cosines -0.49 / 0.02, whose normals give -0.29 / -0.08; v2 finds -0.83 / -0.99);
# contacts between hand geoms count as penetration (v1's cup grasp overlaps the MyoHand's own geoms by 11.4 mm, its
# Adroit duck grasp two fingers by 4.6 mm); samples projected onto the tendon limits (the Adroit's coupled distal
# finger joints). "v3" (eleventh): v2's cost with the arm held at the pre-grasp, the hand's joints searched alone.
# The v1/v2 grasps move the arm too (stamp-stamp1: 4.6 cm), so a start part of the way there displaces the arm from
# the pre-grasp posture its action 0 holds: the servos then swing the hand back at the start, a motion the stamp
# policy uses to tip the stamp into its hand and that no pre-grasp start has (docs/learning.md, "Eleventh
# session"). "v4" (twenty-ninth): v2 with an undefined surface normal counted as no opposition. Where a digit is within
# 0.01 mm of the object, MuJoCo's two nearest points coincide and give no normal; v2 then scored the pair as
# perpendicular (cosine 0, half the cost of a same-side pair), a hole the search finds: v2's mouse-lift grasp has its
# thumb 0.008 mm from the mouse and both cosines exactly 0. "v5" (twenty-ninth): v4 searched again from other seeds
# until the best grasp so far has net opposition (its two thumb-finger cosines sum below 0), RESTARTS searches at most,
# the lowest cost kept: from seed 0 v4's mouse grasp has thumb and middle finger on the same side (cosines 0.82 /
# -0.17), from seed 1 they oppose (-0.32 / -0.76). Where the first search's grasp is opposed, v5's is v4's exactly.
# docs/environment.md has the measurements. "v6" (thirty-seventh): v2's grasp moved by a simulated close-and-lift
# (env/lift_test.py; position servos only): from the pre-grasp, v2's grasps close on the Adroit's duck and carry it but
# push the toothpaste, the mouse and the flashlight away (docs/adroit.md, "Lift-tested grasps").
SYNTHESIS_VERSIONS = ("v1", "v2", "v3", "v4", "v5", "v6")
LIFT_TESTED_VERSIONS = {"v6": "v2"}  # version -> the kinematic version whose grasp the lift test starts from
NORMAL_VERSIONS = ("v2", "v3", "v4", "v5")  # opposition from surface normals, self-contacts, tendon limits
UNDEFINED_NORMAL_UNOPPOSED = ("v4", "v5")  # an undefined normal scores as a same-side pair (cosine 1), not as 0
RESTART_VERSIONS = ("v5",)
RESTARTS = 4  # searches at most, seeds seed, seed + 1, ...
HAND_ONLY_VERSIONS = ("v3",)  # the arm stays at the pre-grasp
SEARCH = {"population": 96, "iterations": 30, "hand_std": 0.3, "translation_std": 0.02, "rotation_std": 0.1}


class GraspCost:
    """Cost of a robot posture (arm + hand joints) as a grasp of the object at rest, and its parts."""

    def __init__(self, model: mujoco.MjModel, qpos: np.ndarray, object_body: int, robot, version: str = "v1"):
        if version not in SYNTHESIS_VERSIONS:
            raise ValueError(f"grasp_synthesis must be one of {SYNTHESIS_VERSIONS}, got {version!r}")
        self.model, self.data, self.qpos, self.version = model, mujoco.MjData(model), qpos.copy(), version
        self.dofs = robot.robot_dofs
        table_body = model.body(robot.table_body).id
        geoms = [g for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]]
        self.object_geoms = [g for g in geoms if model.geom_bodyid[g] == object_body]
        self.table_geoms = [g for g in geoms if model.geom_bodyid[g] == table_body]
        self.hand_geoms = [g for g in geoms if model.geom_bodyid[g] not in (object_body, table_body, 0)]
        # each digit: its grip sensor's body and every body below it (as the grip term counts contacts)
        self.digit_geoms = {name: [g for g in self.hand_geoms if _below(model, model.geom_bodyid[g], model.body(body).id)]
                            for name, body in zip(DIGITS, robot.grip_digits)}
        self._fromto = np.zeros(6)
        self._hand_set = frozenset(self.hand_geoms)

    def _distance(self, geom: int, other: int) -> float:
        return mujoco.mj_geomDistance(self.model, self.data, geom, other, REACH, self._fromto)

    def _nearest(self, geoms: list[int]) -> tuple[float, np.ndarray, int, np.ndarray]:
        """Distance from the nearest of ``geoms`` to the object, the point on the object, the object geom, and
        the object's outward surface normal there (zero when the distance is too small to give one)."""
        best = (REACH, np.zeros(3), -1, np.zeros(3))
        for g in geoms:
            for o in self.object_geoms:
                distance = self._distance(g, o)
                if distance < best[0]:
                    # hand point minus object point, over the signed distance: outward whether apart or inside
                    normal = (self._fromto[:3] - self._fromto[3:]) / distance if abs(distance) > 1e-5 else np.zeros(3)
                    best = (distance, self._fromto[3:].copy(), o, normal)
        return best

    def __call__(self, robot_qpos: np.ndarray) -> tuple[float, dict]:
        self.data.qpos[:] = self.qpos
        self.data.qpos[:self.dofs] = robot_qpos
        mujoco.mj_kinematics(self.model, self.data)
        nearest = {k: self._nearest(g) for k, g in self.digit_geoms.items()}
        fingers = sorted((nearest[k][0], k) for k in DIGITS[1:])[:2]
        cost = _gap_cm(nearest["thumb"][0]) ** 2 + sum(_gap_cm(d) ** 2 for d, _ in fingers)
        thumb_point, thumb_piece = nearest["thumb"][1], nearest["thumb"][2]
        opposition = []
        for _, finger in fingers:  # cosine of the object's surface normals under the thumb and the finger
            if thumb_piece >= 0 and nearest[finger][2] >= 0:
                if self.version in NORMAL_VERSIONS:
                    u, v = nearest["thumb"][3], nearest[finger][3]
                else:
                    centre = self.data.geom_xpos[thumb_piece]
                    u, v = thumb_point - centre, nearest[finger][1] - centre
                undefined = self.version in UNDEFINED_NORMAL_UNOPPOSED and not (u.any() and v.any())
                opposition.append(1.0 if undefined else float(u @ v / (np.linalg.norm(u) * np.linalg.norm(v) + 1e-9)))
                cost += (1.0 + opposition[-1]) / 2
        penetration = sum(max(-self._distance(g, o) - SQUEEZE, 0.0) for g in self.hand_geoms for o in self.object_geoms)
        penetration += sum(max(-self._distance(g, o), 0.0) for g in self.hand_geoms for o in self.table_geoms)
        if self.version in NORMAL_VERSIONS:
            penetration += self._self_penetration()
        cost += (penetration / 0.001) ** 2 + POSTURE_WEIGHT * float(np.sum((robot_qpos - self.qpos[:self.dofs]) ** 2))
        return cost, {"thumb_mm": 1000 * nearest["thumb"][0], "fingers_mm": {k: 1000 * d for d, k in fingers},
                      "thumb_finger_cosine": opposition, "penetration_mm": 1000 * penetration}

    def _self_penetration(self) -> float:
        """Summed depth (m) of the contacts between two hand geoms that the model lets collide (a collision
        pass on the posture ``__call__`` set)."""
        mujoco.mj_collision(self.model, self.data)
        contacts = self.data.contact[:self.data.ncon]
        return float(sum(-c.dist for c in contacts if c.dist < 0 and c.geom1 in self._hand_set and c.geom2 in self._hand_set))


def _gap_cm(distance: float) -> float:
    """How far (cm) a digit is from touching the object."""
    return max(distance - TOUCH, 0.0) / 0.01


def _below(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    """``body`` is ``ancestor`` or in its subtree."""
    while body > 0:
        if body == ancestor:
            return True
        body = model.body_parentid[body]
    return False


@functools.cache
def synthesised_grasp(task_name: str, physics, pregrasp: str, robot: str = "myohand",
                      seed: int = 0, version: str = "v1") -> tuple[np.ndarray, dict]:
    """(nq,) posture with the object at rest, and its ``GraspCost`` parts: CEM over the arm's root and the
    hand joints (inside their ranges) from the demonstrated grasp of the last resting frame, out of the
    object (MyoHand), or from the pre-grasp (a robot without demonstrated joints); ``version``: one of
    ``SYNTHESIS_VERSIONS`` (``HAND_ONLY_VERSIONS``: the arm fixed at the pre-grasp, the MyoHand's search started from
    the demonstrated hand on that arm). Deterministic for a seed and version; on one idle core v1 3-8 s per MyoHand task,
    v2 1.1-1.8x that (``benchmarks/grasp_synthesis_versions.py``), once per process and code version
    (``disk_cache``: later processes read it)."""
    from myodex.env import lift_test

    key = (task_name, physics, pregrasp, robot, seed, version, SEARCH, lift_test.SEARCH)
    return cached_array("grasp", key, lambda: _synthesise(task_name, physics, pregrasp, robot, seed, version))


def _synthesise(task_name: str, physics, pregrasp: str, robot: str, seed: int, version: str) -> tuple[np.ndarray, dict]:
    """``synthesised_grasp``'s search."""
    from myodex import physics as scene
    from myodex.env.muscle_hold import demonstrated_grasp, robot_start
    from myodex.robots import get_robot
    from myodex.tasks import get_task

    task, hand = get_task(task_name), get_robot(robot)
    model = scene.load_model(task.object, physics, robot)
    if version in LIFT_TESTED_VERSIONS:  # the kinematic version's grasp, moved by the lift test, scored by its cost
        from myodex.env.lift_test import lift_tested_grasp

        kinematic = LIFT_TESTED_VERSIONS[version]
        grasp = synthesised_grasp(task_name, physics, pregrasp, robot, seed, kinematic)[0]
        tested, lift = lift_tested_grasp(task_name, physics, pregrasp, robot, grasp, seed)
        cost = GraspCost(model, tested, model.body(task.object).id, hand, kinematic)
        return tested, {**cost(tested[:hand.robot_dofs])[1], **lift}
    start = demonstrated_grasp(task_name, physics, pregrasp) if hand.muscles else robot_start(task_name, physics, pregrasp, robot)
    hand_only = version in HAND_ONLY_VERSIONS
    if hand_only and hand.muscles:  # the demonstrated hand on the pre-grasp arm, out of the object
        from myodex.env.muscle_hold import repair_posture

        start = start.copy()
        start[:NUM_ARM] = robot_start(task_name, physics, pregrasp, robot)[:NUM_ARM]
        start = repair_posture(model, start, slice(NUM_ARM, hand.robot_dofs), model.body(task.object).id, object_only=True)
    cost = GraspCost(model, start, model.body(task.object).id, hand, version)
    searches = [_search(model, cost, start, hand, hand_only, version, seed)]
    while version in RESTART_VERSIONS and len(searches) < RESTARTS and not _opposed(searches[0][1]):
        searches.append(_search(model, cost, start, hand, hand_only, version, seed + len(searches)))
        searches.sort(key=lambda found: found[1]["cost"])
    return searches[0]


def _opposed(parts: dict) -> bool:
    """The thumb opposes the two fingers on balance (their surface-normal cosines sum below 0)."""
    return bool(parts.get("thumb_finger_cosine")) and sum(parts["thumb_finger_cosine"]) < 0


def _search(model: mujoco.MjModel, cost: GraspCost, start: np.ndarray, hand, hand_only: bool, version: str,
            seed: int) -> tuple[np.ndarray, dict]:
    """One cross-entropy search from ``start``: (nq,) posture and its cost parts."""
    from myodex.env.retarget import project_tendons

    dofs = hand.robot_dofs
    low, high = model.jnt_range[:dofs].T
    std = np.full(dofs, SEARCH["hand_std"])
    std[:3], std[3:NUM_ARM] = SEARCH["translation_std"], SEARCH["rotation_std"]
    if hand_only:
        std[:NUM_ARM] = 0.0
    mean, rng = start[:dofs].copy(), np.random.default_rng(seed)
    population = SEARCH["population"]
    best_cost, best, parts = np.inf, mean, {}
    for _ in range(SEARCH["iterations"]):
        samples = np.clip(mean + std * rng.standard_normal((population, dofs)), low, high)
        samples[0] = mean
        if version in NORMAL_VERSIONS and model.tendon_limited.any():  # the Adroit's; the MyoHand has none
            samples = project_tendons(model, np.concatenate([samples, np.repeat(start[None, dofs:], population, 0)], 1), dofs)[:, :dofs]
        scored = [cost(q) for q in samples]
        order = np.argsort([c for c, _ in scored])
        if scored[order[0]][0] < best_cost:
            best_cost, best, parts = scored[order[0]][0], samples[order[0]].copy(), scored[order[0]][1]
        elites = samples[order[: population // 8]]
        mean, std = elites.mean(axis=0), np.maximum(elites.std(axis=0), 0.005)
        if hand_only:
            mean[:NUM_ARM], std[:NUM_ARM] = start[:NUM_ARM], 0.0
    qpos = start.copy()
    qpos[:dofs] = best
    return qpos, {"cost": float(best_cost), **parts}
