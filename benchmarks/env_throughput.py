"""Environment throughput: batched myodex env vs the raw physics ceiling, on the MyoHand and the Adroit, vs one
myosuite TrackEnv, and the MyoHand's physics settings side by side.

Prints tables and writes JSON only where ``--out FILE`` says. The batched env and the ceiling are
measured in alternating slices of the same run (their ratio is the number that matters on a shared,
noisy machine); TrackEnv, the paper's stack, is measured right after in the same process. The physics
table steps each setting in alternating slices on random controls and on the scripted squeeze from
the pre-grasp (contact-rich, grasp-like states); ratios are against myosuite's scene.

    python benchmarks/env_throughput.py [--tasks myodex14] [--robots myohand,adroit] [--num-envs 28] [--seconds 20]
        [--physics-seconds 60] [--out FILE]
"""

from __future__ import annotations

import argparse
from dataclasses import asdict
import platform
import time

import numpy as np

from myodex.bench import TRACK_ENV_IDS, compare_physics, make_track_env, measure_env_throughput, write_record
from myodex.env import EnvConfig
from myodex.physics import PhysicsConfig
from myodex.robots import get_robot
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


PHYSICS_SETTINGS = {
    "myosuite": PhysicsConfig.myosuite(),
    "arm compensated": PhysicsConfig(contact_model="myosuite", object_collision="myosuite", object_mass="myosuite"),
    "collision contact": PhysicsConfig(arm_dynamics="myosuite", contact_model="myosuite", object_mass="myosuite"),
    "arm + collision": PhysicsConfig(contact_model="myosuite", object_mass="myosuite"),
    "arm + collision + impratio10": PhysicsConfig(object_mass="myosuite"),
    "default (+ collision mass)": PhysicsConfig(),
    "arm + collision + friction2": PhysicsConfig(contact_model="friction2"),
    "arm + collision + elliptic": PhysicsConfig(contact_model="elliptic"),
}


def physics_table(tasks: str, num_envs: int, seconds: float) -> list[dict]:
    configs = {name: EnvConfig(physics=p) for name, p in PHYSICS_SETTINGS.items()}
    rows = compare_physics(tasks, configs, num_envs=num_envs, seconds=seconds)
    rate = {(r["workload"], r["physics"]): r["steps_per_s"] for r in rows}
    workloads = list(dict.fromkeys(r["workload"] for r in rows))
    print(f"\nphysics steps/s, {seconds:.0f} s in alternating slices (ratio = vs myosuite's scene, same run)")
    print(f"{'setting':30s}" + "".join(f" {w:>9s} {'ratio':>6s}" for w in workloads))
    for name in configs:
        print(f"{name:30s}" + "".join(f" {rate[w, name]:9.0f} {rate[w, name] / rate[w, 'myosuite']:6.2f}" for w in workloads))
    for row in rows:
        row["ratio_vs_myosuite"] = row["steps_per_s"] / rate[row["workload"], "myosuite"]
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="myodex14")
    parser.add_argument("--robots", default="myohand,adroit", help="comma list: each robot's batched env and ceiling")
    parser.add_argument("--num-envs", type=int, default=28)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--track-env-task", default="airplane-fly1", choices=sorted(TRACK_ENV_IDS))
    parser.add_argument("--physics-seconds", type=float, default=60.0, help="0 skips the physics table")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()

    resolve_tasks(args.tasks)  # fail early on a typo
    robots = args.robots.split(",")
    for robot in robots:
        get_robot(robot)  # ... and on an unknown robot
    batched = {robot: measure_env_throughput(args.tasks, num_envs=args.num_envs, seconds=args.seconds,
                                             config=EnvConfig(robot=robot)) for robot in robots}
    track = measure_track_env(args.track_env_task, seconds=args.seconds / 2)
    first = next(iter(batched.values()))
    print(f"tasks={args.tasks} ({len(first.tasks)})  num_envs={args.num_envs}  threads={first.num_threads}  "
          f"seconds={args.seconds}")
    print(f"{'':44s} {'env-steps/s':>12s} {'vs ceiling':>11s}")
    for robot, result in batched.items():
        ceiling = result.physics_ceiling_steps_per_s
        print(f"{f'myodex batched env ({robot})':44s} {result.env_steps_per_s:12.0f} {result.env_steps_per_s / ceiling:11.1%}")
        print(f"{f'physics ceiling (mujoco.rollout, {robot})':44s} {ceiling:12.0f} {1:11.1%}")
    print(f"{f'myosuite TrackEnv x1 ({args.track_env_task})':44s} {track:12.0f}")
    if "myohand" in batched:
        print(f"batched MyoHand env / TrackEnv: {batched['myohand'].env_steps_per_s / track:.2f}x")
    physics_rows = physics_table(args.tasks, args.num_envs, args.physics_seconds) if args.physics_seconds else []
    record = {"robots": {robot: asdict(result) for robot, result in batched.items()}, "physics": physics_rows,
              "track_env_task": args.track_env_task, "track_env_steps_per_s": track, "machine": platform.node(),
              "processor": platform.processor(), "date": time.strftime("%Y-%m-%d %H:%M:%S")}
    write_record(args.out, record)


if __name__ == "__main__":
    main()
