"""What the Adroit's contact models cost: environment steps/s with the hand closed on the object.

The Adroit learners that carry (docs/adroit.md) close the hand at action 0 (``hand_action=grasp``) on the
elliptic cone, so most of their steps are spent in a held grasp, where the constraint solver dominates.
This measures, per setting, ``MyoDexVecEnv.step`` on two workloads: ``closed`` (action 0: the hand closes
on the grasp and holds it; episodes restart as they end) and ``random`` (uniform actions). Settings are
measured in alternating slices of one run, so the ratios to the first setting are what to read; absolute
rates depend on the machine's load. Prints a table; writes JSON only where ``--out`` says.

    python benchmarks/adroit_contact_cost.py [--tasks duck-lift,stamp-stamp1,mug-drink3,cup-drink1] \
        [--num-envs 16] [--seconds 24] [--substeps 5] [--out FILE]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from myodex.bench import write_record
from myodex.env import EnvConfig, MyoDexVecEnv
from myodex.env.vec_env import assign_tasks
from myodex.physics import PhysicsConfig
from myodex.tasks import resolve_tasks

SETTINGS = {  # name -> PhysicsConfig; the first is the baseline of the ratios
    "impratio10 (default)": PhysicsConfig(),
    "impratio10, noslip 0": PhysicsConfig(noslip_iterations=0),
    "elliptic-friction1.5": PhysicsConfig(contact_model="elliptic-friction1.5"),
    "elliptic-friction1.5, noslip 0": PhysicsConfig(contact_model="elliptic-friction1.5", noslip_iterations=0),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="duck-lift,stamp-stamp1,mug-drink3,cup-drink1")
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--seconds", type=float, default=24.0, help="total measuring time, all settings")
    parser.add_argument("--substeps", type=int, default=5, help="MuJoCo steps per 20 ms (5: the learners' 4 ms)")
    parser.add_argument("--slices", type=int, default=4)
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    env_tasks = assign_tasks(resolve_tasks(args.tasks), args.num_envs)
    envs = {name: MyoDexVecEnv(env_tasks, EnvConfig(robot="adroit", hand_action="grasp", substeps=args.substeps,
                                                    num_threads=1, physics=physics), seed=0)
            for name, physics in SETTINGS.items()}
    action_size = next(iter(envs.values())).batch.action_size
    rng = np.random.default_rng(0)
    workloads = {"closed": np.zeros((1, args.num_envs, action_size), np.float32),
                 "random": rng.uniform(-1, 1, (64, args.num_envs, action_size)).astype(np.float32)}
    counts = {(w, n): 0 for w in workloads for n in envs}
    elapsed = {(w, n): 0.0 for w in workloads for n in envs}
    slice_seconds = args.seconds / (args.slices * len(workloads) * len(envs))
    for _ in range(args.slices):
        for workload, actions in workloads.items():
            for name, env in envs.items():
                env.reset()
                start, k = time.perf_counter(), 0
                while time.perf_counter() - start < slice_seconds:
                    env.step(actions[k % len(actions)])
                    k += 1
                elapsed[workload, name] += time.perf_counter() - start
                counts[workload, name] += k * args.num_envs
    rows = [{"workload": w, "physics": n, "steps_per_s": counts[w, n] / elapsed[w, n]} for (w, n) in counts]
    base = {w: counts[w, next(iter(envs))] / elapsed[w, next(iter(envs))] for w in workloads}
    print(f"Adroit, hand_action=grasp, {args.num_envs} envs on {args.tasks}, {20 / args.substeps:.0f} ms MuJoCo step, "
          "1 thread")
    print(f"{'physics':34s} {'workload':>8s} {'env steps/s':>12s} {'vs default':>10s}")
    for row in rows:
        row["ratio"] = row["steps_per_s"] / base[row["workload"]]
        print(f"{row['physics']:34s} {row['workload']:>8s} {row['steps_per_s']:12.0f} {row['ratio']:9.2f}x")
    write_record(args.out, {"settings": vars(args), "rows": rows})


if __name__ == "__main__":
    main()
