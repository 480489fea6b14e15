"""Environment throughput: batched myodex env vs the raw physics ceiling vs one myosuite TrackEnv.

Prints a table and writes JSON (default: docs/results/env_throughput.json). The batched env and the
ceiling are measured in alternating slices of the same run (their ratio is the number that matters on a
shared, noisy machine); TrackEnv, the paper's stack, is measured right after in the same process.

    python benchmarks/env_throughput.py [--tasks myodex14] [--num-envs 28] [--seconds 20] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
import platform
import time
from pathlib import Path

import numpy as np

from myodex.bench import TRACK_ENV_IDS, make_track_env, measure_env_throughput
from myodex.tasks import resolve_tasks


def measure_track_env(task: str, seconds: float, seed: int = 0) -> float:
    """env-steps/s of one myosuite TrackEnv with random actions (resetting when done)."""
    env = make_track_env(task)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        steps += 1
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="myodex14")
    parser.add_argument("--num-envs", type=int, default=28)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--track-env-task", default="airplane-fly1", choices=sorted(TRACK_ENV_IDS))
    parser.add_argument("--out", default="docs/results/env_throughput.json")
    args = parser.parse_args()

    resolve_tasks(args.tasks)  # fail early on a typo
    batched = measure_env_throughput(args.tasks, num_envs=args.num_envs, seconds=args.seconds)
    track = measure_track_env(args.track_env_task, seconds=args.seconds / 2)
    rows = [
        ("myodex batched env", batched.env_steps_per_s),
        ("physics ceiling (mujoco.rollout)", batched.physics_ceiling_steps_per_s),
        (f"myosuite TrackEnv x1 ({args.track_env_task})", track),
    ]
    print(f"tasks={args.tasks} ({len(batched.tasks)})  num_envs={args.num_envs}  threads={batched.num_threads}  "
          f"seconds={args.seconds}")
    print(f"{'':38s} {'env-steps/s':>12s} {'vs ceiling':>11s}")
    for name, rate in rows:
        print(f"{name:38s} {rate:12.0f} {rate / batched.physics_ceiling_steps_per_s:11.1%}")
    print(f"batched env / TrackEnv: {batched.env_steps_per_s / track:.2f}x")
    record = {**asdict(batched), "track_env_task": args.track_env_task, "track_env_steps_per_s": track,
              "speedup_vs_track_env": batched.env_steps_per_s / track, "machine": platform.node(),
              "processor": platform.processor(), "date": time.strftime("%Y-%m-%d %H:%M:%S")}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
