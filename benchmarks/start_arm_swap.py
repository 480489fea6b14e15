"""Does a policy lift from a near-grasp start because of its hand or because of its arm?

A ``grasp_init`` start part of the way to a v1 / v2 synthesised grasp moves arm *and* hand there; the arm's
action 0 still holds the pre-grasp arm posture, so at such a start the shoulder servos swing the hand back
toward it. This probe plays a checkpoint (sampled actions, its training noise) from three starts built from
one start level: the level itself; the level's arm with the pre-grasp hand; the pre-grasp arm with the
level's hand (each moved out of the object by the hand alone; the object at rest, t = 0); and the level's arm
with the pre-grasp hand once more with action 0 holding the arm there (the shoulder's base moved with it, so
nothing swings back). Per start: steps off the table per episode (table contact sensor) and S. The checkpoint's own environment settings are used,
with every training-only start switched off.

    python benchmarks/start_arm_swap.py CHECKPOINT [--task stamp-stamp1] [--level 0.5] [--episodes 12] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from myodex.bench import write_record
from myodex.env import TrackingBatch
from myodex.env.muscle_hold import grasp_start_levels, repair_posture
from myodex.env.observation import HAND_DOF, NUM_ARM
from myodex.env.rollout import rollout
from myodex.rl.policy import TrainedPolicy
from myodex.tasks import get_task


def play(policy: TrainedPolicy, batch: TrackingBatch, qpos: np.ndarray, seed: int) -> list[dict]:
    """One episode per env from ``qpos`` at t = 0 with sampled actions; their episode metrics."""
    envs = np.arange(batch.num_envs)
    batch.reset(envs)  # clears the statistics; then every env is put at the start
    batch.backend.set_state(envs, np.repeat(qpos[None], batch.num_envs, 0))
    rng, finished = np.random.default_rng(seed), {}
    for step in rollout(batch, lambda obs: batch.step(policy.act(obs, False, rng))):
        for i in step.ended:
            if step.first_episode[i]:
                finished[int(i)] = batch.episode_metrics(int(i))
    return [finished[i] for i in sorted(finished)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoint")
    parser.add_argument("--task", default="stamp-stamp1")
    parser.add_argument("--level", type=float, default=0.5, help="fraction of the way to the grasp (one of the levels)")
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    policy = TrainedPolicy.load(args.checkpoint)
    trained = policy.train_config.env
    if trained.grasp_init <= 0 or trained.grasp_target != "synthesised":
        parser.error("the checkpoint was not trained with starts toward a synthesised grasp (grasp_init, grasp_target)")
    if trained.arm_action != "pregrasp":
        parser.error(f"the checkpoint's arm_action is {trained.arm_action!r}: this probe moves the constant pre-grasp base "
                     "(arm_action='pregrasp') only")
    levels = grasp_start_levels(trained.grasp_levels)
    if not any(abs(args.level - level) < 1e-9 for level in levels):
        parser.error(f"--level {args.level} is not one of the checkpoint's levels {levels}")
    # the level's posture comes from a batch that has the starts; the episodes run on one that draws none
    with_starts = TrackingBatch([get_task(args.task)], dataclasses.replace(trained, num_threads=1), seed=0)
    level = with_starts._grasp_starts[0, levels.index(next(x for x in levels if abs(x - args.level) < 1e-9))]
    config = dataclasses.replace(trained, num_threads=1, reference_init=0.0, grasp_init=0.0, held_init=0.0,
                                 init_qpos_noise=0.0)
    task = get_task(args.task)
    batch = TrackingBatch([task] * args.episodes, config, seed=0)
    model, pregrasp = batch.backend.models[0], batch._init_qpos[0].copy()
    arm, hand = slice(0, NUM_ARM), slice(NUM_ARM, HAND_DOF)
    starts = {"level": level.copy(), "level arm, pre-grasp hand": pregrasp.copy(), "pre-grasp arm, level hand": pregrasp.copy()}
    starts["level arm, pre-grasp hand"][arm] = level[arm]
    starts["pre-grasp arm, level hand"][hand] = level[hand]
    rows = []
    print(f"{args.checkpoint} on {task.name}, start level {args.level} (arm {np.linalg.norm((level - pregrasp)[arm]):.3f}, "
          f"hand {np.linalg.norm((level - pregrasp)[hand]):.2f} from the pre-grasp), {args.episodes} sampled episodes")
    print(f"{'start':36s} {'off table (mean)':>16s} {'S':>6s}  steps off the table per episode")
    starts["level arm held there, pre-grasp hand"] = starts["level arm, pre-grasp hand"]
    for name, qpos in starts.items():
        qpos = repair_posture(model, qpos, hand, model.body(task.object).id, object_only=True)
        batch._init_qpos[:, arm] = level[arm] if name.startswith("level arm held") else pregrasp[arm]  # action 0's arm
        metrics = play(policy, batch, qpos, seed=0)
        off = [int(m["steps_off_table"]) for m in metrics]
        rows.append({"start": name, "steps_off_table": off, "success": float(np.mean([m["success"] for m in metrics]))})
        print(f"{name:36s} {np.mean(off):16.1f} {rows[-1]['success']:6.3f}  {off}")
    write_record(args.out, {"checkpoint": args.checkpoint, "task": task.name, "level": args.level, "rows": rows})


if __name__ == "__main__":
    main()
