"""Can the MyoHand carry the object along its reference at all, once it holds a grasp?

Separates the two halves of an unsolved task: *reaching* a grasp from the paper's pre-grasp, and
*holding and carrying* the object with it. Each episode starts at the last reference frame on which the
object still rests, the object at rest, arm and hand at a grasp (``muscle_hold.grasp_starts``' last
level): ``--starts grasp``, the demonstrated posture of that frame (clipped into the joint ranges,
moved out of the object); ``synthesised``, the posture ``env/grasp_synthesis`` finds from it (thumb and
two fingers on the object, opposite); ``pregrasp``, the paper's start at t = 0. Open-loop CEM
(``myodex.rl.planning``'s scoring and knot parameterisation; the arm's start guess ``arm_guess``: the demonstrated
shoulder, or 0 where the recipe's action 0 carries the arm; +0.2 on the hand-closing muscles) then searches muscle
and shoulder commands for the rest of the reference, in the environment of ``--recipe``.

Per row: S over the searched steps, S on the lifted frames, the highest lift, the steps off the table
(table contact sensor), and for the best sequence, over the steps where the reference is lifted: the mean
grip term (1 with the thumb and two fingers on the object, 0.5 with the thumb and one), the fraction with
the thumb on it, and the fraction with the object on the table (contact sensors). A carry with the object
on the table is a push or a tip, not a grasp. Prints a table; writes JSON only where ``--out`` says.

    python benchmarks/grasp_feasibility.py [--tasks duck-lift,mug-drink3,stamp-stamp1,cup-drink1] \
        [--starts grasp,synthesised,pregrasp] [--recipe shaped-reach] [--synthesis v1|...|v5] [--iterations 15] \
        [--population 64]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import time

import numpy as np

from myodex.bench import write_record
from myodex.env import TrackingBatch
from myodex.env.grasp_synthesis import SYNTHESIS_VERSIONS, synthesised_grasp
from myodex.env.muscle_hold import demonstrated_grasp, grasp_starts, last_resting_frame
from myodex.env.rollout import rollout
from myodex.rl.planning import PlanConfig, arm_guess, cem_search
from myodex.rl.recipes import get_recipe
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
    """Replay one sequence in every env (the physics is deterministic) and read env 0 on the steps where
    the reference is lifted: the grip term (1: thumb and two fingers on the object, 0.5: thumb and one),
    whether the thumb touches, whether the object touches the table."""
    batch.reset(np.arange(batch.num_envs))
    tiled = np.repeat(actions[None], batch.num_envs, axis=0)
    step = itertools.count()
    grip, thumb, on_table = [], [], []
    for done in rollout(batch, lambda _: batch.step(tiled[:, next(step)]), steps=len(actions)):
        if not done.first_episode[0]:
            break
        target, _ = batch.target_pose(batch.step_count)
        if target[0, 2] >= batch._lift_threshold[0]:
            grip.append(batch.grip()[0])
            thumb.append(batch.backend.sensordata[0, batch._grip_columns[0]] > 0)
            on_table.append(bool(batch.on_table()[0]))
    mean = lambda values: float(np.mean(values)) if values else 0.0
    return {"mean_grip": mean(grip), "thumb_fraction": mean(thumb), "on_table_fraction": mean(on_table),
            "lifted_steps_played": len(grip)}


def search(task, start: str, config: PlanConfig, log, recipe: str, synthesis: str | None) -> dict:
    env = get_recipe(recipe).env_config().for_evaluation()
    env = dataclasses.replace(env, num_threads=1, grasp_synthesis=synthesis or env.grasp_synthesis)
    found = {}  # the synthesised grasp's search record
    if start in ("grasp", "synthesised"):
        step = last_resting_frame(task)
        if start == "grasp":
            qpos = demonstrated_grasp(task.name, env.physics, env.pregrasp)
        else:
            qpos = grasp_starts(task.name, env.physics, env.pregrasp, "synthesised", synthesis=env.grasp_synthesis)[-1]
            found = synthesised_grasp(task.name, env.physics, env.pregrasp, version=env.grasp_synthesis)[1]
        batch = GraspStartBatch([task] * config.population, env, config.seed, qpos, step)
    else:
        step = 0
        batch = TrackingBatch([task] * config.population, env, seed=config.seed)
    began = time.perf_counter()
    score, actions, metrics = cem_search(batch, arm_guess(batch, task)[step:], config, log,
                                         f"  {task.name} from {start}:")
    horizon = len(actions)
    grip = grip_of(batch, actions)
    # the episode's S is over the task's whole horizon; here over the steps searched (from ``step``)
    return {"task": task.name, "start": start, "start_step": step, "searched_steps": horizon,
            "success": metrics["success"] * task.horizon / horizon, "lifted_success": metrics["lifted_success"],
            "max_lift_cm": 100 * metrics["max_lift"], "steps_off_table": metrics["steps_off_table"],
            "episode_length": metrics["episode_length"], **grip, "score": score,
            "seconds": time.perf_counter() - began, "rollouts": config.iterations * config.population,
            "synthesis": found}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="duck-lift,mug-drink3,stamp-stamp1,cup-drink1")
    parser.add_argument("--starts", default="grasp", help="comma list of grasp, synthesised, pregrasp")
    parser.add_argument("--iterations", type=int, default=PlanConfig.iterations)
    parser.add_argument("--population", type=int, default=PlanConfig.population)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--recipe", default="shaped-reach",
                        help="whose environment (physics, step, action maps) the search runs in; the default keeps "
                             "the numbers of the sessions that ran it, today's default recipe is "
                             "shaped-grasp-arm-in-range-led")
    parser.add_argument("--synthesis", default=None, choices=SYNTHESIS_VERSIONS,
                        help="the version of the grasp search (EnvConfig.grasp_synthesis; default: the recipe's)")
    parser.add_argument("--quiet", action="store_true")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    starts = args.starts.split(",")
    unknown = set(starts) - {"grasp", "synthesised", "pregrasp"}
    if unknown:
        parser.error(f"--starts: unknown start(s) {sorted(unknown)}; use grasp, synthesised and/or pregrasp")
    config = PlanConfig(iterations=args.iterations, population=args.population, seed=args.seed)
    log = None if args.quiet else (lambda line: print(line, flush=True))
    rows = []
    header = (f"{'task':14s} {'start':8s} {'from step':>9s} {'S':>6s} {'lifted S':>8s} {'max lift':>9s} "
              f"{'off table':>9s} {'grip':>5s} {'thumb':>5s} {'on table':>8s} {'min':>5s}")
    for task in resolve_tasks(args.tasks):
        for start in starts:
            rows.append(search(task, start, config, log, args.recipe, args.synthesis))
    print(header)
    for row in rows:
        print(f"{row['task']:14s} {row['start']:8s} {row['start_step']:9d} {row['success']:6.3f} "
              f"{row['lifted_success']:8.3f} {row['max_lift_cm']:7.1f}cm {row['steps_off_table']:9d} "
              f"{row['mean_grip']:5.2f} {row['thumb_fraction']:5.2f} {row['on_table_fraction']:8.2f} {row['seconds'] / 60:5.1f}")
    write_record(args.out, {"plan_config": dataclasses.asdict(config), "recipe": args.recipe, "synthesis": args.synthesis,
                            "rows": rows})


if __name__ == "__main__":
    main()
