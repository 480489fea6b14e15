"""How coarse may the MuJoCo timestep be? ``EnvConfig.substeps`` (MuJoCo steps per 20 ms policy step, so the
timestep is 20 ms / substeps) against the scene's own 10 (2 ms): simulation speed, physics failures under random
actions, the scripted squeeze-and-lift (``myodex.bench.scripted_grasp``, contact-rich and sensitive), and the
scores of trained policies (trained at 2 ms) evaluated at each timestep. A finer setting (20: 1 ms) in the list
shows how much the 2 ms simulation itself differs from a finer one: a coarser setting is as good as the scene's
own where it differs from 2 ms no more than that.

Speed: one environment per task, one physics thread, the same random actions (uniform in [-1, 1], episodes reset
when they end) for every setting, the settings run in alternating repeats so that a load change hits all of
them; read the ratio to the first setting, not the absolute rate. Policies: deterministic evaluation (the paper's)
of each ``--policy CHECKPOINT@TASK`` (a run directory, a checkpoint or a shipped name) with its own training
settings and only ``substeps`` changed. Prints two tables; writes JSON only where ``--out`` says.

    python benchmarks/timestep.py [--substeps 10,20,5,4] [--tasks myodex14] [--robot myohand] [--steps 150]
        [--repeats 2] [--policy duck-lift-expert@duck-lift ...] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from myodex.bench import scripted_grasp, write_record
from myodex.env import EnvConfig, TrackingBatch
from myodex.rl.evaluation import evaluate
from myodex.rl.policy import TrainedPolicy
from myodex.tasks import CONTROL_DT, resolve_tasks


def random_action_rates(tasks, substeps: list[int], robot: str, steps: int, repeats: int, seed: int = 0) -> list[dict]:
    batches = {s: TrackingBatch(tasks, EnvConfig(robot=robot, substeps=s, num_threads=1), seed=seed) for s in substeps}
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, len(tasks), batches[substeps[0]].action_size)).astype(np.float32)
    totals = {s: {"seconds": 0.0, "physics_failures": 0, "terminations": 0} for s in substeps}
    for _ in range(repeats):
        for s, batch in batches.items():
            batch.reseed(seed)
            batch.reset(np.arange(batch.num_envs))
            start = time.perf_counter()
            for action in actions:
                result = batch.step(action)
                totals[s]["physics_failures"] += int(result.physics_failure.sum())
                totals[s]["terminations"] += int(result.terminated.sum())
                ended = np.flatnonzero(result.terminated | result.truncated)
                if len(ended):
                    batch.reset(ended)
            totals[s]["seconds"] += time.perf_counter() - start
    env_steps = repeats * steps * len(tasks)
    return [{"substeps": s, "timestep_ms": 1000 * CONTROL_DT / s, "env_steps": env_steps, **totals[s],
             "env_steps_per_s": env_steps / totals[s]["seconds"],
             "speed_ratio": totals[substeps[0]]["seconds"] / totals[s]["seconds"]} for s in substeps]


def scripted_lifts(tasks, substeps: list[int], robot: str) -> list[dict]:
    rows = []
    for s in substeps:
        for row in scripted_grasp(tasks, EnvConfig(robot=robot, substeps=s, num_threads=1)):
            rows.append({"substeps": s, "task": row["task"], "object_lift": row["object_lift"], "max_lift": row["max_lift"]})
    return rows


def policy_scores(spec: str, substeps: list[int]) -> list[dict]:
    source, _, task = spec.partition("@")
    if not task:
        raise SystemExit(f"--policy {spec!r}: write CHECKPOINT@TASK, e.g. duck-lift-expert@duck-lift")
    policy = TrainedPolicy.load(source)
    rows = []
    for s in substeps:
        config = dataclasses.replace(policy.train_config.env, substeps=s)
        row = evaluate(policy, resolve_tasks(task), episodes=1, modes=("deterministic",), env_config=config)[0]
        rows.append({"policy": policy.label, "substeps": s, **row})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--substeps", default="10,20,5,4", help="comma list; the first is the reference")
    parser.add_argument("--tasks", default="myodex14", help="tasks of the random-action speed test (a set or a comma list)")
    parser.add_argument("--robot", default="myohand", choices=["myohand", "adroit"])
    parser.add_argument("--steps", type=int, default=150, help="random-action steps per repeat")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--policy", action="append", default=[], help="CHECKPOINT@TASK to evaluate at each setting")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    substeps = [int(s) for s in args.substeps.split(",")]
    tasks = resolve_tasks(args.tasks)

    speed = random_action_rates(tasks, substeps, args.robot, args.steps, args.repeats)
    print(f"{args.robot}, random actions on {len(tasks)} tasks, one thread:")
    print("substeps | timestep | env-steps/s | speed vs first | physics failures | terminations")
    for r in speed:
        print(f"{r['substeps']:8d} | {r['timestep_ms']:5.1f} ms | {r['env_steps_per_s']:11.0f} | {r['speed_ratio']:13.2f}x "
              f"| {r['physics_failures']:5d} of {r['env_steps']} | {r['terminations']:5d}")
    lifts = scripted_lifts(tasks, substeps, args.robot) if args.robot == "myohand" else []
    if lifts:
        print("\nscripted squeeze-and-lift, object height gain at the end (cm) per task, and the median / largest"
              " difference from the first setting:")
        reference = {r["task"]: r["object_lift"] for r in lifts if r["substeps"] == substeps[0]}
        for s in substeps:
            mine = [r for r in lifts if r["substeps"] == s]
            gaps = np.abs([r["object_lift"] - reference[r["task"]] for r in mine])
            print(f"{s:3d}: " + " ".join(f"{r['task']} {100 * r['object_lift']:.1f}" for r in mine)
                  + f" | median {100 * np.median(gaps):.2f} cm, largest {100 * gaps.max():.2f} cm")
    scores = [row for spec in args.policy for row in policy_scores(spec, substeps)]
    if scores:
        print("\npolicy | task | substeps | S | E (mm) | max lift (cm) | steps off table | lifted S")
        for r in scores:
            print(f"{r['policy']} | {r['task']} | {r['substeps']} | {r['success']:.3f} | {1000 * r['object_error']:.1f} "
                  f"| {100 * r['max_lift']:.1f} | {r['steps_off_table']:.0f} | {r['lifted_success']:.2f}")
    write_record(args.out, {"robot": args.robot, "tasks": [t.name for t in tasks], "speed": speed,
                            "scripted_lifts": lifts, "policies": scores})


if __name__ == "__main__":
    main()
