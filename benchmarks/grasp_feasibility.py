"""Can the MyoHand carry the object along its reference at all, once it holds the demonstrated grasp?

Separates the two halves of an unsolved task: *reaching* a grasp from the paper's pre-grasp, and
*holding and carrying* the object with it. Each episode starts at the last reference frame on which the
object still rests, with arm and hand at the demonstrated posture of that frame (clipped into the joint
ranges, moved out of the object: ``muscle_hold.grasp_starts``' last level) and the object at rest;
open-loop CEM (``myodex.rl.planning``'s scoring and knot parameterisation, the demonstrated shoulder
as the start guess, +0.2 on the hand-closing muscles) then searches muscle and shoulder commands for
the rest of the reference. ``--starts pregrasp`` runs the same search from the paper's start at t = 0.

Per row: S over the searched steps, S on the lifted frames, the highest lift, the steps off the table
(table contact sensor), and for the best sequence the fraction of the lifted-reference steps with a
thumb-and-two-finger grip (contact sensors). A carry with no grip and the object on the table is a
push or a tip, not a grasp. Prints a table; writes JSON only where ``--out`` says.

    python benchmarks/grasp_feasibility.py [--tasks duck-lift,mug-drink3,stamp-stamp1,cup-drink1] \
        [--starts grasp,pregrasp] [--iterations 15] [--population 64]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import time

import mujoco
import numpy as np

from myodex import physics as scene
from myodex.bench import write_record
from myodex.env import TrackingBatch
from myodex.env.muscle_hold import closing_actuators, grasp_starts, last_resting_frame
from myodex.env.rollout import rollout
from myodex.env.observation import HAND_DOF
from myodex.env.tracking import ACTION_SIZE, NUM_ARM
from myodex.rl.planning import PlanConfig, _expand, demonstrated_shoulder, score_sequences
from myodex.rl.recipes import get_recipe
from myodex.robots import get_robot
from myodex.tasks import resolve_tasks


class GraspStartBatch(TrackingBatch):
    """Every reset starts at ``start_step`` with ``start_qpos`` (object at rest), instead of the pre-grasp."""

    def __init__(self, tasks, config, seed, start_qpos: np.ndarray, start_step: int):
        self._start_qpos, self._start_step = start_qpos, start_step
        super().__init__(tasks, config, seed=seed)

    def reset(self, env_ids: np.ndarray) -> None:
        super().reset(env_ids)
        env_ids = np.asarray(env_ids, dtype=int)
        self.backend.set_state(env_ids, np.repeat(self._start_qpos[None], len(env_ids), axis=0))
        self.step_count[env_ids] = self._start_step


def grip_of(batch: TrackingBatch, actions: np.ndarray) -> dict:
    """Replay one sequence in every env (the physics is deterministic) and read env 0: the grip and the
    table contact on the steps where the reference is lifted."""
    batch.reset(np.arange(batch.num_envs))
    tiled = np.repeat(actions[None], batch.num_envs, axis=0)
    step = itertools.count()
    grips, on_table = [], []
    for done in rollout(batch, lambda _: batch.step(tiled[:, next(step)]), steps=len(actions)):
        if not done.first_episode[0]:
            break
        target, _ = batch.target_pose(batch.step_count)
        if target[0, 2] >= batch._lift_threshold[0]:
            grips.append(batch.grip()[0] >= 1.0)
            on_table.append(bool(batch.on_table()[0]))
    lifted = max(len(grips), 1)
    return {"grip_fraction": float(np.sum(grips) / lifted), "on_table_fraction": float(np.sum(on_table) / lifted),
            "lifted_steps_played": len(grips)}


DIGITS = {"thumb": ("proximal_thumb", "distal_thumb"), "index": ("proxph2", "midph2", "distph2"),
          "middle": ("proxph3", "midph3", "distph3"), "ring": ("proxph4", "midph4", "distph4"),
          "little": ("proxph5", "midph5", "distph5")}
REACH = 0.05  # m: distances are computed up to this far
TOUCH = 0.002  # m: a digit this close to the object touches it
SQUEEZE = 0.003  # m of penetration allowed (the contact solver's squeeze)


class GraspCost:
    """Kinematic cost of a MyoHand posture as a grasp of the task's object at rest: the thumb and the two
    nearest fingers touching it (MuJoCo geom distances), on opposite sides (thumb and finger contact
    directions from the touched piece's centre), no hand geom deeper than ``SQUEEZE`` in the object or
    inside the table, and near the demonstrated posture."""

    def __init__(self, model: mujoco.MjModel, qpos: np.ndarray, object_body: int, table_body: int):
        self.model, self.data, self.qpos = model, mujoco.MjData(model), qpos.copy()
        geoms = [g for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]]
        self.object_geoms = [g for g in geoms if model.geom_bodyid[g] == object_body]
        self.table_geoms = [g for g in geoms if model.geom_bodyid[g] == table_body]
        self.hand_geoms = [g for g in geoms if model.geom_bodyid[g] not in (object_body, table_body, 0)]
        body_of = {g: model.body(model.geom_bodyid[g]).name for g in self.hand_geoms}
        self.digit_geoms = {k: [g for g in self.hand_geoms if body_of[g] in bodies] for k, bodies in DIGITS.items()}
        self._fromto = np.zeros(6)

    def _nearest(self, geoms, targets) -> tuple[float, np.ndarray, int]:
        best = (REACH, np.zeros(3), -1)
        for g in geoms:
            for o in targets:
                distance = mujoco.mj_geomDistance(self.model, self.data, g, o, REACH, self._fromto)
                if distance < best[0]:
                    best = (distance, self._fromto[3:].copy(), o)  # the point on the object
        return best

    def __call__(self, q: np.ndarray) -> tuple[float, dict]:
        self.data.qpos[:] = self.qpos
        self.data.qpos[:HAND_DOF] = q
        mujoco.mj_kinematics(self.model, self.data)
        nearest = {k: self._nearest(g, self.object_geoms) for k, g in self.digit_geoms.items()}
        fingers = sorted((nearest[k][0], k) for k in DIGITS if k != "thumb")[:2]
        gap = lambda d: max(d - TOUCH, 0.0) / 0.01  # in cm
        cost = gap(nearest["thumb"][0]) ** 2 + sum(gap(d) ** 2 for d, _ in fingers)
        thumb_point, thumb_piece = nearest["thumb"][1], nearest["thumb"][2]
        opposition = []
        for _, finger in fingers:  # opposition: thumb and finger on opposite sides of the touched piece
            if thumb_piece >= 0 and nearest[finger][2] >= 0:
                centre = self.data.geom_xpos[thumb_piece]
                u, v = thumb_point - centre, nearest[finger][1] - centre
                opposition.append(float(u @ v / (np.linalg.norm(u) * np.linalg.norm(v) + 1e-9)))
                cost += (1.0 + opposition[-1]) / 2
        penetration = 0.0
        for g in self.hand_geoms:
            for o in self.object_geoms:
                penetration += max(-mujoco.mj_geomDistance(self.model, self.data, g, o, REACH, self._fromto) - SQUEEZE, 0.0)
            for o in self.table_geoms:
                penetration += max(-mujoco.mj_geomDistance(self.model, self.data, g, o, REACH, self._fromto), 0.0)
        cost += (penetration / 0.001) ** 2 + 0.01 * float(np.sum((q - self.qpos[:HAND_DOF]) ** 2))
        return cost, {"thumb_mm": 1000 * nearest["thumb"][0], "fingers": [(k, 1000 * d) for d, k in fingers],
                      "thumb_finger_cosine": opposition,
                      "penetration_mm": 1000 * penetration}


def synthesise_grasp(task, physics_config, pregrasp: str, seed: int = 0, population: int = 96,
                     iterations: int = 40, log=print) -> tuple[np.ndarray, dict]:
    """CEM over the arm and hand joints, from the demonstrated grasp of the last resting frame (clipped
    into the joint ranges, out of the object), for the lowest ``GraspCost``."""
    model = scene.load_model(task.object, physics_config)
    start = grasp_starts(task.name, physics_config, pregrasp)[-1]
    cost = GraspCost(model, start, model.body(task.object).id, model.body(get_robot("myohand").table_body).id)
    low, high = model.jnt_range[:HAND_DOF].T
    std = np.full(HAND_DOF, 0.3)
    std[:3], std[3:NUM_ARM] = 0.02, 0.1  # the arm's root: 2 cm, 0.1 rad
    mean, rng = start[:HAND_DOF].copy(), np.random.default_rng(seed)
    best = (np.inf, mean, {})
    for iteration in range(iterations):
        samples = np.clip(mean + std * rng.standard_normal((population, HAND_DOF)), low, high)
        samples[0] = mean
        scored = [cost(q) for q in samples]
        order = np.argsort([c for c, _ in scored])
        if scored[order[0]][0] < best[0]:
            best = (scored[order[0]][0], samples[order[0]].copy(), scored[order[0]][1])
        elites = samples[order[: population // 8]]
        mean, std = elites.mean(axis=0), np.maximum(elites.std(axis=0), 0.005)
        if log and (iteration + 1) % 10 == 0:
            log(f"  {task.name} grasp synthesis {iteration + 1}/{iterations}: cost {best[0]:.3f} {best[2]}")
    qpos = start.copy()
    qpos[:HAND_DOF] = best[1]
    return qpos, {"cost": best[0], **best[2]}


def search(task, start: str, config: PlanConfig, log) -> dict:
    env = get_recipe("shaped-reach").env_config().for_evaluation()
    env = dataclasses.replace(env, num_threads=1)
    synthesis = {}
    if start in ("grasp", "synthesised"):
        step = last_resting_frame(task)
        if start == "grasp":
            qpos = grasp_starts(task.name, env.physics, env.pregrasp)[-1]
        else:
            qpos, synthesis = synthesise_grasp(task, env.physics, env.pregrasp, config.seed, log=log)
        batch = GraspStartBatch([task] * config.population, env, config.seed, qpos, step)
    else:
        step = 0
        batch = TrackingBatch([task] * config.population, env, seed=config.seed)
    horizon = task.horizon - step
    shoulder_steps = demonstrated_shoulder(batch, task)[step:]
    rng = np.random.default_rng(config.seed)
    knot_at = np.round(np.linspace(0, horizon - 1, config.knots)).astype(int)
    mean = np.zeros((config.knots, ACTION_SIZE))
    mean[:, :NUM_ARM] = shoulder_steps[knot_at]
    mean[:, closing_actuators(batch.backend.models[0])] = config.closure
    std = np.full_like(mean, config.muscle_std)
    std[:, :NUM_ARM] = config.shoulder_std
    best = (-np.inf, None, None)
    began = time.perf_counter()
    for iteration in range(config.iterations):
        knots = np.clip(mean + std * rng.standard_normal((config.population,) + mean.shape), -1.0, 1.0)
        knots[0] = mean
        actions = _expand(knots, horizon)
        score, metrics = score_sequences(batch, actions, config)
        order = np.argsort(score)[::-1]
        if score[order[0]] > best[0]:
            best = (float(score[order[0]]), actions[order[0]], metrics[order[0]])
        elites = knots[order[:config.elites]]
        mean, std = elites.mean(axis=0), np.maximum(elites.std(axis=0), config.min_std)
        log(f"  {task.name} from {start}: iteration {iteration + 1}/{config.iterations} best S "
            f"{best[2]['success']:.3f}, lift {best[2]['max_lift'] * 100:.1f} cm, off table {best[2]['steps_off_table']}")
    score, actions, metrics = best
    grip = grip_of(batch, actions)
    # the episode's S is over the task's whole horizon; here over the steps searched (from ``step``)
    return {"task": task.name, "start": start, "start_step": step, "searched_steps": horizon,
            "success": metrics["success"] * task.horizon / horizon, "lifted_success": metrics["lifted_success"],
            "max_lift_cm": 100 * metrics["max_lift"], "steps_off_table": metrics["steps_off_table"],
            "episode_length": metrics.get("episode_length"), **grip, "score": score,
            "seconds": time.perf_counter() - began, "rollouts": config.iterations * config.population,
            "synthesis": synthesis}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="duck-lift,mug-drink3,stamp-stamp1,cup-drink1")
    parser.add_argument("--starts", default="grasp", help="comma list of grasp, synthesised, pregrasp")
    parser.add_argument("--iterations", type=int, default=PlanConfig.iterations)
    parser.add_argument("--population", type=int, default=PlanConfig.population)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quiet", action="store_true")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    starts = args.starts.split(",")
    unknown = set(starts) - {"grasp", "synthesised", "pregrasp"}
    if unknown:
        parser.error(f"--starts: unknown start(s) {sorted(unknown)}; use grasp, synthesised and/or pregrasp")
    config = PlanConfig(iterations=args.iterations, population=args.population, seed=args.seed)
    log = (lambda _: None) if args.quiet else (lambda line: print(line, flush=True))
    rows = []
    header = (f"{'task':14s} {'start':8s} {'from step':>9s} {'S':>6s} {'lifted S':>8s} {'max lift':>9s} "
              f"{'off table':>9s} {'grip':>5s} {'on table':>8s} {'min':>5s}")
    for task in resolve_tasks(args.tasks):
        for start in starts:
            rows.append(search(task, start, config, log))
    print(header)
    for row in rows:
        print(f"{row['task']:14s} {row['start']:8s} {row['start_step']:9d} {row['success']:6.3f} "
              f"{row['lifted_success']:8.3f} {row['max_lift_cm']:7.1f}cm {row['steps_off_table']:9d} "
              f"{row['grip_fraction']:5.2f} {row['on_table_fraction']:8.2f} {row['seconds'] / 60:5.1f}")
    write_record(args.out, {"plan_config": dataclasses.asdict(config), "rows": rows})


if __name__ == "__main__":
    main()
